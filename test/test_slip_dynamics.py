"""SLIP hybrid dynamics: energy conservation, exact guard crossings, the hop timing stated in the notes."""

from __future__ import annotations

import numpy as np
import pytest

from ncd_ros.slip.dynamics import (
    FLIGHT,
    STANCE,
    SlipParams,
    SlipSimulator,
    analytic_mode,
    energy,
    guard,
    initial_state,
    step,
)

PARAMS = SlipParams()


def drop(seconds: float, state: np.ndarray | None = None) -> tuple[list, list]:
    simulator = SlipSimulator(PARAMS, 0.01, initial_state() if state is None else state)
    energies, crossings = [], []
    for _ in range(round(seconds / simulator.dt)):
        simulator.advance(np.zeros(2))
        energies.append(energy(simulator.state, simulator.mode, PARAMS))
        crossings.extend(simulator.crossings)
    return energies, crossings


def test_energy_is_conserved_without_control() -> None:
    energies, crossings = drop(5.0, np.array([0.0, 0.3, 2.0, 0.0, 0.05]))
    assert len(crossings) >= 4  # several stances and flights were crossed
    assert np.ptp(energies) < 1e-6 * energies[0]


def test_hop_timing_from_rest_at_two_metres() -> None:
    _, crossings = drop(3.0)
    touchdown, liftoff, second_touchdown = (c.time for c in crossings[:3])
    assert touchdown == pytest.approx(np.sqrt(2 * 1.0 / PARAMS.gravity), abs=1e-6)  # a free fall of 1 m
    assert 0.33 < liftoff - touchdown < 0.39  # ~0.36 s stance
    assert second_touchdown - liftoff == pytest.approx(2 * np.sqrt(2 * 1.0 / PARAMS.gravity), abs=1e-5)


def test_crossings_lie_exactly_on_the_guard_and_switch_the_mode() -> None:
    state, mode = np.array([0.0, 0.5, 1.05, -2.0, 0.1]), FLIGHT
    state, mode, crossings, fell = step(state, mode, np.zeros(2), 0.05, PARAMS)
    assert not fell and [c.new_mode for c in crossings] == [STANCE]
    assert abs(guard(crossings[0].state, PARAMS)) < 1e-9
    assert mode == STANCE == analytic_mode(state, PARAMS)


def test_control_is_clipped_and_acts_only_in_its_mode() -> None:
    flight = np.array([0.0, 0.0, 1.5, 0.0, 0.0])
    moved, _, _, _ = step(flight, FLIGHT, np.array([30.0, 100.0]), 0.01, PARAMS)
    assert moved[4] - moved[0] == pytest.approx(PARAMS.max_toe_speed * 0.01)  # toe speed capped at 5 m/s
    assert moved[3] == pytest.approx(-PARAMS.gravity * 0.01)  # thrust does nothing in flight


def test_a_hopper_landing_on_a_flat_leg_falls() -> None:
    simulator = SlipSimulator(PARAMS, 0.01, np.array([0.0, 3.0, 0.9, 0.0, -0.4]))
    for _ in range(200):
        simulator.advance(np.zeros(2))
    assert simulator.fallen and simulator.state[2] == pytest.approx(PARAMS.fall_height)
