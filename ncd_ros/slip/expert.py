"""Expert data for the SLIP example: hopping under a controller that knows the true dynamics.

:class:`RaibertController` knows the true dynamics (parameters and the analytic guard); it only generates
training data, hopping stably at commanded speeds with exploration noise so the data excites both inputs.
:func:`simulate_raibert` records such runs as :class:`Trajectory` objects, the only input of
:func:`ncd_ros.slip.learn.train`, and :func:`evaluation_trajectories` the held-out runs that score the indicator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ncd_ros.errors import InputDataError
from ncd_ros.slip.dynamics import STANCE, SlipParams, SlipSimulator, analytic_mode, energy, initial_state
from ncd_ros.vocabulary import SLIP_STEP_S


@dataclass
class RaibertController:
    """Foot placement for speed, stance thrust for hop height (Raibert 1986), on the true model.

    In flight the toe (relative to the mass) is servoed to the neutral point plus a speed correction, but only
    while the mass is above a rest-length leg's reach, so a swing never trips an early touchdown. In stance,
    the thrust pumps the energy towards that of an apex at ``apex_height`` moving at the commanded speed.
    """

    params: SlipParams = field(default_factory=SlipParams)
    speed_gain: float = 0.02
    toe_gain: float = 20.0
    energy_gain: float = 10.0
    swing_clearance: float = 0.02

    def __call__(
        self, x: np.ndarray, target_speed: float, apex_height: float, noise: np.ndarray | None = None
    ) -> np.ndarray:
        """Control for state ``x``. ``noise`` (u_s, u_t) is exploration added on top: thrust noise in stance,
        toe-speed noise (and thrust noise, which does nothing there) in flight, so that the data show each
        input's effect, and its absence, in each mode."""
        p = self.params
        noise = np.zeros(2) if noise is None else noise
        if analytic_mode(x, p) == STANCE:
            target_energy = p.mass * (p.gravity * apex_height + 0.5 * target_speed**2)
            thrust = self.energy_gain * (target_energy - energy(x, STANCE, p)) if x[3] > 0 else 0.0
            return p.clip_control(np.array([thrust, 0.0]) + noise * [1.0, 0.0])
        if x[2] <= p.rest_length + self.swing_clearance:
            return p.clip_control(noise)
        stance_time = np.pi * np.sqrt(p.mass / p.stiffness)
        toe_target = x[1] * stance_time / 2 + self.speed_gain * (x[1] - target_speed)
        return p.clip_control(np.array([0.0, self.toe_gain * (toe_target - (x[4] - x[0]))]) + noise)


@dataclass(frozen=True)
class Trajectory:
    """A sampled SLIP run: sample times, states (T, 5), the control applied after each sample (T, 2), true modes."""

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    modes: np.ndarray

    @property
    def dt(self) -> float:
        return float(self.times[1] - self.times[0])


def speed_schedule(seconds: float, seed: int, max_speed: float, hold: float) -> tuple[np.ndarray, np.ndarray]:
    """Speed and apex-height commands, changing every ``hold`` s: the speeds are evenly spread over
    [-max_speed, max_speed] in a seeded random order, so every seed covers the whole range and changes
    direction; the heights are uniform in [1.4, 1.8] m."""
    rng = np.random.default_rng(seed)
    n = int(np.ceil(seconds / hold)) + 1
    return rng.permutation(np.linspace(-max_speed, max_speed, n)), rng.uniform(1.4, 1.8, n)


def simulate_raibert(
    seconds: float,
    *,
    seed: int = 0,
    max_speed: float = 1.2,
    hold: float = 2.5,
    constant_speed: float | None = None,
    exploration: tuple[float, float] = (4.0, 0.5),
    dt: float = SLIP_STEP_S,
    params: SlipParams | None = None,
) -> Trajectory:
    """Hop under the true-model controller from the paper's start (z_m = 2 m, at rest).

    With ``constant_speed`` the command is fixed (and the apex 1.6 m); otherwise speeds and heights change every
    ``hold`` s. ``exploration`` is the std of Gaussian noise on (u_s, u_t): it makes the control's effect
    identifiable in each mode. Seeded, so the same arguments give the same trajectory.
    """
    params = SlipParams() if params is None else params
    rng = np.random.default_rng(seed)
    speeds, heights = speed_schedule(seconds, seed + 1, max_speed, hold)
    controller = RaibertController(params)
    simulator = SlipSimulator(params, dt, initial_state())
    n = round(seconds / dt)
    states, controls = np.empty((n, 5)), np.empty((n, 2))
    for k in range(n):
        if constant_speed is None:
            slot = int(k * dt // hold)
            speed, height = speeds[slot], heights[slot]
        else:
            speed, height = constant_speed, 1.6
        states[k] = simulator.state
        controls[k] = controller(simulator.state, speed, height, rng.normal(0.0, exploration))
        simulator.advance(controls[k])
        if simulator.fallen:
            raise InputDataError(f"the data-generation controller fell at t = {simulator.time:.2f} s (seed {seed})")
    return Trajectory(np.arange(n) * dt, states, controls, analytic_mode(states, params))


def evaluation_trajectories(seconds: float = 30.0, seed: int = 10) -> dict[str, Trajectory]:
    """Held-out runs for scoring the indicator (seeds far from training's): constant 0.4 m/s, and speeds
    changing every 1.5 s with direction changes; no exploration noise, so they differ from the training data."""
    return {
        "constant": simulate_raibert(seconds, seed=seed, constant_speed=0.4, exploration=(0.0, 0.0)),
        "varying": simulate_raibert(seconds, seed=seed + 10, hold=1.5, exploration=(0.0, 0.0)),
    }
