"""The causal streaming estimator: one sample in, the current gait mode and any committed events out.

This is the code the node runs and ``ncd evaluate`` scores, so offline numbers are what the robot gets. Each
channel's indicator gives a raw mode per sample; a ``ModeFilter`` commits a switch only after it has held for
the dwell time and only along the learned transition graph (a switch the graph does not know is taken silently
after a longer hold, so the estimator cannot lock up). The batch path ``run`` vectorises velocities and
indicators and feeds the same filters, so it gives the same modes and events as ``update`` sample by sample;
``update`` itself computes in plain floats (``window_slope``, ``Channel.mode``): at one sample that costs a
fraction of numpy's per-call overhead.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Container, Sequence
from dataclasses import dataclass
from typing import NamedTuple, cast

import numpy as np

from ncd_ros.errors import InputDataError
from ncd_ros.gait.features import causal_velocities, channel_columns, state_vector, window_slope
from ncd_ros.gait.model import GaitModel
from ncd_ros.vocabulary import Event

UNKNOWN_MODE = 255
DEFAULT_MAX_GAP_S = 0.1


class InvalidSample(InputDataError):
    """A sample the estimator refuses; ``reason`` is a short key for counting (the modes, events and filters are
    untouched; only a run of stamps from before the last accepted one is remembered, see ``_new_time_base``)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class StepOutput(NamedTuple):
    mode: int
    events: tuple[Event, ...] = ()
    reset: bool = False


@dataclass(frozen=True)
class BatchOutput:
    modes: np.ndarray
    events: list[Event]


def filter_lengths(min_dwell_s: float, sample_rate_hz: float) -> tuple[int, int]:
    """Samples a new mode must hold before it commits: along the graph (dwell), and off it (resync)."""
    dwell = max(1, round(min_dwell_s * sample_rate_hz) + 1)
    return dwell, max(3 * dwell, round(0.05 * sample_rate_hz))


class Switch(NamedTuple):
    """A committed mode switch: ``switch`` is the new mode's first sample, ``commit`` the sample where it held
    long enough (stamps in the streaming path, indices in the batch path)."""

    source: int
    target: int
    switch: float
    commit: float


class ModeFilter:
    """Dwell and transition-graph filter of one channel's raw indicator output (the paper's double switches).

    A raw mode that differs from the committed one commits after ``dwell`` samples in a row when the learned
    graph has that edge, after ``resync`` samples when it has not (no event then, but no lock-up either).
    """

    def __init__(self, dwell: int, resync: int, graph: Container[tuple[int, int]]):
        self.dwell = dwell
        self.resync = resync
        self.graph = graph
        self.reset()

    def reset(self) -> None:
        self.mode: int | None = None
        self._candidate: int | None = None
        self._candidate_start = 0.0
        self._candidate_count = 0

    def needed(self, source: int, target: int) -> int:
        return self.dwell if (source, target) in self.graph else self.resync

    def step(self, at: float, raw: int) -> Switch | None:
        """Advance by one sample at ``at`` (its stamp or index); returns the switch when one commits."""
        if self.mode is None:
            self.mode = raw
            return None
        if raw == self.mode:
            self._candidate = None
            return None
        if raw != self._candidate:
            self._candidate, self._candidate_start, self._candidate_count = raw, at, 0
        self._candidate_count += 1
        if self._candidate_count < self.needed(self.mode, raw):
            return None
        switch = Switch(self.mode, raw, self._candidate_start, at)
        self.mode, self._candidate = raw, None
        return switch

    def run(self, raw: np.ndarray) -> tuple[np.ndarray, list[Switch]]:
        """``step`` over a whole segment at once, by runs of equal raw modes: committed mode per sample and switches.

        A run of mode r starting at s with length L commits at s + needed - 1 when L >= needed: exactly what
        ``step`` does sample by sample, in O(runs) instead of O(samples).
        """
        self.reset()
        committed = np.empty(len(raw), dtype=np.int64)
        if len(raw) == 0:
            return committed, []
        run_starts = np.flatnonzero(np.concatenate([[True], raw[1:] != raw[:-1]]))
        run_ends = np.append(run_starts[1:], len(raw))
        mode = int(raw[0])
        switches = []
        for start, end in zip(run_starts.tolist(), run_ends.tolist(), strict=True):
            target = int(raw[start])
            if target != mode and end - start >= self.needed(mode, target):
                switches.append(Switch(mode, target, start, start + self.needed(mode, target) - 1))
                mode = target
        previous, current = 0, int(raw[0])
        for switch in switches:
            committed[previous : switch.commit] = current
            previous, current = int(switch.commit), switch.target
        committed[previous:] = current
        self.reset()
        return committed, switches


