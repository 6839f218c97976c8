"""The spring-loaded inverted pendulum (SLIP) hopper: the paper's known hybrid system, used as ground truth.

State ``x = [x_m, xdot_m, z_m, zdot_m, x_t]`` (mass position and velocity, toe horizontal position), control
``u = [u_s, u_t]`` (leg thrust, acting in stance; toe velocity relative to the mass, acting in flight). The
guard ``phi(x) = z_m (1 - l0 / l_s)`` is the toe height of a rest-length leg pointing at the toe: stance iff
``phi <= 0``. The reset map is the identity, so only the vector field switches.

Integration holds ``u`` over each control period and stops at every guard crossing (``solve_ivp`` events),
so the mode switches at the true crossing time, not at the next sample.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ncd_ros.vocabulary import SLIP_STEP_S

STATE_NAMES = ("x_m", "xdot_m", "z_m", "zdot_m", "x_t")
CONTROL_NAMES = ("u_s", "u_t")
FLIGHT, STANCE = 0, 1
OBSERVATION_NAMES = ("xdot_m", "z_m", "zdot_m", "leg_dx")
"""Body-frame coordinates, what the learned model sees; ``leg_dx = x_m - x_t``."""


@dataclass(frozen=True)
class SlipParams:
    """Physical parameters and control limits (defaults of Sequential Action Control, Ansari & Murphey 2016)."""

    mass: float = 1.0
    stiffness: float = 100.0
    rest_length: float = 1.0
    gravity: float = 9.81
    max_thrust: float = 30.0
    max_toe_speed: float = 5.0
    fall_height: float = 0.2
    """Below this mass height the hopper counts as fallen (its body would hit the ground)."""
    max_start_height: float = 100.0
    """The highest the mass starts, m (the simulator node's ``initial_height`` limit): it bounds the energy of every
    state a hopper can be in (:meth:`possible`)."""

    def clip_control(self, u: np.ndarray) -> np.ndarray:
        """The control the actuators can deliver: thrust and toe speed within their limits."""
        limits = np.array([self.max_thrust, self.max_toe_speed])
        return np.clip(u, -limits, limits)

    @property
    def max_energy(self) -> float:
        """The most kinetic and gravitational energy (J) a hopper holds: twice that at rest at
        ``max_start_height``, a margin for pushes and the thrust's work."""
        return 2.0 * self.mass * self.gravity * self.max_start_height

    def possible(self, state: np.ndarray) -> bool:
        """Whether a hopper can be in ``state``: its mass not below the ground, its kinetic and gravitational
        energy within :attr:`max_energy` (the spring's share, at most k l0^2 / 2, left out). A state beyond is no
        hopper's (a broken sensor, a forged message) and only misleads a controller fed it."""
        return bool(state[2] >= 0.0 and energy(state, FLIGHT, self) <= self.max_energy)


def leg_length(x: np.ndarray) -> np.ndarray:
    """Distance from the mass to the toe's ground point, ``l_s`` (vectorised over leading axes)."""
    return np.hypot(x[..., 0] - x[..., 4], x[..., 2])


def guard(x: np.ndarray, params: SlipParams) -> np.ndarray:
    """``phi(x) = z_m (1 - l0 / l_s)``: negative when a rest-length leg would reach below the ground."""
    return x[..., 2] * (1.0 - params.rest_length / leg_length(x))


def analytic_mode(x: np.ndarray, params: SlipParams) -> np.ndarray:
    """True mode of each state (``STANCE`` iff ``phi <= 0``), the reference the learned indicator is scored on."""
    return np.where(guard(x, params) <= 0.0, STANCE, FLIGHT)


def vector_field(x: np.ndarray, u: np.ndarray, mode: int, params: SlipParams) -> np.ndarray:
    """dx/dt in ``mode`` under control ``u`` (each input acts only in its own mode)."""
    x_m, xdot, z, zdot, x_t = x
    if mode == STANCE:
        length = np.hypot(x_m - x_t, z)
        force = (params.stiffness * (params.rest_length - length) + u[0]) / (params.mass * length)
        return np.array([xdot, force * (x_m - x_t), zdot, force * z - params.gravity, 0.0])
    return np.array([xdot, 0.0, zdot, -params.gravity, xdot + u[1]])


def energy(x: np.ndarray, mode: int, params: SlipParams) -> float:
    """Mechanical energy (kinetic + gravity + spring in stance); conserved without control."""
    kinetic = 0.5 * params.mass * (x[1] ** 2 + x[3] ** 2)
    spring = 0.5 * params.stiffness * (params.rest_length - leg_length(x)) ** 2 if mode == STANCE else 0.0
    return float(kinetic + params.mass * params.gravity * x[2] + spring)


@dataclass(frozen=True)
class _TerminalEvent:
    """An event function that stops ``solve_ivp`` when it crosses zero in ``direction`` (``solve_ivp`` reads the
    ``terminal`` and ``direction`` attributes)."""

    function: Callable[[float, np.ndarray], float]
    direction: float
    terminal: bool = True

    def __call__(self, t: float, x: np.ndarray) -> float:
        return self.function(t, x)


def _crossing_event(mode: int, params: SlipParams) -> _TerminalEvent:
    """Terminal event: touchdown (phi falls through 0) in flight, liftoff (phi rises through 0) in stance."""

    def crossing(_t: float, x: np.ndarray) -> float:
        return float(guard(x, params))

    return _TerminalEvent(crossing, 1.0 if mode == STANCE else -1.0)


def _fall_event(params: SlipParams) -> _TerminalEvent:
    """Terminal event: the mass reaches ``fall_height`` (past it the stance spring would be crushed)."""

    def fall(_t: float, x: np.ndarray) -> float:
        return float(x[2] - params.fall_height)

    return _TerminalEvent(fall, -1.0)


@dataclass(frozen=True)
class Crossing:
    """A guard crossing inside a step: when (absolute time), where, and the mode entered."""

    time: float
    state: np.ndarray
    new_mode: int


def step(
    x: np.ndarray, mode: int, u: np.ndarray, dt: float, params: SlipParams, *, t0: float = 0.0, rtol: float = 1e-9
) -> tuple[np.ndarray, int, list[Crossing], bool]:
    """Advance ``dt`` with ``u`` held (after clipping to the limits), switching modes at exact guard crossings.

    Stops early, at the fall height, if the hopper falls; returns (state, mode, crossings of this step, fell).
    """
    u = params.clip_control(np.asarray(u, dtype=float))
    t, end = t0, t0 + dt
    state = np.asarray(x, dtype=float)
    crossings: list[Crossing] = []
    chattering = False
    while end - t > 1e-12:
        # On the guard with both flows pointing across it (the toe swung into the ground), a crossing at zero
        # elapsed time would repeat forever: then hold the mode for the rest of the step.
        events = (_fall_event(params),) if chattering else (_fall_event(params), _crossing_event(mode, params))
        solution = solve_ivp(
            lambda _t, s, m=mode: vector_field(s, u, m, params),
            (t, end),
            state,
            method="DOP853",
            rtol=rtol,
            atol=rtol * 1e-3,
            events=events,
        )
        state = solution.y[:, -1]
        if len(solution.t_events[0]):
            return state, mode, crossings, True
        if solution.status != 1:  # end of the step reached
            break
        crossing_time = float(solution.t_events[1][0])
        chattering = crossing_time - t <= 1e-12 and bool(crossings)
        t = crossing_time
        mode = FLIGHT if mode == STANCE else STANCE
        crossings.append(Crossing(t, state.copy(), mode))
    return state, mode, crossings, False


def observation(states: np.ndarray) -> np.ndarray:
    """Body-frame coordinates ``[xdot_m, z_m, zdot_m, x_m - x_t]`` of states ``(..., 5)``: the dynamics do not
    depend on where along the ground the hopper is."""
    states = np.asarray(states, dtype=float)
    return np.stack([states[..., 1], states[..., 2], states[..., 3], states[..., 0] - states[..., 4]], axis=-1)


def initial_state(height: float = 2.0, speed: float = 0.0, toe_offset: float = 0.0) -> np.ndarray:
    """The paper's start: mass at rest (or moving at ``speed``) at ``height``, toe under the mass."""
    return np.array([0.0, speed, height, 0.0, toe_offset])


class SlipSimulator:
    """The hopper sampled at a fixed control period: holds state, mode and time between calls (used by the node)."""

    def __init__(self, params: SlipParams | None = None, dt: float = SLIP_STEP_S,
                 state: np.ndarray | None = None) -> None:
        self.params = SlipParams() if params is None else params
        self.dt = dt
        self.reset(initial_state() if state is None else state)

    def reset(self, state: np.ndarray, time: float = 0.0) -> None:
        self.state = np.asarray(state, dtype=float).copy()
        self.mode = int(analytic_mode(self.state, self.params))
        self.time = time
        self.crossings: list[Crossing] = []
        self.fallen = bool(self.state[2] <= self.params.fall_height)

    def push(self, delta_speed: float) -> None:
        """An impulsive horizontal push: adds ``delta_speed`` to xdot_m."""
        self.state[1] += delta_speed

    def advance(self, u: np.ndarray) -> np.ndarray:
        """One control period under ``u``; returns the new state (crossings of this period in ``crossings``)."""
        if self.fallen:  # lying on the ground: nothing moves any more
            self.crossings = []
        else:
            self.state, self.mode, self.crossings, self.fallen = step(
                self.state, self.mode, u, self.dt, self.params, t0=self.time
            )
        self.time += self.dt
        return self.state
