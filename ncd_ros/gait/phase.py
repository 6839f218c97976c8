"""Continuous gait phase per leg for controllers: 0 at heel strike, rising to 1 at the next (pure Python, no ROS).

Exoskeleton controllers index their assistance profiles by the percent of the stride, so a phase is
estimated causally from what the estimator commits and the forecaster expects:

- a leg's stride starts at its latest heel strike whose estimated time has passed (an event announced before
  it happens starts the new stride at its time, not at the sample that announced it);
- the phase rises linearly towards 1 at the forecaster's expected time of that leg's next heel strike;
- whenever that forecast changes (each committed event re-anchors it, see :mod:`ncd_ros.gait.forecast`), the ramp
  continues from the phase it has reached now towards 1 at the new forecast, so the phase never jumps and
  never runs backwards within a stride; past the forecast (the heel strike is overdue) it holds at 1.

The phase is NaN (unknown) until the leg has had a heel strike and the forecaster has a stride estimate for it,
and after a reset. :class:`GaitPhase` is what the node runs per sample; :class:`StridePhases` feeds the same
classes from a batch of events exactly as the node would, for ``ncd evaluate``; :func:`truth_phase` and
:func:`phase_error` score it against the phase computed from contact truth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ncd_ros.gait.forecast import EventForecaster
from ncd_ros.vocabulary import SIDES, Event

UNKNOWN_PHASE = math.nan


class HeldRamp(NamedTuple):
    """A leg's ramp as it stands after an update, for the samples that follow it while nothing changes."""

    anchor_phase: float
    anchor_time: float
    span: float  # forecast heel strike minus anchor_time

    def at(self, stamps: np.ndarray) -> np.ndarray:
        """The ramp at ``stamps``: ``_LegPhase._ramp`` element by element, in the same arithmetic."""
        if self.span <= 0.0:
            return np.full(len(stamps), self.anchor_phase if self.anchor_phase <= 1.0 else 1.0)
        phase = self.anchor_phase + (1.0 - self.anchor_phase) * (stamps - self.anchor_time) / self.span
        return np.minimum(1.0, np.maximum(self.anchor_phase, phase))


class _LegPhase:
    """One leg's ramp: stride start, where the ramp was last re-anchored, and the heel strike it aims at."""

    __slots__ = ("anchor_phase", "anchor_time", "heel_strikes", "stride_start", "target")

    def __init__(self) -> None:
        self.heel_strikes: list[float] = []  # announced heel strike times not yet passed, plus the latest passed
        self.stride_start: float | None = None
        self.anchor_time = 0.0
        self.anchor_phase = 0.0
        self.target: float | None = None

    def update(self, now: float, expected: float | None) -> float:
        # the stride starts at the latest announced heel strike whose time has come
        while self.heel_strikes and self.heel_strikes[0] <= now:
            start = self.heel_strikes.pop(0)
            if self.stride_start is None or start > self.stride_start:
                self.stride_start, self.anchor_time, self.anchor_phase, self.target = start, start, 0.0, None
        if self.stride_start is None or expected is None or expected <= self.stride_start:
            return UNKNOWN_PHASE
        if expected != self.target:
            if self.target is not None:  # continue from where the old ramp is now
                self.anchor_phase, self.anchor_time = self._ramp(now), now
            self.target = expected
        return self._ramp(now)

    def _ramp(self, now: float) -> float:
        assert self.target is not None  # update() sets it before any ramp is read
        span = self.target - self.anchor_time
        if span <= 0.0:
            return self.anchor_phase if self.anchor_phase <= 1.0 else 1.0
        phase = self.anchor_phase + (1.0 - self.anchor_phase) * (now - self.anchor_time) / span
        return min(1.0, max(self.anchor_phase, phase))

    def hold(self, expected: float | None) -> HeldRamp | None:
        """What :meth:`update` returns after its last call, with the same ``expected``, while no announced heel
        strike comes due: the ramp it last read (None: unknown)."""
        if self.stride_start is None or expected is None or expected <= self.stride_start:
            return None
        assert expected == self.target  # update() re-anchored on it
        return HeldRamp(self.anchor_phase, self.anchor_time, self.target - self.anchor_time)


