"""The truth-free criterion: a regular cycle of switches that covers the stride costs little, anything else more."""

import numpy as np
import pytest

from ncd_ros.gait.cycle import NO_CYCLE, cycle_cost, cycle_irregularity, largest_phase_gap
from ncd_ros.gait.naming import ModeTrack
from ncd_ros.gait.training import Group, truth_free_costs


def cycle(phases: list[float], strides: int = 15, period: float = 1.2, jitter: float = 0.0, seed: int = 0
          ) -> list[tuple[int, int, float, float]]:
    """A channel going 0 -> 1 -> ... -> 0 once per stride, switching at the given phases (fractions of it)."""
    rng = np.random.default_rng(seed)
    n = len(phases)
    switches = []
    for stride in range(strides):
        for mode, phase in enumerate(phases):
            stamp = (stride + phase) * period + rng.normal(0.0, jitter)
            switches.append((mode, (mode + 1) % n, stamp, stamp + 0.01))
    return switches


def test_a_periodic_cycle_is_perfectly_regular_and_its_gap_is_the_longest_phase():
    switches = cycle([0.0, 0.6])
    assert cycle_irregularity(switches) == pytest.approx(0.0, abs=1e-9)
    assert largest_phase_gap(switches) == pytest.approx(0.6)
    assert largest_phase_gap(cycle([0.0, 0.1, 0.35, 0.6])) == pytest.approx(0.4)


def test_jitter_and_switches_off_the_cycle_cost_more():
    regular = cycle_irregularity(cycle([0.0, 0.6]))
    jittered = cycle_irregularity(cycle([0.0, 0.6], jitter=0.05))
    noisy = [*cycle([0.0, 0.6]), (0, 2, 3.3, 3.31), (2, 0, 3.35, 3.36), (1, 2, 9.1, 9.11)]
    assert regular < jittered < 0.2
    assert cycle_irregularity(noisy) > regular
    assert cycle_irregularity(noisy) == pytest.approx(3 / 33)  # the off-cycle fraction


def test_an_edge_that_recurs_twice_per_stride_breaks_the_common_period():
    switches = cycle([0.0, 0.5]) + [(0, 1, (s + 0.25) * 1.2, 0.0) for s in range(15)]
    switches.sort(key=lambda s: s[2])
    assert cycle_irregularity(switches) > 0.4


def test_too_few_cycle_edges_is_no_cycle():
    assert cycle_irregularity([]) == NO_CYCLE
    assert cycle_irregularity(cycle([0.0])) == NO_CYCLE  # one self-repeating edge
    assert cycle_irregularity(cycle([0.0, 0.6]), min_edges=4) == NO_CYCLE  # a leg pair needs four
    assert cycle_irregularity(cycle([0.0, 0.6], strides=2)) == NO_CYCLE  # one interval says nothing
    assert largest_phase_gap([]) == 1.0


def test_the_cost_prefers_a_cycle_that_covers_the_stride():
    assert cycle_cost(cycle([0.0, 0.3, 0.6, 0.8])) < cycle_cost(cycle([0.0, 0.6])) < cycle_cost(cycle([0.0, 0.9]))


def test_a_cycle_that_is_regular_only_behind_the_dwell_filter_loses():
    """Three modes whose 1/3-stride boundary flickers for two samples each stride, against a clean stance/swing
    split: at 20 ms dwell the flicker is hidden and the three-mode cycle covers the stride better (lower cost
    there), but ranked by ``truth_free_costs`` (its worst dwell counts) the clean split wins at every dwell."""
    rate, period, strides = 100.0, 1.2, 15
    stamps = np.arange(0.0, strides * period, 1.0 / rate)
    phase = (stamps % period) / period
    clean = np.where(phase < 0.6, 0, 1)
    flicker = np.digitize(phase, [1 / 3, 2 / 3])
    boundary = np.flatnonzero(np.diff(flicker) == 1)[::2]  # the 0 -> 1 boundary of every stride
    flicker[np.concatenate([boundary - 1, boundary + 2])] = 1 - flicker[np.concatenate([boundary - 1, boundary + 2])]
    group, dwells = Group("left", (0,), ()), (0.0, 0.02)
    mask = np.ones(len(stamps), dtype=bool)
    clean_costs = truth_free_costs(group, ModeTrack(stamps, clean, mask), dwells, rate)
    flicker_costs = truth_free_costs(group, ModeTrack(stamps, flicker, mask), dwells, rate)
    own = {d: c - max(clean_costs.values()) for d, c in clean_costs.items()}
    flicker_own = {d: c - max(flicker_costs.values()) for d, c in flicker_costs.items()}
    assert flicker_own[0.02] < own[0.02]  # behind the filter the flickering cycle looks better
    assert max(flicker_costs.values()) > max(clean_costs.values())
    assert min(flicker_costs.values()) > min(clean_costs.values())
