"""Offline evaluation: the node's causal estimator run over a recording and scored against its contact truth."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ncd_ros.data.recording import ContactTruth, JointSeries, Recording
from ncd_ros.errors import InputDataError
from ncd_ros.gait.estimator import BatchOutput, StreamingEstimator
from ncd_ros.gait.metrics import evaluation_report
from ncd_ros.gait.model import GaitModel
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, Event


@dataclass(frozen=True)
class Evaluation:
    recording: Recording  # what the estimator was fed
    output: BatchOutput
    report: dict


def evaluate(model: GaitModel, recording: Recording, *, model_path: str = "", start: float = 0.0,
             end: float | None = None, tolerance_s: float = DEFAULT_TOLERANCE_S,
             min_dwell_s: float | None = None, cold_start: bool = False) -> Evaluation:
    """Run the estimator as the node would and score its events over [start, end) s (relative to the first sample).

    By default the estimator sees the recording from its first sample, as a node that was already running when
    the scored window began (an event announced by a switch just before ``start`` is then not lost at the edge);
    ``cold_start`` starts it at ``start`` instead, warm-up included.
    """
    scored = recording.window(start, None if end is None else end - start)
    if len(scored.joints) < model.velocity_taps + 1:
        raise InputDataError(f"{recording.source}: {len(scored.joints)} samples in [{start}, {end}) s: "
                             "too few to evaluate")
    fed = scored if cold_start else recording.window(0.0, None if end is None else end)
    joints = fed.joints
    output = StreamingEstimator(model, min_dwell_s=min_dwell_s).run(joints.stamps, joints.positions,
                                                                   joints.velocities)
    report = score_window(output.events, scored, model_path=model_path, n_modes=model.n_modes,
                          model_events=model.event_names, tolerance_s=tolerance_s)
    return Evaluation(fed, output, report)


class RecordingChunks(Protocol):
    """A recording read in chunks (e.g. ``bag_io.BagRecordingStream``): joint chunks in time order, then ``truth``."""

    source: str
    truth: ContactTruth | None

    def __iter__(self) -> Iterator[JointSeries]: ...


@dataclass(frozen=True)
class StreamedEvaluation:
    events: list[Event]
    report: dict


def evaluate_chunks(model: GaitModel, recording: RecordingChunks, *, model_path: str = "", start: float = 0.0,
                    end: float | None = None, tolerance_s: float = DEFAULT_TOLERANCE_S,
                    min_dwell_s: float | None = None, cold_start: bool = False) -> StreamedEvaluation:
    """:func:`evaluate` over a recording that is read chunk by chunk: the same events and report, in memory that
    does not grow with the recording (the estimator carries its state from chunk to chunk)."""
    estimator = StreamingEstimator(model, min_dwell_s=min_dwell_s)
    events: list[Event] = []
    origin = begin = scored_end = fed_end = None
    count, first, last = 0, np.nan, np.nan
    for chunk in recording:
        stamps = chunk.stamps
        if origin is None:  # the same arithmetic as Recording.window
            origin = float(stamps[0])
            begin = origin + start
            scored_end = np.inf if end is None else begin + (end - start)
            fed_end = np.inf if end is None else origin + 0.0 + end
        scored = (stamps >= begin) & (stamps < scored_end)
        fed = scored if cold_start else stamps < fed_end
        rows = np.flatnonzero(fed)
        if rows.size:
            velocities = None if chunk.velocities is None else chunk.velocities[rows]
            events.extend(estimator.feed(stamps[rows], chunk.positions[rows], velocities).events)
        if scored.any():
            first = first if count else float(stamps[scored][0])
            last = float(stamps[scored][-1])
            count += int(scored.sum())
    if count < model.velocity_taps + 1:
        raise InputDataError(f"{recording.source}: {count} samples in [{start}, {end}) s: too few to evaluate")
    # The scored window's truth events (ContactTruth.window would also copy the contact signals)
    truth = {} if recording.truth is None else {name: times[(times >= begin) & (times < scored_end)]
                                                for name, times in recording.truth.events.items()}
    report = evaluation_report(
        model=model_path, bag=recording.source, samples=count, duration_s=last - first, n_modes=model.n_modes,
        emitted=events, truth=truth, start=first, end=float(np.nextafter(last, np.inf)), tolerance_s=tolerance_s,
        model_events=model.event_names)
    return StreamedEvaluation(events, report)


def score_window(emitted: list[Event], scored: Recording, *, model_path: str = "", n_modes: int = 0,
                 model_events: tuple[str, ...] | None = None, tolerance_s: float = DEFAULT_TOLERANCE_S) -> dict:
    """The ``ncd evaluate --json`` report of ``emitted`` over the scored window, from its first sample to (and
    including) its last."""
    joints = scored.joints
    truth = {} if scored.truth is None else dict(scored.truth.events)
    return evaluation_report(
        model=model_path, bag=scored.source, samples=len(joints), duration_s=joints.duration, n_modes=n_modes,
        emitted=emitted, truth=truth, start=float(joints.stamps[0]), end=float(np.nextafter(joints.stamps[-1], np.inf)),
        tolerance_s=tolerance_s, model_events=model_events,
    )


def table_rows(report: dict) -> list[str]:
    """The paper's Table I, one line per event: truth, false positives / negatives (count and %), timing."""
    def ms(value: float | None) -> str:
        return "   -  " if value is None else f"{value:6.1f}"

    lines = [f"{'event':18s} {'truth':>5s} {'FP':>4s} {'FP%':>6s} {'FN':>4s} {'FN%':>6s} "
             f"{'offset mean':>11s} {'std':>6s} {'MAE':>6s} {'delay mean':>10s} {'p95':>6s}  (ms)"]
    for name, score in report["events"].items():
        truth = score["truth"] or 1
        lines.append(
            f"{name:18s} {score['truth']:5d} {score['false_positives']:4d} "
            f"{100 * score['false_positives'] / truth:5.1f}% {score['false_negatives']:4d} "
            f"{100 * score['false_negatives'] / truth:5.1f}% {ms(score['offset_ms_mean']):>11s} "
            f"{ms(score['offset_ms_std'])} {ms(score['offset_ms_mae'])} {ms(score['delay_ms_mean']):>10s} "
            f"{ms(score['delay_ms_p95'])}" + ("" if score["emitted"] else "  (model names no such event)")
        )
    return lines
