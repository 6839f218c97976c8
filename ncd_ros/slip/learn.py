"""SLIP hopper data and the learned hybrid model: NCD indicator + one Koopman-with-control model per mode.

Training (:func:`train`): NCD clusters 80 ms windows of (state, control) into modes and gives first labels;
clusters that one model explains as well as their own are merged; samples are then relabelled by which
mode's model explains their step best (a few rounds, since cleaner labels give cleaner models); the linear SVM
indicator and the per-mode models are fitted on those labels.

The learned model sees the hopper in its body frame, ``[xdot_m, z_m, zdot_m, x_m - x_t]``: the dynamics do
not depend on where along the ground the hopper is, and the absolute position (weight 0 in the paper's cost)
would leave the training range within seconds of hopping. The lift ``Psi`` of those (standardised)
coordinates, the SVM indicator on ``Psi`` and, per mode, ``s_{k+1} ~= A_m Psi(s_k) + B_m v(s_k, u_k)`` (the
state rows of a Koopman operator with control; ``v`` = the control and its products with the state) are all
the controller knows.

Model files are ``.npz`` without pickles: a JSON header (format version, basis spec, names, shapes) and plain
float arrays, so a file from an untrusted source cannot run code and a mismatch is a clear ModelFileError.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import chi2
from sklearn.preprocessing import StandardScaler
from sklearn.svm import LinearSVC

from ncd_ros.bag_io import TYPESTORE, JointState, make_header, seconds_to_ns, write_bag
from ncd_ros.basis import Basis
from ncd_ros.errors import InputDataError, ModelFileError
from ncd_ros.koopman import fit_operator
from ncd_ros.ncd import NCD, LinearIndicator
from ncd_ros.slip.control import RaibertController
from ncd_ros.slip.dynamics import (
    CONTROL_NAMES,
    OBSERVATION_NAMES,
    STANCE,
    STATE_NAMES,
    SlipParams,
    SlipSimulator,
    analytic_mode,
    initial_state,
    observation,
)

FORMAT = "ncd_ros.slip_model"
FORMAT_VERSION = 1
DEFAULT_NCD = {
    "basis": "constant+linear",
    "window": 8,
    "step": 1,
    "ridge": 1e-4,
    "n_components": 6,
    "min_cluster_size": 30,
    "min_samples": None,
    "svm_c": 100.0,
    "random_state": 0,
    "model_basis": "constant+linear+quadratic",
}
"""NCD design choices for the hopper. Windows see an affine lift: flight is exactly affine in the body-frame
state and control, so flight windows share one operator, while stance windows (a nonlinear spring) differ; a
quadratic lift would give 17 regressors against 8 pairs per window and split the modes into many clusters.
The indicator and per-mode models use the quadratic lift, which holds the guard (``l_s^2 = dx^2 + z^2``) as a
linear function. Windows of 8 pairs (80 ms) are well inside the shortest mode (stance, ~0.3 s); the ridge
keeps window fits consistent where the controller's feedback makes the control collinear with the state;
``svm_c`` is high because the labels the SVM finally sees have been cleaned by dynamics (see :func:`train`)."""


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
    dt: float = 0.01,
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


@dataclass(frozen=True)
class HybridKoopmanModel:
    """The learned hybrid model: lift, SVM indicator and one [A | B] per mode, all in standardised coordinates."""

    basis_spec: str
    mean: np.ndarray  # (n,) state standardisation
    scale: np.ndarray  # (n,)
    indicator_weights: np.ndarray  # (n_modes, N)
    indicator_bias: np.ndarray  # (n_modes,)
    operators: np.ndarray  # (n_modes, n, N + n_control_features): next standardised state from [Psi, v]
    dt: float
    stance_modes: np.ndarray  # (n_modes,) bool: which learned modes are mostly stance (for scoring and plots)
    observation_low: np.ndarray  # (n,) range of the training observations: where the model was fitted
    observation_high: np.ndarray  # (n,)

    @property
    def basis(self) -> Basis:
        return Basis.from_spec(self.basis_spec, len(OBSERVATION_NAMES))

    @property
    def n_modes(self) -> int:
        return len(self.operators)

    def lift(self, observations: np.ndarray) -> np.ndarray:
        return self.basis.transform((np.atleast_2d(observations) - self.mean) / self.scale)

    def predict_mode(self, observations: np.ndarray) -> np.ndarray:
        """Learned mode id of body-frame observations (T, 4)."""
        lifted = self.lift(observations)
        return np.argmax(lifted @ self.indicator_weights.T + self.indicator_bias, axis=-1)

    def stepper(self) -> HybridStepper:
        """The one-step map with its matrices folded for speed (build once, call every rollout step)."""
        return HybridStepper.from_model(self)

    def step_standard(self, standard: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """One step of the hybrid model in standardised coordinates, (S, n) and (S, 2) -> (S, n)."""
        return self.stepper()(standard, controls)

    def predict(self, observations: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Next body-frame observation for each (observation, control) row."""
        standard = (np.atleast_2d(observations) - self.mean) / self.scale
        return self.step_standard(standard, np.atleast_2d(controls)) * self.scale + self.mean

    def predict_stance(self, observations: np.ndarray) -> np.ndarray:
        """True where the learned indicator says stance."""
        return self.stance_modes[self.predict_mode(observations)]

    # --- files ---------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write atomically (temp file beside the target, then rename)."""
        path = Path(path)
        if not path.parent.is_dir():
            raise ModelFileError(f"{path}: directory {path.parent} does not exist")
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "basis": self.basis_spec,
            "observation_names": list(OBSERVATION_NAMES),
            "n_modes": self.n_modes,
            "n_features": self.basis.n_features,
            "control_features": CONTROL_FEATURES,
            "dt": self.dt,
        }
        arrays = {name: getattr(self, name) for name in _ARRAY_FIELDS}
        descriptor, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial.npz", dir=path.parent or ".")
        os.close(descriptor)
        try:
            np.savez(temporary, header=np.array(json.dumps(header)), **arrays)
            os.replace(temporary, path)
        finally:
            if os.path.exists(temporary):
                os.unlink(temporary)
        return path

    @classmethod
    def load(cls, path: str | Path) -> HybridKoopmanModel:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                header = json.loads(str(data["header"]))
                arrays = {name: np.asarray(data[name]) for name in _ARRAY_FIELDS}
        except (OSError, ValueError, KeyError) as error:
            if isinstance(error, FileNotFoundError):
                raise
            raise ModelFileError(f"{path}: not a SLIP model file ({error})") from None
        if header.get("format") != FORMAT or header.get("format_version") != FORMAT_VERSION:
            raise ModelFileError(
                f"{path}: format {header.get('format')!r} version {header.get('format_version')!r}, "
                f"expected {FORMAT!r} version {FORMAT_VERSION}"
            )
        if header.get("observation_names") != list(OBSERVATION_NAMES):
            names = header.get("observation_names")
            raise ModelFileError(f"{path}: observations {names}, expected {list(OBSERVATION_NAMES)}")
        try:
            n_features = Basis.from_spec(header["basis"], len(OBSERVATION_NAMES)).n_features
        except ValueError as error:
            raise ModelFileError(f"{path}: basis {header['basis']!r}: {error}") from None
        if header.get("control_features") != CONTROL_FEATURES:
            raise ModelFileError(f"{path}: control features {header.get('control_features')!r}, "
                                 f"expected {CONTROL_FEATURES!r}")
        n_modes, n_obs = header["n_modes"], len(OBSERVATION_NAMES)
        expected = {
            "mean": (len(OBSERVATION_NAMES),),
            "scale": (len(OBSERVATION_NAMES),),
            "indicator_weights": (n_modes, n_features),
            "indicator_bias": (n_modes,),
            "operators": (n_modes, n_obs, n_features + N_CONTROL_FEATURES),
            "stance_modes": (n_modes,),
            "observation_low": (len(OBSERVATION_NAMES),),
            "observation_high": (len(OBSERVATION_NAMES),),
        }
        for name, shape in expected.items():
            if arrays[name].shape != shape:
                raise ModelFileError(f"{path}: array {name!r} has shape {arrays[name].shape}, expected {shape}")
        return cls(basis_spec=header["basis"], dt=float(header["dt"]), **arrays)


