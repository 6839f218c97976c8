"""Offline evaluation: the node's causal estimator run over a recording and scored against its contact truth."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, replace

import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.data.recording import ContactTruth, Recording, RecordingChunks
from ncd_ros.errors import InputDataError
from ncd_ros.gait.estimator import BatchOutput, StreamingEstimator, filter_lengths
from ncd_ros.gait.features import causal_velocities, channel_columns, tracked_state
from ncd_ros.gait.metrics import evaluation_report
from ncd_ros.gait.model import GaitModel, channel_events
from ncd_ros.gait.naming import ModeTrack, learn_transitions
from ncd_ros.gait.phase import PhaseError, PhaseRuns, StridePhases, phase_error, stride_phases, truth_phase
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, Event

EVENTS_CSV_HEADER = ("name", "time_s", "stamp_s")


@dataclass(frozen=True)
class Evaluation:
    recording: Recording  # what the estimator was fed
    output: BatchOutput
    report: dict
    phases: dict[str, np.ndarray]  # the node's phase per side at each fed sample (NaN: unknown)

    @property
    def scored_events(self) -> list[Event]:
        """The emitted events whose time lies in the scored window, the ones the report counts (the estimator
        may have run from before the window's start, see ``evaluate``)."""
        return _in_scored_window(self.output.events, self.report)


def _in_scored_window(events: list[Event], report: dict) -> list[Event]:
    start, end = report["start_s"], report["end_s"]
    return [event for event in events if start <= event.time < end]


def write_events_csv(events: list[Event], path: str | os.PathLike) -> None:
    """One row per event: its name, its estimated time and the stamp of the sample that emitted it (s, in the
    recording's time base, as on the node's ``events`` topic), written atomically."""
    with atomic_output(path) as tmp, tmp.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(EVENTS_CSV_HEADER)
        writer.writerows((event.name, repr(float(event.time)), repr(float(event.stamp))) for event in events)


def _too_few(source: str, count: int, start: float, end: float | None, read_s: float) -> InputDataError:
    """With an end, a reader stops a little past it: what was read is then not the recording's length."""
    length = f"of a {read_s:.1f} s recording" if end is None else f"of the {read_s:.1f} s read"
    return InputDataError(f"{source}: {count} samples in {_span(start, end)} {length}: too few to evaluate")


def _span(start: float, end: float | None) -> str:
    """The evaluated window [start, end) as the error messages name it."""
    return f"[{start:g} s, {'the end' if end is None else f'{end:g} s'})"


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
        raise _too_few(recording.source, len(scored.joints), start, end, recording.joints.duration)
    fed = scored if cold_start else recording.window(0.0, None if end is None else end)
    joints = fed.joints
    estimator = StreamingEstimator(model, min_dwell_s=min_dwell_s)
    # a new estimator fed once is ``run``, which would forget the tracked offsets the report gives at the end
    output = estimator.feed(joints.stamps, joints.positions, joints.velocities)
    report = score_window(output.events, recording, scored, model_path=model_path, n_modes=model.n_modes,
                          model_events=model.event_names, tolerance_s=tolerance_s)
    phases = stride_phases(joints.stamps, output.events, model.event_names, max_gap_s=estimator.max_gap_s)
    report["phase"] = score_phase(phases, joints.stamps, recording, scored)
    report["offset_drift_deg"] = offset_drift_deg(model, estimator)
    return Evaluation(fed, output, report, phases)


def offset_drift_deg(model: GaitModel, estimator: StreamingEstimator) -> dict[str, float] | None:
    """The joint-offset drift the estimator removes at the end of its run, per joint, in degrees: what the node's
    diagnostics report, and a check of the data's angles against the training's (a flipped sign, another zero).
    None for a model that tracks no offsets (its drift would read 0 whatever the data)."""
    if not model.tracks_offsets:
        return None
    return {name: round(math.degrees(value), 2)
            for name, value in zip(model.joint_names, estimator.offset_drift, strict=True)}


def score_phase(phases: dict[str, np.ndarray], stamps: np.ndarray, recording: Recording, scored: Recording
                ) -> dict[str, dict]:
    """Per side with true heel strikes: the error of ``phases`` (at ``stamps``) against the truth phase, over
    the samples of the scored window (the truth phase uses every true heel strike of ``recording``, so the
    strides that straddle the window's edges count too)."""
    return _phase_scores(phases, stamps, recording.truth, scored.joints.stamps[0], scored.joints.stamps[-1])


def _phase_scores(phases: dict[str, np.ndarray], stamps: np.ndarray, truth: ContactTruth | None, first: float,
                  last: float) -> dict[str, dict]:
    """:func:`score_phase` over the samples stamped ``first`` to ``last`` (the scored window's), ``truth`` the
    recording's."""
    if truth is None:
        return {}
    window = (stamps >= first) & (stamps <= last)
    report = {}
    for side, estimate in phases.items():
        heel_strikes = truth.events.get(f"{side}_heel_strike")
        if heel_strikes is not None and len(heel_strikes) >= 2:
            report[side] = phase_error(estimate[window], truth_phase(stamps[window], heel_strikes))
    return report


def phase_line(report: dict) -> str | None:
    """The text line of the phase error, or None when there is no truth phase to score against."""
    if not report.get("phase"):
        return None
    cells = [f"{side} {'-' if score['rmse_pct'] is None else format(score['rmse_pct'], '.1f')}"
             f" (n = {score['samples']}, coverage {100 * score['coverage']:.0f} %)"
             for side, score in report["phase"].items()]
    return "gait phase RMSE, % of stride: " + ", ".join(cells)


@dataclass(frozen=True)
class StreamedEvaluation:
    events: list[Event]
    report: dict

    @property
    def scored_events(self) -> list[Event]:
        """As :attr:`Evaluation.scored_events`."""
        return _in_scored_window(self.events, self.report)


def evaluate_chunks(model: GaitModel, recording: RecordingChunks, *, model_path: str = "", start: float = 0.0,
                    end: float | None = None, tolerance_s: float = DEFAULT_TOLERANCE_S,
                    min_dwell_s: float | None = None, cold_start: bool = False) -> StreamedEvaluation:
    """:func:`evaluate` over a recording that is read chunk by chunk: the same events and report, phase included,
    in memory that grows with the recording only by the scored samples' stamps and a few numbers per stride (the
    estimator and the phase carry their state from chunk to chunk; the phase error needs the truth, known once all
    is read, so each chunk's phases are kept as :class:`PhaseRuns` and scored at the end)."""
    estimator = StreamingEstimator(model, min_dwell_s=min_dwell_s)
    phaser = StridePhases(model.event_names, max_gap_s=estimator.max_gap_s)
    events: list[Event] = []
    kept_phases: list[tuple[np.ndarray, PhaseRuns]] = []  # the fed stamps and phases of chunks with scored samples
    origin = begin = scored_end = fed_end = None
    count, first, last, read_until = 0, np.nan, np.nan, np.nan
    for chunk in recording:
        stamps = chunk.stamps
        if not len(stamps):
            continue
        if origin is None:  # the same arithmetic as Recording.window
            origin = float(stamps[0])
            begin = origin + start
            scored_end = np.inf if end is None else begin + (end - start)
            fed_end = np.inf if end is None else origin + 0.0 + end
        read_until = float(stamps[-1])
        scored = (stamps >= begin) & (stamps < scored_end)
        fed = scored if cold_start else stamps < fed_end
        rows = np.flatnonzero(fed)
        if rows.size:
            velocities = None if chunk.velocities is None else chunk.velocities[rows]
            emitted = estimator.feed(stamps[rows], chunk.positions[rows], velocities).events
            events.extend(emitted)
            runs = phaser.feed_runs(stamps[rows], emitted)
            if scored[rows].any():
                kept_phases.append((stamps[rows], runs))
        if scored.any():
            first = first if count else float(stamps[scored][0])
            last = float(stamps[scored][-1])
            count += int(scored.sum())
    if count < model.velocity_taps + 1:
        raise _too_few(recording.source, count, start, end, 0.0 if origin is None else read_until - origin)
    # every truth event read, as in score_window: the scorer counts the window's and pairs those at its edges
    truth = {} if recording.truth is None else dict(recording.truth.events)
    report = evaluation_report(
        model=model_path, bag=recording.source, samples=count, duration_s=last - first, n_modes=model.n_modes,
        emitted=events, truth=truth, start=first, end=float(np.nextafter(last, np.inf)), tolerance_s=tolerance_s,
        model_events=model.event_names)
    report["phase"] = _chunked_phase_scores(kept_phases, phaser.sides, recording.truth, first, last)
    report["offset_drift_deg"] = offset_drift_deg(model, estimator)
    return StreamedEvaluation(events, report)


def _chunked_phase_scores(kept: list[tuple[np.ndarray, PhaseRuns]], sides: tuple[str, ...],
                          truth: ContactTruth | None, first: float, last: float) -> dict[str, dict]:
    """:func:`_phase_scores` of phases kept chunk by chunk (stamps and :class:`PhaseRuns`), scored chunk by chunk
    with :class:`PhaseError` so that neither the phases nor their truth phase are ever held whole."""
    if truth is None:
        return {}
    heel_strikes = {column: times for column, side in enumerate(sides)
                    if (times := truth.events.get(f"{side}_heel_strike")) is not None and len(times) >= 2}
    errors = {column: PhaseError() for column in heel_strikes}
    for stamps, runs in kept:
        window = (stamps >= first) & (stamps <= last)
        phases, stamps = runs.values(stamps)[window], stamps[window]
        for column, error in errors.items():
            error.add(phases[:, column], truth_phase(stamps, heel_strikes[column]))
    return {sides[column]: error.result() for column, error in errors.items()}


def score_window(emitted: list[Event], recording: Recording, scored: Recording, *, model_path: str = "",
                 n_modes: int = 0, model_events: tuple[str, ...] | None = None,
                 tolerance_s: float = DEFAULT_TOLERANCE_S) -> dict:
    """The ``ncd evaluate --json`` report of ``emitted`` over ``scored``, a window of ``recording``, from its first
    sample to (and including) its last.

    The truth is the whole recording's, and the truth events counted are the window's: an emitted event at the
    window's edge pairs with its own truth event just outside it and counts neither way (not as a false positive),
    and an emitted event just outside the window pairs with that one rather than with a truth event inside
    (``gait.metrics.score_event_name``)."""
    joints = scored.joints
    truth = {} if recording.truth is None else dict(recording.truth.events)
    start, end = scored_span(scored)
    return evaluation_report(
        model=model_path, bag=scored.source, samples=len(joints), duration_s=joints.duration, n_modes=n_modes,
        emitted=emitted, truth=truth, start=start, end=end, tolerance_s=tolerance_s, model_events=model_events,
    )


def scored_span(scored: Recording) -> tuple[float, float]:
    """The [start, end) that ``score_window`` scores: from the window's first sample to (and including) its last."""
    stamps = scored.joints.stamps
    return float(stamps[0]), float(np.nextafter(stamps[-1], np.inf))


def name_after_the_fact(model: GaitModel, recording: Recording, tolerance_s: float = DEFAULT_TOLERANCE_S
                        ) -> GaitModel:
    """``model`` (trained without truth) with each channel's transitions named from ``recording``'s contact
    truth exactly as training names them, so that a truth-free decomposition can be scored like any other."""
    if recording.truth is None:
        raise InputDataError(f"{recording.source}: no contact truth to name the transitions from")
    joints = recording.joints
    velocities = (joints.velocities if model.velocity_source == "measured" and joints.velocities is not None
                  else causal_velocities(joints.stamps, joints.positions, model.velocity_taps))
    states = tracked_state(model.offset_tracker(), joints.stamps, joints.positions, velocities)
    valid = np.isfinite(states).all(axis=1)
    lengths = filter_lengths(model.min_dwell_s, model.sample_rate_hz)
    truth = recording.truth_events
    transitions = []
    for index, channel in enumerate(model.channels):
        channel_states = states[:, channel_columns(channel.joint_indices, len(joints.joint_names))]
        events = {name: truth[name] for name in channel_events(channel.name, truth)}
        transitions.extend(learn_transitions(index, ModeTrack.of_channel(channel, joints.stamps, channel_states, valid),
                                             events, lengths, tolerance_s))
    return replace(model, transitions=tuple(transitions))


def table_rows(report: dict) -> list[str]:
    """The paper's Table I, one line per event: truth, false positives / negatives (count and %), timing."""
    def ms(value: float | None) -> str:
        # rounded first, so a small negative delay prints 0.0, not -0.0
        return "   -  " if value is None else f"{round(value, 1) + 0.0:6.1f}"

    def percent(count: int, truth: int) -> str:
        return f"{100 * count / truth:5.1f}%" if truth else "    - "  # a rate of no truth event is undefined

    lines = [f"{'event':18s} {'truth':>5s} {'FP':>4s} {'FP%':>6s} {'FN':>4s} {'FN%':>6s} "
             f"{'offset mean':>11s} {'std':>6s} {'MAE':>6s} {'delay mean':>10s} {'p95':>6s}  (ms)"]
    for name, score in report["events"].items():
        lines.append(
            f"{name:18s} {score['truth']:5d} {score['false_positives']:4d} "
            f"{percent(score['false_positives'], score['truth'])} {score['false_negatives']:4d} "
            f"{percent(score['false_negatives'], score['truth'])} {ms(score['offset_ms_mean']):>11s} "
            f"{ms(score['offset_ms_std'])} {ms(score['offset_ms_mae'])} {ms(score['delay_ms_mean']):>10s} "
            f"{ms(score['delay_ms_p95'])}" + ("" if score["emitted"] else "  (model names no such event)")
        )
    return lines