class GaitPhase:
    """The stride phase of each side from the committed events and the forecasts of its next heel strike.

    Per sample: :meth:`observe` every event committed at it, then :meth:`update` with the sample's stamp and
    ``EventForecaster.forecast(stamp)``. Sides follow ``sides``; a side whose heel strike the model does not
    emit stays NaN.
    """

    def __init__(self, sides: Sequence[str] = SIDES) -> None:
        self.sides = tuple(sides)
        self._heel_strike = {f"{side}_heel_strike": index for index, side in enumerate(self.sides)}
        self.reset()

    def reset(self) -> None:
        """Forget the strides (after a gap in the input or a restart): NaN until the next heel strike."""
        self._legs = [_LegPhase() for _ in self.sides]

    def observe(self, name: str, time: float) -> None:
        """An emitted event; only heel strikes start strides (others move the forecasts)."""
        index = self._heel_strike.get(name)
        if index is not None:
            heel_strikes = self._legs[index].heel_strikes
            heel_strikes.append(time)
            heel_strikes.sort()

    def update(self, now: float, forecasts: Mapping[str, float]) -> tuple[float, ...]:
        """Phase of each side at ``now`` in [0, 1], NaN where unknown."""
        return tuple(leg.update(now, forecasts.get(name))
                     for name, leg in zip(self._heel_strike, self._legs, strict=True))

    def hold(self, forecasts: Mapping[str, float]) -> tuple[HeldRamp | None, ...]:
        """Per side, the ramp that :meth:`update` follows after a call with the same ``forecasts``, at samples at
        which no event is observed, no forecast changes and no heel strike comes due (:meth:`next_due`)."""
        return tuple(leg.hold(forecasts.get(name)) for name, leg in zip(self._heel_strike, self._legs, strict=True))

    def next_due(self) -> float:
        """The earliest announced heel strike not yet passed (inf if none): where :meth:`hold` must stop."""
        return min((leg.heel_strikes[0] for leg in self._legs if leg.heel_strikes), default=math.inf)


@dataclass(frozen=True)
class PhaseRuns:
    """The phases of a chunk in a few numbers: the rows that went through :meth:`GaitPhase.update` with their
    values, and between them runs of rows that follow one :class:`HeldRamp` per side (a few per stride instead
    of 16 bytes a sample; :meth:`values` gives the phases at the chunk's stamps)."""

    updated_rows: np.ndarray
    updated: np.ndarray  # one row per updated row, one column per side
    run_rows: np.ndarray  # (first row, stop row) of each run
    ramps: np.ndarray  # run x side x HeldRamp's fields, NaN where the phase is unknown

    def values(self, stamps: np.ndarray) -> np.ndarray:
        """The phases at the chunk's ``stamps`` (one column per side, NaN where unknown)."""
        phases = np.full((len(stamps), self.updated.shape[1]), np.nan)
        phases[self.updated_rows] = self.updated
        for (first, stop), ramps in zip(self.run_rows.tolist(), self.ramps.tolist(), strict=True):
            for column, ramp in enumerate(ramps):
                if not math.isnan(ramp[0]):
                    phases[first:stop, column] = HeldRamp(*ramp).at(stamps[first:stop])
        return phases


