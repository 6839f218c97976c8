"""Naming a channel's mode transitions after the gait events they precede, and the events they then emit.

Shared by the truth-guided search (``gait.training``), the peers' calibration and the after-the-fact naming of a
model trained without truth: the switches of a channel's raw indicator output (``ModeTrack``), the transition
graph whose edges recur, each event assigned to the edge that recurs with it most consistently
(``name_transitions``), its offset re-centred on the switches the estimator's own filter commits
(``learn_transitions``), and the events that filter then emits (``transition_events``), scored by ``event_cost``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ncd_ros.gait.cycle import cycle_edges
from ncd_ros.gait.estimator import DEFAULT_MAX_GAP_S, EventClock, ModeFilter, Switch, crossing_time
from ncd_ros.gait.metrics import calibrated_offset, score_event_name
from ncd_ros.gait.model import Channel, Transition
from ncd_ros.vocabulary import Event

# A switch that anticipates its event by a ms adds about this fraction of a to the timing error once the gait
# drifts from the training window (a constant offset does not follow the few-percent stride-to-stride variability).
ANTICIPATION_ERROR = 0.05


class _AllEdges:
    """A transition graph that holds every edge: naming looks at all switches before the graph is known."""

    def __contains__(self, edge: object) -> bool:
        return True


ALL_EDGES = _AllEdges()


def event_cost(score: dict) -> float:
    """One number per event: miss and false-alarm rates dominate; timing error and lateness break ties.

    Lateness beyond 15 ms (the controller must learn of an event within 20 ms) costs as much per 20 ms as
    10 % of missed events, so transitions that precede their event win over late ones; a long anticipation
    counts ``ANTICIPATION_ERROR`` of itself as timing error, so among early transitions the closest wins.
    """
    if not score["truth"]:
        return 0.0
    rates = score["false_negatives"] / score["truth"] + score["false_positives"] / score["truth"]
    if score["matched"] == 0:
        return rates + 1.0
    lateness = max(0.0, score["delay_ms_p95"] - 15.0) / 20.0
    anticipation = ANTICIPATION_ERROR * max(0.0, -score["delay_ms_mean"])
    return rates + 0.02 * (score["offset_ms_mae"] + anticipation) / 15.0 + 0.1 * lateness


@dataclass(frozen=True)
class ModeTrack:
    """One channel's raw indicator output over a recording and the samples that count (``mask``).

    With the ``channel`` and its ``states`` (one row per stamp), a switch is timed where the indicator's margin
    crosses zero between samples, as the estimator times it (``estimator.crossing_time``); without them (a
    peer's mode sequence), at the first sample of the new mode. A track and the tracks ``outside`` makes of it
    (same channel and states, another mask) share ``crossings``, the switch times found so far: the search times
    the same switches for every fold and dwell.
    """

    stamps: np.ndarray
    raw: np.ndarray
    mask: np.ndarray
    channel: Channel | None = None
    states: np.ndarray | None = None
    crossings: dict[tuple[int, int, int, int], float] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def of_channel(cls, channel: Channel, stamps: np.ndarray, states: np.ndarray, valid: np.ndarray) -> ModeTrack:
        """The channel's indicator run on its ``states`` (-1 where a sample is not ``valid``)."""
        raw = np.full(len(stamps), -1)
        raw[valid] = channel.modes(states[valid])
        return cls(stamps, raw, valid, channel, states)

    def outside(self, start: float, end: float) -> ModeTrack:
        return replace(self, mask=self.mask & ((self.stamps < start) | (self.stamps >= end)))

    def switches(self, mode_filter: ModeFilter) -> list[Switch]:
        """The switches ``mode_filter`` commits on ``raw[mask]``, with stamps for ``switch`` and ``commit``.

        Like the estimator, the filter starts over after more than ``DEFAULT_MAX_GAP_S`` without a sample in the
        mask (a fold held out of the window), so no switch spans it; it runs on across a shorter hole.
        """
        rows = np.flatnonzero(self.mask)
        switches: list[Switch] = []
        for segment in np.split(rows, np.flatnonzero(np.diff(self.stamps[rows]) > DEFAULT_MAX_GAP_S) + 1):
            _, found = mode_filter.run(self.raw[segment])
            switches.extend(Switch(s.source, s.target, self._switch_time(s, segment),
                                   float(self.stamps[segment[int(s.commit)]])) for s in found)
        return switches

    def _switch_time(self, switch: Switch, rows: np.ndarray) -> float:
        first = int(switch.switch)
        if self.channel is None or self.states is None or first == 0:
            return float(self.stamps[rows[first]])
        before, at = int(rows[first - 1]), int(rows[first])
        key = (before, at, switch.source, switch.target)
        if key not in self.crossings:
            self.crossings[key] = crossing_time(self.channel, switch.source, switch.target, float(self.stamps[before]),
                                                self.states[before].tolist(), float(self.stamps[at]),
                                                self.states[at].tolist())
        return self.crossings[key]


def graph_filter(transitions: Sequence[Transition], lengths: tuple[int, int]) -> ModeFilter:
    """The estimator's filter of one channel: dwell along the transitions' graph, resync off it."""
    dwell, resync = lengths
    return ModeFilter(dwell, resync, {(t.source, t.target) for t in transitions})


def transition_events(track: ModeTrack, transitions: Sequence[Transition], lengths: tuple[int, int]) -> list[Event]:
    """The named events the estimator's filter (dwell and resync ``lengths``, the transitions' graph) commits, timed
    by the estimator's ``EventClock``."""
    named = {(t.source, t.target): t for t in transitions if t.event}
    clock = EventClock()
    return [Event(transition.event, clock.time(transition, s.switch), s.commit)
            for s in track.switches(graph_filter(transitions, lengths))
            if (transition := named.get((s.source, s.target))) is not None]


def learn_transitions(channel: int, track: ModeTrack, truth: dict[str, np.ndarray], lengths: tuple[int, int],
                      tolerance_s: float, names: dict[str, str] | None = None,
                      model_channel: Channel | None = None) -> list[Transition]:
    """A channel's transition graph with its events named (``name_transitions``) and their offsets calibrated on
    the switches the estimator's own filter commits, so the emitted events have a median error of zero here; each
    named transition also keeps its median recurrence (``period_s``), which its offset scales with at run time."""
    dwell, _ = lengths
    transitions = name_transitions(channel, track.switches(ModeFilter(dwell, dwell, ALL_EDGES)), truth,
                                   tolerance_s, names, model_channel)
    switches = track.switches(graph_filter(transitions, lengths))
    calibrated = []
    for transition in transitions:
        times = np.array([s.switch for s in switches if (s.source, s.target) == (transition.source, transition.target)])
        offset = (calibrated_offset(times, truth[transition.event], tolerance_s, start_s=transition.offset_s)
                  if transition.event in truth and times.size else None)
        if offset is not None:
            period = float(np.median(np.diff(times))) if times.size > 2 else 0.0
            transition = replace(transition, offset_s=offset, period_s=period)
        calibrated.append(transition)
    return calibrated


def name_transitions(channel: int, switches: Sequence[Switch], truth: dict[str, np.ndarray], tolerance_s: float,
                     names: dict[str, str] | None = None, model_channel: Channel | None = None) -> list[Transition]:
    """The transition graph of a channel, each event named after the switch that recurs with it most consistently.

    Edges seen at least a fifth as often as the most frequent one form the graph (rarer ones are indicator
    noise, taken silently by the estimator). Each truth event is assigned, greedily by cost, to a distinct edge;
    an edge is a candidate for an event when some of its switches lie within the tolerance of it, and its offset
    is ``metrics.calibrated_offset`` of the edge's switches (re-centred until the median error is zero, so a
    switch that anticipates its event by about the tolerance gets its full offset, not one clipped by it).
    """
    counts, recurring = cycle_edges(switches)
    edges = sorted(recurring)
    options = []
    for edge in edges:
        switch_times = np.array([s.switch for s in switches if (s.source, s.target) == edge])
        commits = np.array([s.commit for s in switches if (s.source, s.target) == edge])
        for event, times in truth.items():
            offset = calibrated_offset(switch_times, times, tolerance_s)
            if offset is None:
                continue
            emitted = [Event(event, s + offset, c) for s, c in zip(switch_times, commits, strict=True)]
            score = score_event_name(emitted, times, start=-np.inf, end=np.inf, tolerance_s=tolerance_s)
            options.append((event_cost(score), event, edge, offset))
    named: dict[tuple[int, int], tuple[str, float]] = {}
    for _, event, edge, offset in sorted(options):
        if edge not in named and event not in {e for e, _ in named.values()}:
            named[edge] = (event, offset)
    if names and model_channel is not None:
        for edge in edges:
            generic = f"{model_channel.mode_name(edge[0])}->{model_channel.mode_name(edge[1])}"
            if edge not in named and generic in names:
                named[edge] = (names[generic], 0.0)
    return [Transition(channel, a, b, *named.get((a, b), ("", 0.0)), count=counts[(a, b)]) for a, b in edges]
