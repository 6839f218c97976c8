"""NCD side by side with the detectors a lab would pick instead, on the same data, windows and scorer.

A *recording folder* holds every ``*.csv`` (canonical walking CSV) and every bag (a folder with
``metadata.yaml``, or a bare ``.mcap`` / ``.db3`` file) directly inside it. From it:

- protocol A, for each recording with contact truth that is long enough: train on [train_start, train_start +
  train_duration) s (default [5, 25)), score on [train_start + train_duration, end) of the same recording;
- protocol B, for each pair ``<name>_pre`` / ``<name>_post`` (the dev pair ``moore2015_s15_pre/post``): the
  model trained for A on ``_pre`` scored on all of ``_post``.

Every method is fitted once per training window, fed each test recording from its first sample (a node that was
already running; only the test window is scored), and scored by ``metrics.evaluation_report`` exactly as
``ncd evaluate`` scores NCD. Nothing here prints.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import Recording
from ncd_ros.data.units import unit_problems
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.evaluation import score_window, scored_span
from ncd_ros.evaluation.peers.base import PeerDetector
from ncd_ros.evaluation.peers.hmm import GaussianHMMEvents
from ncd_ros.evaluation.peers.kinematic import KinematicRules
from ncd_ros.evaluation.peers.oscillator import AdaptiveOscillatorPhase
from ncd_ros.evaluation.peers.supervised import SupervisedContact
from ncd_ros.gait.estimator import StreamingEstimator
from ncd_ros.gait.metrics import truth_errors
from ncd_ros.gait.training import GaitNCD
from ncd_ros.vocabulary import (
    BAG_FILE_SUFFIXES,
    BENCHMARK_CLEAR,
    BENCHMARK_RESAMPLES,
    DEFAULT_TOLERANCE_S,
    TRAIN_DURATION_S,
    TRAIN_START_S,
    Event,
)

MIN_TEST_S = 10.0  # a test window shorter than a few strides says nothing


class NcdDetector(PeerDetector):
    """Our method behind the peers' interface: ``GaitNCD`` with its defaults and the node's streaming estimator."""

    def __init__(self, random_state: int = 0) -> None:
        self.random_state = random_state

    def fit(self, recording: Recording) -> NcdDetector:
        self.model_ = GaitNCD(random_state=self.random_state).fit(recording).model_
        self.event_names_ = self.model_.event_names
        return self

    def detect(self, recording: Recording) -> list[Event]:
        joints = recording.joints
        return StreamingEstimator(self.model_).run(joints.stamps, joints.positions, joints.velocities).events


METHODS: dict[str, Callable[[], PeerDetector]] = {
    "ncd": NcdDetector,
    "kinematic": KinematicRules,
    "oscillator": AdaptiveOscillatorPhase,
    "hmm": GaussianHMMEvents,
    "supervised": SupervisedContact,
}


@dataclass(frozen=True)
class Protocol:
    """Train on [train_start, train_start + train_duration) s of ``train``, score [test_start, end) of ``test``."""

    name: str
    train: str
    test: str
    train_start: float
    train_duration: float
    test_start: float

    @property
    def label(self) -> str:
        return f"{self.name} {self.train}" if self.train == self.test else f"{self.name} {self.train}->{self.test}"


@dataclass
class BenchmarkResult:
    """One row per (protocol, event, method), in that order; ``skipped``: recordings with no protocol, and why."""

    rows: list[dict] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    protocols: list[Protocol] = field(default_factory=list)


def recording_paths(folder: str | Path) -> list[Path]:
    """The recordings of a folder (see the module docstring), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputDataError(f"{folder}: {'not a folder' if folder.exists() else 'no such folder'}; give the folder "
                             "of recordings with --data DIR")
    found = [path for path in folder.iterdir()
             if (path.is_file() and path.suffix.lower() in (".csv", *BAG_FILE_SUFFIXES))
             or (path.is_dir() and (path / "metadata.yaml").is_file())]
    if not found:
        raise InputDataError(f"{folder}: no recordings (*.csv, bag folders, *.mcap, *.db3) in it")
    return sorted(found, key=lambda path: path.name)


def recording_name(path: Path) -> str:
    return path.stem if path.is_file() else path.name


def load_recordings(paths: Sequence[Path], progress: Callable[[str], None] | None = None
                    ) -> tuple[dict[str, Recording], list[str]]:
    """The walking recordings among ``paths``, and a skip note for each one that is not (a bag of another kind,
    such as the SLIP hopper's, or a file that cannot be read as a walking recording) or whose angles or times
    cannot be radians and seconds (refused as ``ncd train`` and ``ncd evaluate`` refuse them: time in
    milliseconds stopped the whole benchmark in a detector's fit)."""
    recordings, skipped = {}, []
    for path in paths:
        if progress is not None:
            progress(f"reading {path}")
        try:
            recording = load_recording(path)
        except InputDataError as error:
            skipped.append(f"{recording_name(path)}: not a walking recording ({error})")
            continue
        problems = unit_problems(recording.joints)
        if problems:
            skipped.append(f"{recording_name(path)}: {'; '.join(problems)}")
        else:
            recordings[recording_name(path)] = recording
    return recordings, skipped