class StridePhases:
    """The phase the node publishes at every sample, per side, from the events it committed, fed chunk by chunk.

    The same classes and the same order as the node's callback: the events emitted at a sample go to the
    forecaster and to :class:`GaitPhase`, then the phase is read with that sample's forecasts. A stamp gap of
    more than ``max_gap_s`` (where the node's estimator restarts) resets both. Chunks fed in turn (each with the
    events committed at its samples) give the phases of one :func:`stride_phases` over their concatenation. The
    node calls :meth:`step` at every sample and :meth:`restart` when its estimator restarts; :meth:`feed_runs`
    calls them at the samples where something changes.
    """

    def __init__(self, event_names: Sequence[str], *, history: int = 8, max_gap_s: float = math.inf,
                 sides: Sequence[str] = SIDES) -> None:
        self.max_gap_s = max_gap_s
        self._forecaster = EventForecaster(event_names, history=history)
        self._phase = GaitPhase(sides)
        self._previous: float | None = None
        self.sides = self._phase.sides

    def restart(self) -> None:
        """Forget the stride (the estimator restarted: a gap, a fault): phase and forecasts start afresh."""
        self._forecaster.reset()
        self._phase.reset()

    def step(self, stamp: float, events: Sequence[Event]) -> tuple[tuple[float, ...], dict[str, float]]:
        """One sample: the ``events`` committed at ``stamp`` observed, then each side's phase and the forecast of
        each next event. Gaps are the caller's to tell (:meth:`restart`)."""
        for event in events:
            self._forecaster.observe(event.name, event.time)
            self._phase.observe(event.name, event.time)
        forecasts = self._forecaster.forecast(stamp)
        return self._phase.update(stamp, forecasts), forecasts

    def feed(self, stamps: np.ndarray, events: Sequence[Event]) -> np.ndarray:
        """Phases of the next ``stamps`` (one column per side, NaN where unknown); ``events`` were committed at
        these samples (their ``stamp`` is one of them)."""
        return self.feed_runs(stamps, events).values(np.asarray(stamps, dtype=float))

    def feed_runs(self, stamps: np.ndarray, events: Sequence[Event]) -> PhaseRuns:
        """:meth:`feed` as :class:`PhaseRuns`, to keep a chunk's phases without 16 bytes a sample.

        The samples at which something changes (an event is committed, a gap resets, an announced event's time
        or a heel strike comes due) go through :meth:`GaitPhase.update` one by one, exactly as on the node; the
        runs between them, where the node's phase only follows the ramp its last update set, through
        :meth:`GaitPhase.hold`, the same arithmetic over the run at once (tested equal to feeding every
        sample through ``update``)."""
        forecaster, phase = self._forecaster, self._phase
        stamps = np.asarray(stamps, dtype=float)
        ordered = sorted(events, key=lambda event: event.stamp)
        updated_rows: list[int] = []
        updated: list[tuple[float, ...]] = []
        run_rows: list[tuple[int, int]] = []
        ramps: list[list[tuple[float, float, float]]] = []
        # rows where the estimator restarts, and where each committed event is first observed
        steps = np.diff(stamps, prepend=np.nan if self._previous is None else self._previous)
        gaps = [*np.flatnonzero(steps > self.max_gap_s).tolist(), len(stamps)]
        event_rows = np.searchsorted(stamps, [event.stamp for event in ordered], side="left").tolist()
        event_rows.append(len(stamps))
        in_order = bool(np.all(steps[1:] >= 0.0))
        next_event = next_gap = 0
        row = 0
        while row < len(stamps):
            stamp = float(stamps[row])
            if row == gaps[next_gap]:
                self.restart()
                next_gap += 1
            first_event = next_event
            while next_event < len(ordered) and ordered[next_event].stamp <= stamp:
                next_event += 1
            phases, forecasts = self.step(stamp, ordered[first_event:next_event])
            updated_rows.append(row)
            updated.append(phases)
            # the run after this row keeps these forecasts and ramps until the next event, gap or due time
            due = min(phase.next_due(), forecaster.next_change(stamp))
            stop = min(event_rows[next_event], gaps[next_gap],
                       int(np.searchsorted(stamps, due, side="left")) if math.isfinite(due) else len(stamps))
            if not in_order:  # the runs are found by searching the stamps
                stop = row + 1
            if stop > row + 1:
                run_rows.append((row + 1, stop))
                ramps.append([(math.nan,) * 3 if ramp is None else ramp for ramp in phase.hold(forecasts)])
            row = max(stop, row + 1)
        if len(stamps):
            self._previous = float(stamps[-1])
        sides = len(phase.sides)
        return PhaseRuns(np.array(updated_rows, dtype=np.intp), np.array(updated, dtype=float).reshape(-1, sides),
                         np.array(run_rows, dtype=np.intp).reshape(-1, 2),
                         np.array(ramps, dtype=float).reshape(-1, sides, len(HeldRamp._fields)))


