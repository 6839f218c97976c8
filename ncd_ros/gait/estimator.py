"""The causal streaming estimator: one sample in, the current gait mode and any committed events out.

This is the code the node runs and ``ncd evaluate`` scores, so offline numbers are what the robot gets. Each
channel's indicator gives a raw mode per sample; a ``ModeFilter`` commits a switch only after it has held for
the dwell time and only along the learned transition graph (a switch the graph does not know is taken silently
after a longer hold, so the estimator cannot lock up). An event that several transitions name (the model's
voters, ``GaitModel.voters``) is emitted once a majority of them agree on it (``Ballot``). The batch path
``run`` vectorises velocities and indicators and feeds the same filters, so it gives the same modes and events
as ``update`` sample by sample; ``update`` itself computes in plain floats (``window_slope``, ``Channel.mode``):
at one sample that costs a fraction of numpy's per-call overhead.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Container, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple, cast

import numpy as np

from ncd_ros.data.recording import MAX_JOINT_VALUE
from ncd_ros.data.units import MAX_RADIANS
from ncd_ros.errors import InputDataError, brief
from ncd_ros.gait.features import causal_velocities, channel_columns, state_vector, window_slope
from ncd_ros.gait.model import Channel, GaitModel, Transition
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, Event

UNKNOWN_MODE = 255
DEFAULT_MAX_GAP_S = 0.1
# Votes on one event lie within this of the group's first: half the scoring tolerance (two true events of one
# kind are a stride apart, so they never share a group).
VOTE_WINDOW_S = DEFAULT_TOLERANCE_S / 2
# A group whose first estimate is this far behind a new vote's is forgotten (its votes have all come by then).
VOTE_MEMORY_S = 1.0
_NO_TAIL = (np.zeros(0), np.zeros(0))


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

    def starts_candidate(self, raw: int) -> bool:
        """Whether ``step(at, raw)`` would make ``raw`` a new candidate, ``at`` the first sample of its switch."""
        return self.mode is not None and raw != self.mode and raw != self._candidate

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
        """``step`` over a whole segment at once: committed mode per sample and switches (both as indices)."""
        self.reset()
        committed, switches = self.feed(raw, np.arange(len(raw)).tolist())
        self.reset()
        return committed, switches

    def feed(self, raw: np.ndarray, at: Sequence[float],
             begin: Callable[[int, int, int], float] | None = None) -> tuple[np.ndarray, list[Switch]]:
        """``step`` over the next samples, by runs of equal raw modes, continuing from the current state.

        ``at[i]`` labels sample i (its stamp or index); a switch's ``switch`` is the label where the new mode
        began (possibly in an earlier call), its ``commit`` the index in this call where it committed. A run of
        mode r with length L (plus the samples a candidate r already had) commits at the sample where the count
        reaches ``needed``: exactly what ``step`` does sample by sample, in O(runs) instead of O(samples).
        ``begin(i, source, target)``, when given, labels a candidate that starts at sample i instead of ``at[i]``
        (the estimator's interpolated crossing time); the label is carried with the candidate into later calls.
        """
        committed = np.empty(len(raw), dtype=np.int64)
        if len(raw) == 0:
            return committed, []
        if self.mode is None:
            self.mode = int(raw[0])
        run_starts = np.flatnonzero(np.concatenate([[True], raw[1:] != raw[:-1]])).tolist()
        run_ends = [*run_starts[1:], len(raw)]
        targets = raw[run_starts].tolist()
        carried = self._candidate, self._candidate_start, self._candidate_count
        mode, switches, candidate = self.mode, [], None
        for start, end, target in zip(run_starts, run_ends, targets, strict=True):
            candidate = None
            if target == mode:
                continue
            if start == 0 and carried[0] == target:
                _, label, before = carried
            else:
                label, before = (at[start] if begin is None else begin(start, mode, target)), 0
            needed = self.needed(mode, target)
            if before + end - start >= needed:
                switches.append(Switch(mode, target, label, start + needed - before - 1))
                mode = target
            else:
                candidate = (target, label, before + end - start)
        previous, current = 0, self.mode
        for switch in switches:
            committed[previous : switch.commit] = current
            previous, current = int(switch.commit), switch.target
        committed[previous:] = current
        self.mode = mode
        if candidate is None:
            self._candidate = None
        else:
            self._candidate, self._candidate_start, self._candidate_count = candidate
        return committed, switches


class EventClock:
    """Event times of committed switches, each transition's offset following its own recurrence (the stride).

    Remembers the last switch stamp of every transition; ``reset`` forgets them (a gap or a new time base).
    """

    def __init__(self) -> None:
        self._last: dict[tuple[int, int, int], float] = {}

    def reset(self) -> None:
        self._last.clear()

    def time(self, transition: Transition, switch_s: float) -> float:
        key = (transition.channel, transition.source, transition.target)
        previous = self._last.get(key)
        self._last[key] = switch_s
        return transition.event_time(switch_s, None if previous is None else switch_s - previous)


@dataclass
class _VoteGroup:
    first: float  # the first vote's estimated event time
    voters: set[tuple[int, int, int]] = field(default_factory=set)
    times: list[float] = field(default_factory=list)


class Ballot:
    """One event per majority of the transitions that name it (``GaitModel.votes_needed``).

    A vote (one transition's estimate of an event) joins the group of that event whose first estimate is within
    ``VOTE_WINDOW_S`` of its own and that has no vote of the same transition yet, or opens one; the vote that makes
    the group a majority emits the event, at the mean of the group's estimates, at that vote's stamp; later votes
    of the group are absorbed. Averaging candidates that the training window cannot tell apart cancels part of
    each one's timing error; the majority keeps a stray switch of one voter from becoming an event. An event that
    one transition names passes straight through.
    """

    def __init__(self, needed: Mapping[str, int]):
        self.needed = needed
        self._groups: dict[str, list[_VoteGroup]] = {}

    def reset(self) -> None:
        self._groups.clear()

    def vote(self, voter: tuple[int, int, int], event: Event) -> Event | None:
        needed = self.needed.get(event.name, 1)
        if needed <= 1:
            return event
        groups = [g for g in self._groups.get(event.name, []) if event.time - g.first < VOTE_MEMORY_S]
        group = next((g for g in groups if voter not in g.voters and abs(event.time - g.first) < VOTE_WINDOW_S),
                     None)
        if group is None:
            group = _VoteGroup(event.time)
            groups.append(group)
        self._groups[event.name] = groups
        group.voters.add(voter)
        group.times.append(event.time)
        if len(group.times) != needed:
            return None
        return Event(event.name, sum(group.times) / needed, event.stamp)


def crossing_time(channel: Channel, source: int, target: int, before: float, before_state: list[float], at: float,
                  state: list[float]) -> float:
    """Where the indicator's ``target``-over-``source`` score margin crosses zero between two samples, linearly.

    A switch then has a time between samples instead of the first sample of the new mode (a sample is 7-10 ms at
    100-150 Hz). ``at`` when the margin does not cross there (a NaN score, or a third mode in between).
    """
    old, new = channel.scores(before_state), channel.scores(state)
    margin_before, margin = old[target] - old[source], new[target] - new[source]
    if not margin_before < 0 <= margin:
        return at
    return before + (at - before) * (-margin_before / (margin - margin_before))


def _sample_values(values: Sequence[float], n: int, what: str, empty_ok: bool = False) -> list[float]:
    """One sample's ``n`` joint values as a list (or an empty one, if ``empty_ok``: none given);
    InvalidSample("wrong_length") for anything but n numbers."""
    if isinstance(values, np.ndarray):
        if values.shape != (n,) and not (empty_ok and values.size == 0):
            raise InvalidSample("wrong_length", f"expected {n} joint {what}, got shape {values.shape}")
        return values.tolist()
    try:
        values = list(values)
    except TypeError:
        raise InvalidSample("wrong_length", f"expected {n} joint {what}, got {type(values).__name__}") from None
    if len(values) != n and not (empty_ok and not values):
        raise InvalidSample("wrong_length", f"expected {n} joint {what}, got {len(values)}")
    return values


def _check_values(values: list[float], what: str, limit: float, stamp: float) -> None:
    """InvalidSample unless every value is a finite number within ``limit`` in magnitude: one glitch of 1e300
    would otherwise pass and poison the tracked joint offsets for minutes."""
    try:
        finite = all(map(math.isfinite, values))
        beyond = finite and max(map(abs, values)) > limit
    except TypeError:
        raise InvalidSample("wrong_length", f"joint {what} must be numbers, got {brief(values, 120)}") from None
    except OverflowError:  # an integer too large for a float
        finite, beyond = True, True
    if not finite:
        raise InvalidSample("non_finite", f"non-finite {what} at t={stamp}")
    if beyond:
        raise InvalidSample("out_of_range", f"joint {what} at t={stamp} beyond +-{limit:g}: not a joint measurement")


def _stamp(stamp: object) -> float:
    """The stamp as a finite float (a numpy scalar computes like the batch path's float64); InvalidSample if not."""
    try:
        value = float(stamp)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise InvalidSample("non_finite", f"stamp {brief(stamp)} is not a number") from None
    if not math.isfinite(value):
        raise InvalidSample("non_finite", f"non-finite stamp {value}")
    return value


class StreamingEstimator:
    """Gait mode and events from joint samples, with no look-ahead. ``positions`` follow ``model.joint_names``."""

    def __init__(self, model: GaitModel, *, min_dwell_s: float | None = None, max_gap_s: float | None = None):
        self.model = model
        self.min_dwell_s = model.min_dwell_s if min_dwell_s is None else min_dwell_s
        self.max_gap_s = DEFAULT_MAX_GAP_S if max_gap_s is None else max_gap_s
        dwell, resync = filter_lengths(self.min_dwell_s, model.sample_rate_hz)
        # The channels that give the mode, then the voters; a voter's transitions index all of them, and only
        # its named ones announce anything.
        n_modal = len(model.channels)
        channels = (*model.channels, *model.voters)
        transitions = (*model.transitions, *(replace(t, channel=t.channel + n_modal)
                                             for t in model.voter_transitions))
        self._transitions = {(t.channel, t.source, t.target): t for t in transitions
                             if t.event or t.channel < n_modal}
        self._filters = [ModeFilter(dwell, resync, {(t.source, t.target) for t in transitions if t.channel == c})
                         for c in range(len(channels))]
        self._columns = [channel_columns(c.joint_indices, len(model.joint_names)) for c in channels]
        self._channels = tuple(zip(range(len(channels)), channels, self._columns, self._filters, strict=True))
        self._n_modal = n_modal
        self._ballot = Ballot(model.votes_needed)
        self._taps = model.velocity_taps
        self._stamps: deque[float] = deque(maxlen=self._taps)  # the last `taps` samples, oldest first
        self._positions: deque[list[float]] = deque(maxlen=self._taps)
        self._last_stamp: float | None = None
        self._backward_run: tuple[float, float] | None = None  # first and last stamp of samples before the last
        self._before_jump: float | None = None  # the last stamp before the last sample, if that one jumped forward
        self._clock = EventClock()
        self._offsets = model.offset_tracker()
        self._previous: tuple[float, list[float]] | None = None  # stamp and state of the last sample with a state
        self._crossings: dict[int, tuple[float, float]] = {}  # channel: (candidate's first stamp, crossing time)
        self._tail = _NO_TAIL  # batch path: the last samples of the current segment, for the next chunk's velocities
        self._last_state: tuple[float, np.ndarray] | None = None  # batch path: the segment's last stamp and state
        self._fed = 0  # batch path: rows fed since the last reset, to name a bad row

    @property
    def offset_drift(self) -> list[float]:
        """The joint-angle offset drift removed now, per joint in ``model.joint_names`` (rad)."""
        return self._offsets.drift

    def reset(self) -> None:
        """Start over as new: everything ``_restart`` forgets, and the tracked joint offsets, which start again from
        the training window's (an offset that persists is found again within about ten seconds)."""
        self._restart()
        self._offsets.restart()
        self._last_stamp = None
        self._backward_run = None
        self._before_jump = None
        self._fed = 0

    def _restart(self) -> None:
        """A gap in the stream or a new time base (both paths): filters, velocity history and event clock start
        over. The tracked joint offsets are kept: a gap in the messages does not move the joints on the limb, and
        starting them again from the training window's cost events for seconds after a 0.3 s gap with a shifted
        exoskeleton (docs/reliability.md)."""
        self._clock.reset()
        self._ballot.reset()
        self._previous = None
        self._crossings.clear()
        self._stamps.clear()
        self._positions.clear()
        self._tail = _NO_TAIL
        self._last_state = None
        for mode_filter in self._filters:
            mode_filter.reset()

    def _event(self, channel: int, switch: Switch, switch_stamp: float, commit_stamp: float) -> Event | None:
        """The event a committed switch announces (through the ``Ballot``): none when it is off the learned graph,
        on a voter's unnamed transition, or a vote short of a majority."""
        key = (channel, switch.source, switch.target)
        transition = self._transitions.get(key)
        if transition is None:
            return None
        return self._ballot.vote(key, Event(self.model.transition_name(transition),
                                            self._clock.time(transition, switch_stamp), commit_stamp))

    # --- one sample -----------------------------------------------------------------------------------------
    def update(self, stamp: float, positions: Sequence[float], velocities: Sequence[float] | None = None
               ) -> StepOutput:
        """One sample: its mode, and the events it commits."""
        stamp = _stamp(stamp)
        positions, velocities = self._validate(stamp, positions, velocities)
        # a gap, or a stamp from before the last one that _validate accepted as a new time base
        step = None if self._last_stamp is None else stamp - self._last_stamp
        reset = step is not None and not 0 < step <= self.max_gap_s
        if reset:
            self._restart()
        self._before_jump = self._last_stamp if step is not None and step > self.max_gap_s else None
        self._last_stamp = stamp
        self._backward_run = None
        self._stamps.append(stamp)
        self._positions.append(positions)
        corrected = self._offsets.step(positions, step)
        if velocities is None:
            if len(self._stamps) < self._taps:
                return StepOutput(UNKNOWN_MODE, reset=reset)
            velocities = window_slope(self._stamps, self._positions)
        state = corrected + velocities
        previous, self._previous = self._previous, (stamp, state)
        events = []
        for index, channel, columns, mode_filter in self._channels:
            channel_state = [state[column] for column in columns]
            raw = channel.mode(channel_state)
            source = mode_filter.mode
            if previous is not None and source is not None and mode_filter.starts_candidate(raw):
                self._crossings[index] = (stamp, crossing_time(channel, source, raw, previous[0],
                                                               [previous[1][column] for column in columns], stamp,
                                                               channel_state))
            switch = mode_filter.step(stamp, raw)
            if switch is None:
                continue
            first, crossing = self._crossings.get(index, (None, switch.switch))
            if (event := self._event(index, switch, crossing if first == switch.switch else switch.switch,
                                     stamp)) is not None:
                events.append(event)
        # every filter has a mode after its first step
        modes = cast(list[int], [f.mode for f in self._filters[:self._n_modal]])
        return StepOutput(self.model.mode_id(modes), tuple(events), reset)

    def _validate(
        self, stamp: float, positions: Sequence[float], velocities: Sequence[float] | None
    ) -> tuple[list[float], list[float] | None]:
        n = len(self.model.joint_names)
        positions = _sample_values(positions, n, "positions")
        _check_values(positions, "positions", MAX_RADIANS, stamp)
        if self._last_stamp is not None and stamp <= self._last_stamp and not self._new_time_base(stamp):
            raise InvalidSample("stamp_not_increasing", f"stamp {stamp} is not after the previous {self._last_stamp}")
        if velocities is None or self.model.velocity_source != "measured":
            return positions, None
        velocities = _sample_values(velocities, n, "velocities", empty_ok=True)
        if not velocities:
            return positions, None
        _check_values(velocities, "velocities", MAX_JOINT_VALUE, stamp)
        return positions, velocities

    def _new_time_base(self, stamp: float) -> bool:
        """Whether ``stamp``, not after the last accepted one, continues an increasing run of such samples that
        has lasted longer than ``max_gap_s`` in its own time. A stray stamp is rejected; a run that long means
        the publisher's clock was reset (or it restarted), and rejecting until the old time came back would
        give 255 for as long as the clock went back, so the estimator starts over on the new time base instead.

        Right after a forward jump, a stamp that goes on from just before it (within ``max_gap_s``) is that time
        base at once: the jump was one stray stamp far ahead, and waiting ``max_gap_s`` for the run would reject
        every sample meanwhile.
        """
        if self._before_jump is not None and self._before_jump < stamp <= self._before_jump + self.max_gap_s:
            return True
        if self._backward_run is None or stamp <= self._backward_run[1]:
            self._backward_run = (stamp, stamp)
            return False
        self._backward_run = (self._backward_run[0], stamp)
        return stamp - self._backward_run[0] > self.max_gap_s

    # --- batch ----------------------------------------------------------------------------------------------
    def run(self, stamps: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None = None) -> BatchOutput:
        """The same output as ``update`` on every sample in turn, vectorised (``ModeFilter.feed`` works on runs).

        A recording ``update`` would reject part of is rejected whole: ``InvalidSample`` names the row.
        """
        self.reset()
        try:
            return self.feed(stamps, positions, velocities)
        finally:
            self.reset()

    def feed(self, stamps: np.ndarray, positions: np.ndarray, velocities: np.ndarray | None = None) -> BatchOutput:
        """The next chunk of a recording, vectorised: chunks fed in turn give exactly the modes and events of
        ``run`` over their concatenation, so a long recording is estimated in bounded memory. The state carried
        from one chunk to the next: the filters (a pending candidate keeps its interpolated switch time), the last
        ``velocity_taps`` samples, the segment's last state (a candidate starting at a chunk's first row is
        interpolated from it), the event clock (each transition's last switch, for stride-scaled offsets) and the
        tracked joint offsets.
        """
        stamps = np.asarray(stamps, dtype=float)
        positions = np.asarray(positions, dtype=float)
        # velocities only where the model reads them: ros2_control's joint_state_broadcaster sends NaN for a joint
        # without a velocity interface, and a model that estimates its own must take those samples
        measured = np.asarray(velocities, dtype=float) if (
            velocities is not None and self.model.velocity_source == "measured") else None
        finite = np.isfinite(positions).all(axis=1) & np.isfinite(stamps)
        if measured is not None:
            finite &= np.isfinite(measured).all(axis=1)
        bad = np.flatnonzero(~finite)
        if bad.size:
            raise InvalidSample("non_finite", f"non-finite stamp, position or measured velocity in row "
                                              f"{self._fed + bad[0]}")
        limits = [("position", positions, MAX_RADIANS)]
        if measured is not None:
            limits.append(("velocity", measured, MAX_JOINT_VALUE))
        for what, values, limit in limits:
            beyond = np.flatnonzero((np.abs(values) > limit).any(axis=1))
            if beyond.size:
                raise InvalidSample("out_of_range", f"joint {what} beyond +-{limit:g} in row "
                                                    f"{self._fed + beyond[0]}: not a joint measurement")
        # steps[k] is the step into row k + first (the first row of a continued recording steps from the last chunk)
        first = 1 if self._last_stamp is None else 0
        steps = np.diff(stamps if first else np.concatenate([[self._last_stamp], stamps]))
        backward = np.flatnonzero(steps <= 0)
        if backward.size:
            raise InvalidSample("stamp_not_increasing",
                                f"stamp in row {self._fed + first + int(backward[0])} is not after the previous one")
        modes = np.full(len(stamps), UNKNOWN_MODE, dtype=np.int64)
        events: list[Event] = []
        starts = np.flatnonzero(steps > self.max_gap_s) + first  # rows after a gap
        row_steps = np.concatenate([[np.nan], steps]) if first else steps  # the step into each row (NaN: none)
        for number, segment in enumerate(np.split(np.arange(len(stamps)), starts[starts > 0])):
            if number > 0 or (starts.size and starts[0] == 0):
                self._restart()
            corrected = self._offsets.batch(positions[segment], row_steps[segment])
            if measured is not None:
                seg_velocities = measured[segment]
            else:
                tail_stamps, tail_positions = self._tail
                seg_stamps = np.concatenate([tail_stamps, stamps[segment]])
                seg_positions = np.concatenate([tail_positions.reshape(-1, positions.shape[1]), positions[segment]])
                seg_velocities = causal_velocities(seg_stamps, seg_positions, self._taps)[len(tail_stamps):]
                self._tail = seg_stamps[-(self._taps - 1):], seg_positions[-(self._taps - 1):]
            finite = np.isfinite(seg_velocities).all(axis=1)
            rows = segment[finite]
            if rows.size == 0:
                continue
            states = state_vector(corrected[finite], seg_velocities[finite])
            at = stamps[rows].tolist()
            channel_modes: list[np.ndarray] = []
            switches: list[tuple[int, int, Switch]] = []
            for index, channel, columns, mode_filter in self._channels:
                channel_states = states[:, columns]
                committed, found = mode_filter.feed(
                    channel.modes(channel_states), at, self._crossing(channel, columns, at, channel_states))
                if index < self._n_modal:  # a voter's modes are not published
                    channel_modes.append(committed)
                switches.extend((int(switch.commit), index, switch) for switch in found)
            # in the order update() meets them: by commit sample, then channel (the Ballot counts in that order)
            for commit, index, switch in sorted(switches, key=lambda s: (s[0], s[1])):
                if (event := self._event(index, switch, switch.switch, at[commit])) is not None:
                    events.append(event)
            modes[rows] = self.model.mode_ids(np.stack(channel_modes, axis=1))
            self._last_state = at[-1], states[-1]
        if stamps.size:
            self._last_stamp = float(stamps[-1])
        self._fed += len(stamps)
        return BatchOutput(modes, events)

    def _crossing(self, channel: Channel, columns: list[int], at: list[float],
                  channel_states: np.ndarray) -> Callable[[int, int, int], float]:
        """The batch path's ``crossing_time`` of a candidate starting at row i of this chunk's states (row 0 is
        interpolated from the segment's last state of the previous chunk, as ``update`` does from its last sample).
        """
        last = self._last_state

        def begin(i: int, source: int, target: int) -> float:
            if i > 0:
                return crossing_time(channel, source, target, at[i - 1], channel_states[i - 1].tolist(), at[i],
                                     channel_states[i].tolist())
            if last is None:
                return at[0]
            return crossing_time(channel, source, target, last[0], last[1][columns].tolist(), at[0],
                                 channel_states[0].tolist())

        return begin