def _has_events(recording: Recording) -> bool:
    return bool(recording.truth_events)


def plan_protocols(recordings: Mapping[str, Recording], *, train_start: float = TRAIN_START_S,
                   train_duration: float = TRAIN_DURATION_S) -> tuple[list[Protocol], list[str]]:
    """Protocols A (every long-enough recording with truth) and B (every ``_pre``/``_post`` pair); skip notes."""
    protocols, skipped = [], []
    test_start = train_start + train_duration
    trainable = set()
    for name, recording in recordings.items():
        if recording.truth is None:
            skipped.append(f"{name}: no contact truth")
        elif recording.joints.duration < test_start + MIN_TEST_S:
            skipped.append(f"{name}: {recording.joints.duration:.1f} s is shorter than the {test_start:g} s of "
                           f"training window plus {MIN_TEST_S:g} s of test")
        elif not _has_events(recording.window(train_start, train_duration)):
            skipped.append(f"{name}: no contact event in the training window [{train_start:g}, {test_start:g}) s")
        else:
            trainable.add(name)
            protocols.append(Protocol("A", name, name, train_start, train_duration, test_start))
    for name in sorted(trainable):
        partner = name.removesuffix("_pre") + "_post"
        if name.endswith("_pre") and partner in recordings and recordings[partner].truth is not None:
            protocols.append(Protocol("B", name, partner, train_start, train_duration, 0.0))
    return protocols, skipped


def score(events: list[Event], recording: Recording, test_start: float, model_events: tuple[str, ...],
          tolerance_s: float) -> dict:
    """The report over [test_start, end) s, scored exactly as ``ncd evaluate`` scores its window."""
    return score_window(events, recording, recording.window(test_start), model_events=model_events,
                        tolerance_s=tolerance_s)


def per_truth_errors(events: list[Event], recording: Recording, test_start: float, model_events: tuple[str, ...],
                     tolerance_s: float) -> dict[str, list[float | None]]:
    """Per truth event name, each scored truth event's error in ms (None: missed), over the window ``score``
    scores and paired as it pairs them: what ``summarise`` resamples."""
    start, end = scored_span(recording.window(test_start))
    truth = {} if recording.truth is None else recording.truth.events
    return truth_errors(events, truth, start=start, end=end, tolerance_s=tolerance_s, model_events=model_events)


def run_benchmark(folder: str | Path, *, methods: Mapping[str, Callable[[], PeerDetector]] | None = None,
                  train_start: float = TRAIN_START_S, train_duration: float = TRAIN_DURATION_S,
                  tolerance_s: float = DEFAULT_TOLERANCE_S,
                  progress: Callable[[str], None] | None = None) -> BenchmarkResult:
    """Every method on every protocol of ``folder``; each method is fitted once per training window (an
    InputDataError with every skip reason when no recording has a protocol). ``progress`` gets a line per
    recording read and per (method, protocol) run."""
    say = progress or (lambda _line: None)
    methods = METHODS if methods is None else methods
    recordings, unreadable = load_recordings(recording_paths(folder), progress=say)
    protocols, skipped = plan_protocols(recordings, train_start=train_start, train_duration=train_duration)
    if not protocols:  # an empty table is no result: a script must not read it as one
        raise InputDataError(f"{folder}: no recording can be scored ({'; '.join(unreadable + skipped)})")
    result = BenchmarkResult(skipped=unreadable + skipped, protocols=protocols)
    for method_index, (method, make) in enumerate(methods.items(), 1):
        fitted: dict[str, tuple[PeerDetector, float]] = {}
        for protocol in protocols:
            say(f"[{method_index}/{len(methods)}] {method}: protocol {protocol.label}")
            if protocol.train not in fitted:
                started = time.perf_counter()
                detector = make().fit(recordings[protocol.train].window(protocol.train_start,
                                                                        protocol.train_duration))
                fitted[protocol.train] = (detector, time.perf_counter() - started)
            detector, train_s = fitted[protocol.train]
            test = recordings[protocol.test]
            started = time.perf_counter()
            events = detector.detect(test)
            run_s = time.perf_counter() - started
            model_events = tuple(detector.event_names_)
            report = score(events, test, protocol.test_start, model_events, tolerance_s)
            errors = per_truth_errors(events, test, protocol.test_start, model_events, tolerance_s)
            for event, figures in report["events"].items():
                result.rows.append({"method": method, "protocol": protocol.name, "train": protocol.train,
                                    "test": protocol.test, "test_start_s": protocol.test_start, "event": event,
                                    **figures, "offset_ms_by_truth": errors[event], "train_s": train_s,
                                    "run_s": run_s, "run_samples": len(test.joints)})
    # Side by side: the methods next to each other for every protocol and event.
    order = {name: index for index, name in enumerate(methods)}
    result.rows.sort(key=lambda row: ((row["protocol"], row["train"], row["test"]), row["event"],
                                      order[row["method"]]))
    return result