def stride_phases(stamps: np.ndarray, events: Sequence[Event], event_names: Sequence[str], *,
                  history: int = 8, max_gap_s: float = math.inf, sides: Sequence[str] = SIDES
                  ) -> dict[str, np.ndarray]:
    """:class:`StridePhases` over a whole recording at once, per side."""
    phaser = StridePhases(event_names, history=history, max_gap_s=max_gap_s, sides=sides)
    phases = phaser.feed(stamps, events)
    return {side: phases[:, column] for column, side in enumerate(phaser.sides)}


def truth_phase(stamps: np.ndarray, heel_strikes: np.ndarray) -> np.ndarray:
    """The phase from contact truth: (t - HS_k) / (HS_k+1 - HS_k) between two true heel strikes, else NaN."""
    stamps = np.asarray(stamps, dtype=float)
    heel_strikes = np.asarray(heel_strikes, dtype=float)
    phase = np.full(len(stamps), np.nan)
    if heel_strikes.size < 2:
        return phase
    stride = np.searchsorted(heel_strikes, stamps, side="right") - 1
    inside = (stride >= 0) & (stride < heel_strikes.size - 1)
    start = heel_strikes[stride[inside]]
    phase[inside] = (stamps[inside] - start) / (heel_strikes[stride[inside] + 1] - start)
    return phase


class PhaseError:
    """:func:`phase_error` accumulated over pieces of a recording (e.g. stride by stride, chunk by chunk): sums of
    squared and absolute error and counts, so the samples need not be kept. One :meth:`add` of the whole arrays
    gives :func:`phase_error` exactly; pieces give it up to the rounding of the sums (far below the report's 0.01 %)."""

    def __init__(self) -> None:
        self.squared = self.absolute = 0.0
        self.scored = self.defined = 0

    def add(self, estimate: np.ndarray, truth: np.ndarray) -> None:
        """Score the samples where ``truth`` is defined (NaN elsewhere) against ``estimate`` (NaN: no estimate)."""
        defined = np.isfinite(truth)
        scored = defined & np.isfinite(estimate)
        difference = (estimate[scored] - truth[scored] + 0.5) % 1.0 - 0.5
        self.squared += float(np.sum(difference ** 2))
        self.absolute += float(np.sum(np.abs(difference)))
        self.scored += int(scored.sum())
        self.defined += int(defined.sum())

    def result(self) -> dict:
        """As :func:`phase_error`."""
        if not self.scored:
            return {"rmse_pct": None, "mae_pct": None, "samples": 0, "coverage": 0.0}
        return {"rmse_pct": round(float(100.0 * np.sqrt(self.squared / self.scored)), 2),
                "mae_pct": round(float(100.0 * (self.absolute / self.scored)), 2),
                "samples": self.scored,
                "coverage": round(self.scored / self.defined, 4)}


def phase_error(estimate: np.ndarray, truth: np.ndarray) -> dict:
    """RMSE in percent of the stride over the samples where the truth phase is defined.

    The difference is taken around the circle (an estimate of 0.99 against a truth of 0.01 is 2 %, not 98 %),
    since phase 1 of one stride is phase 0 of the next. ``coverage``: the share of those samples that had an
    estimate (NaN before the first stride estimate).
    """
    error = PhaseError()
    error.add(estimate, truth)
    return error.result()