_ARRAY_FIELDS = (
    "mean", "scale", "indicator_weights", "indicator_bias", "operators", "stance_modes", "observation_low",
    "observation_high",
)


@dataclass(frozen=True)
class HybridStepper:
    """``s -> s'`` for many samples at once: the indicator picks each sample's mode, that mode's operator maps
    [Psi(s), v(s, u)] to the next state. The indicator and every mode's lifted part share one matrix product,
    and the control part needs no concatenation, which is most of an MPC rollout's time."""

    basis: Basis
    lift_map: np.ndarray  # (N, n_modes + n_modes * n): indicator scores, then every mode's next state
    lift_offset: np.ndarray  # (n_modes + n_modes * n,)
    control_map: np.ndarray  # (n_controls, n_modes * n)
    product_map: np.ndarray  # (n_controls * n, n_modes * n)
    n_modes: int
    n: int

    @classmethod
    def from_model(cls, model: HybridKoopmanModel) -> HybridStepper:
        n_modes, n, _ = model.operators.shape
        n_features = model.indicator_weights.shape[1]
        n_controls = len(CONTROL_NAMES)
        flat = model.operators.reshape(n_modes * n, -1).T  # rows: regressors; columns: (mode, state)
        lift_map = np.hstack([model.indicator_weights.T, flat[:n_features]])
        offset = np.concatenate([model.indicator_bias, np.zeros(n_modes * n)])
        return cls(model.basis, lift_map, offset, flat[n_features : n_features + n_controls],
                   flat[n_features + n_controls :], n_modes, n)

    def __call__(self, standard: np.ndarray, controls: np.ndarray) -> np.ndarray:
        samples = len(standard)
        lifted_part = self.basis.transform(standard) @ self.lift_map + self.lift_offset
        modes = np.argmax(lifted_part[:, : self.n_modes], axis=1)
        products = (controls[:, :, None] * standard[:, None, :]).reshape(samples, -1)
        every_mode = lifted_part[:, self.n_modes :] + controls @ self.control_map + products @ self.product_map
        return every_mode.reshape(samples, self.n_modes, self.n)[np.arange(samples), modes]