@dataclass(frozen=True)
class MethodSummary:
    """How one method fared over the rows (protocol, event) of a benchmark.

    A row won or lost by a millisecond over 20-40 strides says little: each row's scored truth events are drawn
    with replacement ``BENCHMARK_RESAMPLES`` times, the same draws for every method (paired), and in each draw the
    rows where the method's MAE is the lowest are counted: ``lowest_mae_sd`` is that count's standard deviation over
    the draws. ``clearly_lowest`` / ``clearly_not_lowest``: rows where it is the lowest in at least
    ``BENCHMARK_CLEAR`` of the draws / in at most ``1 - BENCHMARK_CLEAR`` of them, the rows whose strides decide it;
    ``too_close``: the other rows. A row where no method has an MAE (no truth event, or all missed) counts in
    ``rows`` only.
    """

    method: str
    rows: int  # rows the method was scored on
    lowest_mae: int  # rows where its offset MAE is the lowest of the methods run (ties count for each)
    with_errors: int  # rows with at least one false positive or false negative
    lowest_mae_sd: float  # standard deviation of that count over the draws
    clearly_lowest: int  # rows where its MAE is the lowest in at least BENCHMARK_CLEAR of the draws
    clearly_not_lowest: int  # rows where it is the lowest in at most 1 - BENCHMARK_CLEAR of them
    too_close: int  # rows ranked in between: the strides do not decide them


_DRAWN_AT_ONCE = 1 << 20  # truth events drawn per block: an hour's row (3600 strides) in a few MB at a time


def _lowest_in_draws(group: Sequence[dict], rng: np.random.Generator) -> np.ndarray:
    """Whether each method of a row (one entry per method) has the lowest MAE in each of ``BENCHMARK_RESAMPLES``
    draws with replacement of the row's truth events; a method with no matched event in a draw is never the lowest.

    A draw is the number of times it takes each truth event, so a block of draws is one matrix product."""
    magnitudes = np.abs(np.array([[np.nan if e is None else e for e in row["offset_ms_by_truth"]] for row in group],
                                 dtype=np.float64))
    matched = np.isfinite(magnitudes)
    values = np.where(matched, magnitudes, 0.0)
    n = magnitudes.shape[1]
    wins = []
    per_block = max(1, _DRAWN_AT_ONCE // n)
    for begin in range(0, BENCHMARK_RESAMPLES, per_block):
        block = min(BENCHMARK_RESAMPLES - begin, per_block)
        draws = rng.integers(0, n, size=(block, n)) + n * np.arange(block)[:, None]
        taken = np.bincount(draws.ravel(), minlength=block * n).reshape(block, n).astype(np.float64)
        counts = taken @ matched.T  # draw x method
        maes = np.where(counts > 0, (taken @ values.T) / np.maximum(counts, 1), np.inf)
        wins.append((maes <= maes.min(axis=1, keepdims=True)) & np.isfinite(maes))
    return np.concatenate(wins).T


def summarise(rows: Sequence[dict], *, seed: int = 0) -> list[MethodSummary]:
    """Per method, in order of first appearance: rows where it has the lowest MAE, rows with any FP/FN, that count's
    spread over paired draws of each row's truth events and the rows the draws decide (``MethodSummary``; ``seed``
    makes the draws reproducible).

    A method with no matched event in a row has no MAE there and cannot be the lowest.
    """
    methods = list(dict.fromkeys(row["method"] for row in rows))
    by_row: dict[tuple, list[dict]] = {}
    for row in rows:
        by_row.setdefault((row["protocol"], row["train"], row["test"], row["event"]), []).append(row)
    rng = np.random.default_rng(seed)
    lowest: Counter[str] = Counter()
    lowest_per_draw = {method: np.zeros(BENCHMARK_RESAMPLES) for method in methods}
    clearly: Counter[str] = Counter()
    clearly_not: Counter[str] = Counter()
    too_close: Counter[str] = Counter()
    for key in sorted(by_row):
        group = by_row[key]
        maes = [row["offset_ms_mae"] for row in group if row["offset_ms_mae"] is not None]
        if not maes:  # nothing to rank, in the row or in any draw of it
            continue
        lowest.update(row["method"] for row in group if row["offset_ms_mae"] == min(maes))
        if len({len(row["offset_ms_by_truth"]) for row in group}) != 1:
            raise ValueError(f"the methods of row {key} were scored on different truth events")
        for row, row_wins in zip(group, _lowest_in_draws(group, rng), strict=True):
            share = float(row_wins.mean())
            lowest_per_draw[row["method"]] += row_wins
            clearly[row["method"]] += share >= BENCHMARK_CLEAR
            clearly_not[row["method"]] += share <= 1 - BENCHMARK_CLEAR
            too_close[row["method"]] += 1 - BENCHMARK_CLEAR < share < BENCHMARK_CLEAR
    return [MethodSummary(method, sum(row["method"] == method for row in rows), lowest[method],
                          sum(row["method"] == method and (row["false_positives"] > 0 or row["false_negatives"] > 0)
                              for row in rows),
                          float(lowest_per_draw[method].std()), clearly[method], clearly_not[method],
                          too_close[method])
            for method in methods]
