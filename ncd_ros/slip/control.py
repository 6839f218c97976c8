"""Controllers for the SLIP hopper on the learned model (the true-model controller that makes the training data
is :class:`ncd_ros.slip.expert.RaibertController`).

- :class:`SamplingMPC` knows only the learned hybrid model (:class:`ncd_ros.slip.model.HybridKoopmanModel`):
  it rolls candidate control sequences through the per-mode Koopman models, the learned indicator choosing the
  mode at every predicted step, and applies the first input of the cheapest one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ncd_ros.errors import InputDataError
from ncd_ros.slip.dynamics import SlipParams, SlipSimulator, initial_state, observation
from ncd_ros.slip.model import HybridKoopmanModel
from ncd_ros.vocabulary import SLIP_MAX_TARGET_SPEED

MAX_SPEED_ERROR = 2 * SLIP_MAX_TARGET_SPEED
"""The largest speed error (m/s) the integral takes in one step (:meth:`LearnedModelController._standard_target`):
the set-point within +-SLIP_MAX_TARGET_SPEED and the hopper's speed within the same bound, several times what it
reaches."""


@dataclass(frozen=True)
class CostWeights:
    """The paper's quadratic cost on the state ``[x_m, xdot_m, z_m, zdot_m, x_t]`` and control ``[u_s, u_t]``."""

    target: tuple[float, ...] = (0.0, 0.4, 1.6, 0.0, 0.0)
    state: tuple[float, ...] = (0.0, 50.0, 100.0, 0.0, 0.0)
    control: tuple[float, float] = (1e-3, 1e-2)
    out_of_range: float = 1e4
    """Weight of the squared excursion of a predicted state beyond the training data's range: the learned model
    is only trusted where it was fitted."""

    @classmethod
    def for_speed(cls, speed: float) -> CostWeights:
        """The default weights with a forward-speed set-point of ``speed`` m/s (the hopping height unchanged)."""
        target = list(cls.target)
        target[1] = speed
        return cls(target=tuple(target))


