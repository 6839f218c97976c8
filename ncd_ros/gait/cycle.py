"""Choosing a decomposition without contact truth: how regularly its mode switches repeat, and how well they
cover the stride.

Walking repeats, so a sound decomposition of it passes through the same modes in the same order once per
stride: each edge of its cycle (the switches that recur) comes back at one common period, with little spread
from stride to stride, and few switches fall outside the cycle. Indicator noise, a cluster of sensor noise or
a mode that splits a phase arbitrarily breaks that: off-cycle switches, an edge that recurs twice in some
strides and not at all in others, edges of different periods (:func:`cycle_irregularity`). Regular is not
enough: the events to be named later (heel strike, toe-off) lie somewhere in the stride, unknown without
truth, and each needs a switch near it; the longest stretch of the stride without a switch
(:func:`largest_phase_gap`) bounds how far an event can be from the nearest one. :func:`cycle_cost` adds the
two; every term is a dimensionless fraction, so candidates of any window, basis or mode count compare on one
scale. Pure numpy: no truth, and no time constant of any recording.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

CYCLE_FLOOR = 0.2  # an edge is on the cycle when seen at least this fraction as often as the most frequent one
NO_CYCLE = 10.0  # the irregularity of a decomposition without a repeating cycle: worse than any irregular one

Switches = Sequence[tuple[int, int, float, float]]  # (source, target, switch stamp, commit stamp)


def cycle_edges(switches: Switches) -> tuple[Counter, list[tuple[int, int]]]:
    """Edge counts, and the edges seen at least ``CYCLE_FLOOR`` times as often as the most frequent (and twice):
    the recurring ones (``naming`` names only those)."""
    counts = Counter((source, target) for source, target, _, _ in switches)
    if not counts:
        return counts, []
    floor = max(2, CYCLE_FLOOR * max(counts.values()))
    return counts, [edge for edge, count in counts.items() if count >= floor]


def _stamps(switches: Switches, edge: tuple[int, int]) -> np.ndarray:
    return np.array([stamp for source, target, stamp, _ in switches if (source, target) == edge])


def cycle_irregularity(switches: Switches, min_edges: int = 2) -> float:
    """0 for a perfectly periodic cycle of switches; larger the less the switches repeat stride to stride.

    ``switches`` are one channel's, as the mode filter commits them over a recording. The cost is the sum of:
    the mean absolute deviation of each cycle edge's intervals from their median, relative to it (stride-to-
    stride spread); the largest relative difference between an edge's median interval and the cycle's (every
    cycle edge recurs once per stride); the fraction of switches off the cycle. A channel with fewer than
    ``min_edges`` cycle edges (a gait channel needs one per event it must mark: two per leg it spans), or an
    edge seen fewer than three times, has no cycle that serves: :data:`NO_CYCLE`.
    """
    counts, cycle = cycle_edges(switches)
    if len(cycle) < max(2, min_edges):  # there and back at the least
        return NO_CYCLE
    spreads, periods = [], []
    for edge in cycle:
        intervals = np.diff(_stamps(switches, edge))
        if len(intervals) < 2:
            return NO_CYCLE
        period = float(np.median(intervals))
        spreads.append(float(np.mean(np.abs(intervals - period))) / period)
        periods.append(period)
    common = float(np.median(periods))
    period_mismatch = max(abs(period - common) for period in periods) / common
    off_cycle = 1.0 - sum(counts[edge] for edge in cycle) / sum(counts.values())
    return float(np.mean(spreads)) + period_mismatch + off_cycle


def largest_phase_gap(switches: Switches) -> float:
    """The longest stretch of the stride (as a fraction of it) with no cycle edge; 1.0 without a cycle.

    Phases are taken against the occurrences of the most frequent edge (phase 0); each other cycle edge sits at
    the circular mean of its occurrences' phases.
    """
    counts, cycle = cycle_edges(switches)
    if not cycle:
        return 1.0
    reference = max(cycle, key=lambda edge: counts[edge])
    marks = _stamps(switches, reference)
    phases = [0.0]
    for edge in cycle:
        times = _stamps(switches, edge)
        times = times[(times >= marks[0]) & (times < marks[-1])]
        if edge == reference or not len(times):
            continue
        stride = np.searchsorted(marks, times, side="right") - 1
        fraction = (times - marks[stride]) / (marks[stride + 1] - marks[stride])
        phases.append(float(np.angle(np.mean(np.exp(2j * np.pi * fraction))) / (2 * np.pi)) % 1.0)
    ordered = np.sort(phases)
    return float(np.max(np.diff(np.append(ordered, ordered[0] + 1.0))))


def cycle_cost(switches: Switches, min_edges: int = 2) -> float:
    """The truth-free cost of one channel's decomposition: irregularity plus the largest phase gap."""
    return cycle_irregularity(switches, min_edges) + largest_phase_gap(switches)