CONTROL_FEATURES = "u+u*x"
N_CONTROL_FEATURES = len(CONTROL_NAMES) * (1 + len(OBSERVATION_NAMES))


def control_features(standard: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """v(s, u) = [u, u_s s, u_t s]: the hopper is control-affine with a state-dependent input map (the thrust
    pushes along the leg), which a constant B cannot express; a bilinear term per input can, to first order."""
    products = controls[:, :, None] * standard[:, None, :]
    return np.hstack([controls, products.reshape(len(controls), -1)])


def fit_mode_models(regressors: np.ndarray, standard: np.ndarray, labels: np.ndarray, n_modes: int,
                    ridge: float) -> np.ndarray:
    """Per-mode operators [A | B] from the snapshot pairs whose both samples carry that mode's label (a pair
    spanning a switch mixes two vector fields); they predict the next standardised state."""
    operators = []
    for mode in range(n_modes):
        inside = (labels[:-1] == mode) & (labels[1:] == mode)
        operators.append(fit_operator(regressors[:-1][inside], standard[1:][inside], ridge))
    return np.stack(operators)


def relabel_by_dynamics(residuals: np.ndarray, labels: np.ndarray, n_modes: int) -> np.ndarray:
    """Sample labels from which mode's model explains each snapshot pair best.

    Window labels blur every switch over a window, and near the SLIP guard both vector fields agree (the spring
    force vanishes at rest length), so only the controls' effects tell the modes apart: a pair is given the mode
    whose one-step residual, scaled by that mode's residual spread, is smallest. Where consecutive pairs
    disagree, the switch happened inside one of them (the worse explained, if it is worse than pure pairs get),
    and a sample belongs to the mode in force at its own time: the mode of the pair before it if the pair
    leaving it is the mixed one.
    ``residuals`` is (pairs, modes, n); ``labels`` the current sample labels (for the spreads).
    """
    spread = np.stack([residuals[(labels[:-1] == m) & (labels[1:] == m), m].std(axis=0) for m in range(n_modes)])
    misfit = np.sqrt(((residuals / spread[None]) ** 2).sum(axis=2))
    pair_mode, pair_misfit = misfit.argmin(axis=1), misfit.min(axis=1)
    relabelled = np.append(pair_mode, pair_mode[-1])
    switch = np.flatnonzero(pair_mode[1:] != pair_mode[:-1]) + 1
    # a pure pair's misfit is the norm of n unit residuals: beyond its 99th percentile the pair is mixed
    mixed = pair_misfit > np.sqrt(chi2.ppf(0.99, residuals.shape[2]))
    leaving_is_mixed = switch[mixed[switch] & (pair_misfit[switch] > pair_misfit[switch - 1])]
    relabelled[leaving_is_mixed] = pair_mode[leaving_is_mixed - 1]
    return relabelled


def merge_equivalent_modes(regressors: np.ndarray, standard: np.ndarray, labels: np.ndarray, ridge: float,
                           ratio: float) -> np.ndarray:
    """Merge clusters that one model explains about as well as their own models do: HDBSCAN can split one
    vector field into several clusters where the controller's feedback, not the dynamics, makes the per-window
    fits differ. Agglomerative: while a pooled fit of two clusters leaves, on each of them, a squared residual
    within ``ratio`` of its own model's, merge the closest such pair. Returns dense labels."""
    labels = labels.copy()
    inputs, targets = regressors[:-1], standard[1:]

    def errors(inside: np.ndarray, parts: list[np.ndarray]) -> list[float]:
        operator = fit_operator(inputs[inside], targets[inside], ridge)
        return [float(np.sum((targets[part] - inputs[part] @ operator.T) ** 2)) for part in parts]

    while labels.max() > 0:
        own = [(labels[:-1] == m) & (labels[1:] == m) for m in range(int(labels.max()) + 1)]
        alone = [errors(inside, [inside])[0] for inside in own]
        best, pair = ratio, None
        for i in range(len(own)):
            for j in range(i + 1, len(own)):
                pooled = errors(own[i] | own[j], [own[i], own[j]])
                worst = max(pooled[0] / alone[i], pooled[1] / alone[j])
                if worst < best:
                    best, pair = worst, (i, j)
        if pair is None:
            break
        labels[labels == pair[1]] = pair[0]
        labels[labels > pair[1]] -= 1
    return labels


def _residuals(operators: np.ndarray, regressors: np.ndarray, standard: np.ndarray) -> np.ndarray:
    """One-step residual of every pair under every mode's model: (pairs, modes, n)."""
    return standard[1:, None, :] - np.einsum("mij,tj->tmi", operators, regressors[:-1])


def fit_indicator(lifted: np.ndarray, labels: np.ndarray, ncd: NCD) -> LinearIndicator:
    """The same linear SVM as NCD's (its C and seed), on the refined labels."""
    scaler = StandardScaler().fit(lifted)
    svm = LinearSVC(C=ncd.svm_c, random_state=ncd.random_state, max_iter=20000)
    svm.fit(scaler.transform(lifted), labels)
    return LinearIndicator.from_svm(svm, scaler, len(svm.classes_))


def train(
    trajectory: Trajectory,
    merge_ratio: float = 2.0,
    model_ridge: float = 1e-6,
    relabel_rounds: int = 6,
    **ncd_params: object,
) -> HybridKoopmanModel:
    """NCD on the body-frame observations with the control appended -> the learned hybrid model.

    NCD gives the modes and a first indicator; per-mode models with the bilinear control features (see
    :func:`control_features`) then relabel the samples by dynamics (:func:`relabel_by_dynamics`), the
    indicator is refitted on those labels and the per-mode models on the indicator's modes. The analytic modes
    are used only to name which learned modes are stance (for scoring and plots), never to fit anything.
    """
    params = {**DEFAULT_NCD, **ncd_params}
    observations = observation(trajectory.states)
    ncd = NCD(**params).fit(observations, U=trajectory.controls)
    standard = ncd.scaler_.transform(observations)
    lifted = ncd.lift(observations)
    regressors = np.hstack([lifted, control_features(standard, trajectory.controls)])
    labels = merge_equivalent_modes(regressors, standard, ncd.labels_, model_ridge, merge_ratio)
    n_modes = int(labels.max()) + 1
    for _ in range(relabel_rounds):  # each round's labels give cleaner models for the next
        operators = fit_mode_models(regressors, standard, labels, n_modes, model_ridge)
        labels = relabel_by_dynamics(_residuals(operators, regressors, standard), labels, n_modes)
    indicator = fit_indicator(lifted, labels, ncd)
    labels = indicator.predict(lifted)
    n_modes = len(indicator.bias)
    if len(np.unique(labels)) != n_modes:
        raise InputDataError("after relabelling by dynamics a mode vanished: the data do not separate the modes")
    stance_fraction = np.array([np.mean(trajectory.modes[labels == mode] == STANCE) for mode in range(n_modes)])
    return HybridKoopmanModel(
        basis_spec=ncd.model_lift_.spec,
        mean=ncd.scaler_.mean_.copy(),
        scale=ncd.scaler_.scale_.copy(),
        indicator_weights=indicator.weights,
        indicator_bias=indicator.bias,
        operators=fit_mode_models(regressors, standard, labels, n_modes, model_ridge),
        dt=trajectory.dt,
        stance_modes=stance_fraction > 0.5,
        observation_low=np.percentile(observations, 2, axis=0),
        observation_high=np.percentile(observations, 98, axis=0),
    )


def indicator_accuracy(model: HybridKoopmanModel, trajectory: Trajectory) -> float:
    """Fraction of samples whose learned mode (stance or flight) matches the analytic guard."""
    predicted = model.predict_stance(observation(trajectory.states))
    return float(np.mean(predicted == (trajectory.modes == STANCE)))




def evaluation_trajectories(seconds: float = 30.0, seed: int = 10) -> dict[str, Trajectory]:
    """Held-out runs for scoring the indicator (seeds far from training's): constant 0.4 m/s, and speeds
    changing every 1.5 s with direction changes; no exploration noise, so they differ from the training data."""
    return {
        "constant": simulate_raibert(seconds, seed=seed, constant_speed=0.4, exploration=(0.0, 0.0)),
        "varying": simulate_raibert(seconds, seed=seed + 10, hold=1.5, exploration=(0.0, 0.0)),
    }


STATE_TOPIC = "/slip/state"
CONTROL_TOPIC = "/slip/control"
MODE_TOPIC = "/slip/mode"


def write_trajectory_bag(trajectory: Trajectory, path: str | Path, storage: str = "mcap") -> Path:
    """The run as a bag: ``/slip/state`` and ``/slip/control`` as ``sensor_msgs/JointState`` (state in
    ``position`` named x_m, xdot_m, z_m, zdot_m, x_t; control in ``effort`` named u_s, u_t) and the true
    mode as ``std_msgs/UInt8`` on ``/slip/mode`` (0 flight, 1 stance) - the topics the SLIP nodes use."""
    uint8 = TYPESTORE.types["std_msgs/msg/UInt8"]
    empty = np.zeros(0)

    def messages():
        for stamp, state, control, mode in zip(
            trajectory.times, trajectory.states, trajectory.controls, trajectory.modes, strict=True
        ):
            ns = seconds_to_ns(float(stamp))
            header = make_header(float(stamp))
            yield STATE_TOPIC, JointState(header=header, name=list(STATE_NAMES), position=state, velocity=empty,
                                          effort=empty), ns
            yield CONTROL_TOPIC, JointState(header=header, name=list(CONTROL_NAMES), position=empty,
                                            velocity=empty, effort=control), ns
            yield MODE_TOPIC, uint8(data=int(mode)), ns

    return write_bag(path, messages(), storage=storage)