class LearnedModelController:
    """What both controllers on the learned model share: the cost, the actuator limits, the model's one-step
    map, and the speed set-point with integral action on the measured speed (offset-free tracking: the learned
    model's bias would otherwise leave a steady speed error). Subclasses implement ``__call__(observation)``."""

    def __init__(
        self,
        model: HybridKoopmanModel,
        weights: CostWeights | None,
        params: SlipParams | None,
        speed_integral_gain: float,
        max_speed_correction: float,
    ) -> None:
        self.model = model
        self.weights = CostWeights() if weights is None else weights
        self.params = SlipParams() if params is None else params
        self.speed_integral_gain = speed_integral_gain
        self.max_speed_correction = max_speed_correction
        self.speed_error_integral = 0.0
        self._step = model.stepper()
        self._limits = np.array([self.params.max_thrust, self.params.max_toe_speed])
        # cost in the body-frame observation [xdot_m, z_m, zdot_m, x_m - x_t] (x_m and x_t carry weight 0),
        # computed in the model's standardised coordinates
        obs_weight = np.array([self.weights.state[1], self.weights.state[2], self.weights.state[3], 0.0])
        self._state_weight = obs_weight * model.scale**2
        self._control_weight = np.asarray(self.weights.control, dtype=float)
        # the training data's range; rollouts are clipped one standard deviation beyond it to stay finite
        self._low = (model.observation_low - model.mean) / model.scale
        self._high = (model.observation_high - model.mean) / model.scale

    def _predict(self, standard: np.ndarray, controls: np.ndarray) -> np.ndarray:
        return np.clip(self._step(standard, controls), self._low - 1, self._high + 1)

    def _standard_target(self, observation: np.ndarray) -> np.ndarray:
        """Advance the speed integral by one period and return the set-point in standardised coordinates.

        The speed error integrated is clipped to +-MAX_SPEED_ERROR (10 m/s): the set-point is within
        +-SLIP_MAX_TARGET_SPEED and a hopper's speed within the same, so no hopper's error reaches it, and one
        observed speed no hopper can have (-1e6 m/s from a broken sensor or a forged message) moves the integral
        by at most 10 m/s * dt (0.1 at 0.01 s), not 1e4, which had held the correction at its limit for hours.
        The integral itself is not clamped: where a model's bias needs the whole correction (+-max_speed_correction,
        the one clip on the output), its windup keeps the correction at the limit through a hop's speed dips,
        and a clamped integral let it ease off there (seed 1 tracked 0.370 m/s at 0.4, SAC 0.299).
        The bound is not derived from :attr:`SlipParams.max_energy`: that speed, 62.6 m/s, would let one false
        sample store 0.68, more than twice what the correction may use, while a true error beyond 10 m/s
        saturates the correction within 3 steps (gain 1, 0.3 m/s, 0.01 s) whether clipped or not.
        """
        error = np.clip(self.weights.target[1] - observation[0], -MAX_SPEED_ERROR, MAX_SPEED_ERROR)
        self.speed_error_integral += error * self.model.dt
        limit = self.max_speed_correction
        correction = np.clip(self.speed_integral_gain * self.speed_error_integral, -limit, limit)
        target = np.array([self.weights.target[1] + correction, self.weights.target[2], self.weights.target[3], 0.0])
        return (target - self.model.mean) / self.model.scale

    def _standard(self, observation: np.ndarray) -> np.ndarray:
        return (np.asarray(observation, dtype=float) - self.model.mean) / self.model.scale

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The control to apply now for the body-frame ``observation``."""
        raise NotImplementedError


class SamplingMPC(LearnedModelController):
    """Random-shooting MPC on the learned hybrid model, warm-started from its previous plan.

    Every step it perturbs the shifted previous plan with ``n_samples`` smooth random sequences, rolls all of
    them ``horizon`` steps through the model (the indicator picks each sample's mode at each step), and keeps
    the cheapest sequence; the nominal plan is always one of the candidates, so the plan never gets worse by
    resampling. Predicted states beyond the training data's range are penalised (``CostWeights.out_of_range``).
    """

    def __init__(
        self,
        model: HybridKoopmanModel,
        weights: CostWeights | None = None,
        params: SlipParams | None = None,
        horizon: int = 40,
        n_samples: int = 24,
        noise: tuple[float, float] = (4.0, 0.3),
        speed_integral_gain: float = 1.0,
        max_speed_correction: float = 0.3,
        seed: int = 0,
    ) -> None:
        super().__init__(model, weights, params, speed_integral_gain, max_speed_correction)
        self.horizon = horizon
        self.n_samples = n_samples
        self.noise = np.asarray(noise, dtype=float)
        self.rng = np.random.default_rng(seed)
        self.plan = np.zeros((horizon, 2))

    def rollout_cost(self, standard: np.ndarray, target: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Cost of each control sequence (S, H, 2) from the standardised state ``standard``."""
        model = self.model
        states = np.broadcast_to(standard, (len(controls), len(standard))).copy()
        range_weight = self.weights.out_of_range * model.scale**2
        cost = np.einsum("shu,u->s", controls**2, self._control_weight)
        for k in range(controls.shape[1]):
            states = self._predict(states, controls[:, k])
            excursion = states - np.clip(states, self._low, self._high)
            cost += np.square(states - target) @ self._state_weight + np.square(excursion) @ range_weight
        return cost * model.dt

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Control for the current body-frame observation; call once per control period."""
        target = self._standard_target(observation)
        nominal = np.vstack([self.plan[1:], self.plan[-1:]])
        perturbation = self.rng.normal(size=(self.n_samples - 1, self.horizon, 2)) * self.noise
        perturbation = np.cumsum(perturbation, axis=1) / np.sqrt(np.arange(1, self.horizon + 1))[None, :, None]
        candidates = np.concatenate([nominal[None], nominal[None] + perturbation])
        candidates = np.clip(candidates, -self._limits, self._limits)
        best = int(np.argmin(self.rollout_cost(self._standard(observation), target, candidates)))
        self.plan = candidates[best]
        return self.plan[0].copy()


class SequentialActionController(LearnedModelController):
    """Discrete Sequential Action Control on the learned model (Ansari & Murphey 2016; Abraham et al. 2017).

    Each period: roll the model ``horizon`` steps under the nominal control (zero), run the adjoint backwards
    (``rho_N = dl/ds_N``, ``rho_k = dl/ds_k + (df/ds_k)^T rho_{k+1}``; Jacobians by finite differences, the
    input map ``h`` exact since the model is affine in ``u``), and apply the closed-form action that drives the
    mode-insertion gradient to ``alpha_gain`` times the nominal cost: ``u* = (Lambda + R)^-1 h^T rho alpha_d``,
    ``Lambda = h^T rho rho^T h`` (nominal control zero), saturated to the actuator limits. Re-solved every
    period, so the action is applied at the current time for one period.
    """

    def __init__(
        self,
        model: HybridKoopmanModel,
        weights: CostWeights | None = None,
        params: SlipParams | None = None,
        horizon: int = 60,
        alpha_gain: float = -5.0,
        speed_integral_gain: float = 1.0,
        max_speed_correction: float = 0.3,
        finite_difference: float = 1e-4,
    ) -> None:
        super().__init__(model, weights, params, speed_integral_gain, max_speed_correction)
        self.horizon = horizon
        self.alpha_gain = alpha_gain
        self.finite_difference = finite_difference

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """Control for the current body-frame observation; call once per control period."""
        target = self._standard_target(observation)
        n, horizon, dt = len(self.model.mean), self.horizon, self.model.dt
        states = np.empty((horizon + 1, n))
        states[0] = self._standard(observation)
        zero = np.zeros((1, 2))
        for k in range(horizon):
            states[k + 1] = self._step(states[k : k + 1], zero)[0]
        nominal_cost = float(np.sum(np.square(states[1:] - target) @ self._state_weight) * dt)
        # Jacobians of every step at once: the nominal points and their perturbations in one batch
        offsets = np.vstack([np.zeros(n), self.finite_difference * np.eye(n)])
        points = (states[:horizon, None, :] + offsets[None]).reshape(-1, n)
        moved = self._step(points, np.zeros((len(points), 2))).reshape(horizon, n + 1, n)
        jacobian_t = (moved[:, 1:, :] - moved[:, :1, :]) / self.finite_difference  # [k, j, i] = d f_i / d s_j
        cost_gradient = 2 * self._state_weight * (states - target) * dt  # dl/ds at every predicted state
        adjoint = cost_gradient[horizon]  # rho_N; the cost counts states 1..N
        for k in range(horizon - 1, 0, -1):
            adjoint = cost_gradient[k] + jacobian_t[k] @ adjoint  # rho_k
        input_map = np.stack([self._step(states[:1], unit[None])[0] - moved[0, 0] for unit in np.eye(2)], axis=1)
        gradient = input_map.T @ adjoint  # dJ/du_0 = h^T rho_1
        # (g g^T + R)^-1 g alpha_d in closed form (Sherman-Morrison): no solve, no singular matrix
        weighted = gradient / self._control_weight
        with np.errstate(over="ignore", invalid="ignore"):
            action = weighted * self.alpha_gain * nominal_cost / (1.0 + gradient @ weighted)
        if not np.isfinite(action).all():  # the nominal rollout left the model's range and diverged
            return np.zeros(2)
        return np.clip(action, -self._limits, self._limits)


@dataclass(frozen=True)
class ClosedLoopRun:
    """A closed-loop run: states before each step (T, 5), controls, learned modes, controller step times (s):
    wall clock, and the CPU time of the controller's thread (which a busy machine's preemption does not
    inflate)."""

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    learned_modes: np.ndarray
    step_seconds: np.ndarray
    step_cpu_seconds: np.ndarray
    target_speed: float
    fell: bool

    def summary(self, settle_seconds: float = 5.0) -> dict[str, float | bool | None]:
        """The run's figures: mean speed after ``settle_seconds``, height, fall, step-time percentiles
        (None where the run ended before ``settle_seconds``)."""
        after = self.times >= settle_seconds
        if after.sum() >= 2:
            elapsed = self.times[after][-1] - self.times[after][0]
            mean_speed = float((self.states[after][-1, 0] - self.states[after][0, 0]) / elapsed)
        else:
            mean_speed = None
        height = self.states[after, 2]
        apexes = height[1:-1][(height[1:-1] >= height[:-2]) & (height[1:-1] > height[2:])]
        return {
            "mean_speed": mean_speed,
            "target_speed": self.target_speed,
            "min_height": float(self.states[:, 2].min()),
            "mean_height": float(height.mean()) if after.any() else None,
            "mean_apex_height": float(apexes.mean()) if len(apexes) else None,
            "fell": self.fell,
            "step_ms_p50": float(np.percentile(self.step_seconds, 50) * 1e3),
            "step_ms_p99": float(np.percentile(self.step_seconds, 99) * 1e3),
            "step_cpu_ms_p99": float(np.percentile(self.step_cpu_seconds, 99) * 1e3),
        }


def run_closed_loop(
    controller: LearnedModelController,
    seconds: float,
    *,
    pushes: tuple[tuple[float, float], ...] = (),
    start: np.ndarray | None = None,
) -> ClosedLoopRun:
    """Hop the true hopper for ``seconds`` with ``controller`` (which knows only its learned model).

    ``pushes`` are (time s, added forward speed m/s) impulses. Stops early if the hopper falls. A run that
    rounds to no step is refused (it has no figures), and so is a push after its last step (never applied).
    """
    simulator = SlipSimulator(controller.params, controller.model.dt, initial_state() if start is None else start)
    n = round(seconds / simulator.dt)
    if n < 1:
        raise InputDataError(f"a {seconds:g} s run rounds to no control step of the model ({simulator.dt:g} s each)")
    last_step_s = (n - 1) * simulator.dt
    if late := [f"{when:g}:{delta:g}" for when, delta in pushes if when > last_step_s + 1e-9]:
        raise InputDataError(f"push {' '.join(late)} (time:speed): after the run's last step ({last_step_s:g} s "
                             f"of a {seconds:g} s run), it would never be applied")
    pending = sorted(pushes)
    states, controls, modes, step_seconds, step_cpu_seconds = [], [], [], [], []
    for _ in range(n):
        while pending and pending[0][0] <= simulator.time + 1e-9:
            simulator.push(pending.pop(0)[1])
        observed = observation(simulator.state)
        began, began_cpu = time.perf_counter(), time.thread_time()
        u = controller(observed)
        step_seconds.append(time.perf_counter() - began)
        step_cpu_seconds.append(time.thread_time() - began_cpu)
        states.append(simulator.state.copy())
        controls.append(u)
        modes.append(int(controller.model.predict_mode(observed)[0]))
        simulator.advance(u)
        if simulator.fallen:
            break
    dt = simulator.dt
    return ClosedLoopRun(
        np.arange(len(states)) * dt, np.array(states), np.array(controls), np.array(modes),
        np.array(step_seconds), np.array(step_cpu_seconds), controller.weights.target[1], simulator.fallen,
    )


CONTROLLERS = {"sampling": SamplingMPC, "sac": SequentialActionController}
"""The controllers on the learned model, by the name the CLI and the MPC node take."""