def _sample_values(values: Sequence[float], n: int, what: str) -> list[float]:
    """One sample's ``n`` joint values as a list; InvalidSample("wrong_length") for anything but n numbers."""
    if isinstance(values, np.ndarray):
        if values.shape != (n,):
            raise InvalidSample("wrong_length", f"expected {n} joint {what}, got shape {values.shape}")
        return values.tolist()
    try:
        values = list(values)
    except TypeError:
        raise InvalidSample("wrong_length", f"expected {n} joint {what}, got {type(values).__name__}") from None
    if len(values) != n:
        raise InvalidSample("wrong_length", f"expected {n} joint {what}, got {len(values)}")
    return values


def _all_finite(values: list[float], what: str) -> bool:
    try:
        return all(map(math.isfinite, values))
    except TypeError:
        raise InvalidSample("wrong_length", f"joint {what} must be numbers, got {values!r:.120}") from None


class StreamingEstimator:
    """Gait mode and events from joint samples, with no look-ahead. ``positions`` follow ``model.joint_names``."""

    def __init__(self, model: GaitModel, *, min_dwell_s: float | None = None, max_gap_s: float | None = None):
        self.model = model
        self.min_dwell_s = model.min_dwell_s if min_dwell_s is None else min_dwell_s
        self.max_gap_s = DEFAULT_MAX_GAP_S if max_gap_s is None else max_gap_s
        dwell, resync = filter_lengths(self.min_dwell_s, model.sample_rate_hz)
        self._transitions = {(t.channel, t.source, t.target): t for t in model.transitions}
        self._filters = [ModeFilter(dwell, resync, {(t.source, t.target) for t in model.transitions if t.channel == c})
                         for c in range(len(model.channels))]
        self._columns = [channel_columns(c.joint_indices, len(model.joint_names)) for c in model.channels]
        self._channels = tuple(zip(range(len(model.channels)), model.channels, self._columns, self._filters,
                                   strict=True))
        self._taps = model.velocity_taps
        self._stamps: deque[float] = deque(maxlen=self._taps)  # the last `taps` samples, oldest first
        self._positions: deque[list[float]] = deque(maxlen=self._taps)
        self._last_stamp: float | None = None
        self._backward_run: tuple[float, float] | None = None  # first and last stamp of samples before the last

    def reset(self) -> None:
        self._stamps.clear()
        self._positions.clear()
        self._last_stamp = None
        self._backward_run = None
        for mode_filter in self._filters:
            mode_filter.reset()

    def _event(self, channel: int, switch: Switch, switch_stamp: float, commit_stamp: float) -> Event | None:
        """The event a committed switch announces: none when it is off the learned graph."""
        transition = self._transitions.get((channel, switch.source, switch.target))
        if transition is None:
            return None
        return Event(self.model.transition_name(transition), switch_stamp + transition.offset_s, commit_stamp)

    # --- one sample -----------------------------------------------------------------------------------------
    def update(
        self, stamp: float, positions: Sequence[float], velocities: Sequence[float] | None = None,
        efforts: Sequence[float] | None = None,
    ) -> StepOutput:
        """One sample (``efforts`` are accepted for interface symmetry; the current models do not use them)."""
        stamp = float(stamp)  # a numpy scalar (float32, say) computes like the batch path's float64
        positions, velocities = self._validate(stamp, positions, velocities)
        # a gap, or a stamp from before the last one that _validate accepted as a new time base
        reset = self._last_stamp is not None and not 0 < stamp - self._last_stamp <= self.max_gap_s
        if reset:
            self.reset()
        self._last_stamp = stamp
        self._backward_run = None
        self._stamps.append(stamp)
        self._positions.append(positions)
        if velocities is None:
            if len(self._stamps) < self._taps:
                return StepOutput(UNKNOWN_MODE, reset=reset)
            velocities = window_slope(self._stamps, self._positions)
        state = positions + velocities
        events = []
        for index, channel, columns, mode_filter in self._channels:
            switch = mode_filter.step(stamp, channel.mode([state[column] for column in columns]))
            if switch is not None and (event := self._event(index, switch, switch.switch, stamp)) is not None:
                events.append(event)
        modes = cast(list[int], [f.mode for f in self._filters])  # every filter has a mode after its first step
        return StepOutput(self.model.mode_id(modes), tuple(events), reset)

    def _validate(
        self, stamp: float, positions: Sequence[float], velocities: Sequence[float] | None
    ) -> tuple[list[float], list[float] | None]:
        n = len(self.model.joint_names)
        positions = _sample_values(positions, n, "positions")
        if not (math.isfinite(stamp) and _all_finite(positions, "positions")):
            raise InvalidSample("non_finite", f"non-finite stamp or position at t={stamp}")
        if self._last_stamp is not None and stamp <= self._last_stamp and not self._new_time_base(stamp):
            raise InvalidSample("stamp_not_increasing", f"stamp {stamp} is not after the previous {self._last_stamp}")
        if velocities is None or self.model.velocity_source != "measured" or len(velocities) == 0:
            return positions, None
        velocities = _sample_values(velocities, n, "velocities")
        if not _all_finite(velocities, "velocities"):
            raise InvalidSample("non_finite", f"non-finite velocity at t={stamp}")
        return positions, velocities

    def _new_time_base(self, stamp: float) -> bool:
        """Whether ``stamp``, not after the last accepted one, continues an increasing run of such samples that
        has lasted longer than ``max_gap_s`` in its own time. A stray stamp is rejected; a run that long means
        the publisher's clock was reset (or it restarted), and rejecting until the old time came back would
        give 255 for as long as the clock went back, so the estimator starts over on the new time base instead.
        """
        if self._backward_run is None or stamp <= self._backward_run[1]:
            self._backward_run = (stamp, stamp)
            return False
        self._backward_run = (self._backward_run[0], stamp)
        return stamp - self._backward_run[0] > self.max_gap_s

    # --- batch ----------------------------------------------------------------------------------------------
    def run(self, stamps: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None = None) -> BatchOutput:
        """The same output as ``update`` on every sample in turn, vectorised (``ModeFilter.run`` works on runs).

        A recording ``update`` would reject part of is rejected whole: ``InvalidSample`` names the row.
        """
        stamps = np.asarray(stamps, dtype=float)
        positions = np.asarray(positions, dtype=float)
        bad = np.flatnonzero(~np.isfinite(positions).all(axis=1) | ~np.isfinite(stamps))
        if bad.size:
            raise InvalidSample("non_finite", f"non-finite stamp or position in row {bad[0]}")
        if np.any(np.diff(stamps) <= 0):
            row = int(np.flatnonzero(np.diff(stamps) <= 0)[0]) + 1
            raise InvalidSample("stamp_not_increasing", f"stamp in row {row} is not after the previous one")
        measured = velocities is not None and self.model.velocity_source == "measured"
        modes = np.full(len(stamps), UNKNOWN_MODE, dtype=np.int64)
        events: list[tuple[int, int, Event]] = []
        for segment in np.split(np.arange(len(stamps)), np.flatnonzero(np.diff(stamps) > self.max_gap_s) + 1):
            seg_velocities = (np.asarray(velocities, dtype=float)[segment] if measured
                              else causal_velocities(stamps[segment], positions[segment], self._taps))
            rows = segment[np.isfinite(seg_velocities).all(axis=1)]
            if rows.size == 0:
                continue
            states = state_vector(positions[rows], seg_velocities[np.isfinite(seg_velocities).all(axis=1)])
            channel_modes = []
            for index, channel, columns, mode_filter in self._channels:
                committed, switches = mode_filter.run(channel.modes(states[:, columns]))
                channel_modes.append(committed)
                for switch in switches:
                    commit_row = rows[int(switch.commit)]
                    event = self._event(index, switch, stamps[rows[int(switch.switch)]], stamps[commit_row])
                    if event is not None:
                        events.append((commit_row, index, event))
            modes[rows] = self.model.mode_ids(np.stack(channel_modes, axis=1))
        self.reset()
        return BatchOutput(modes, [event for _, _, event in sorted(events, key=lambda e: (e[0], e[1]))])
