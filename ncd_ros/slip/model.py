"""The learned hybrid model of the SLIP hopper and its file: NCD indicator + one Koopman-with-control model per mode.

The learned model sees the hopper in its body frame, ``[xdot_m, z_m, zdot_m, x_m - x_t]``: the dynamics do
not depend on where along the ground the hopper is, and the absolute position (weight 0 in the paper's cost)
would leave the training range within seconds of hopping. The lift ``Psi`` of those (standardised)
coordinates, the SVM indicator on ``Psi`` and, per mode, ``s_{k+1} ~= A_m Psi(s_k) + B_m v(s_k, u_k)`` (the
state rows of a Koopman operator with control; ``v`` = the control and its products with the state) are all
the controller knows.

Model files are the package's model file (:mod:`ncd_ros.data.model_file`: no pickle, bounded reading, checksum)
with a header of basis spec, names, shapes and time step, and plain float arrays; format 1 (no checksum) is
refused with the command that re-trains it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ncd_ros.data.model_file import (
    SLIP_MODEL,
    array_problems,
    is_int,
    is_number,
    is_text,
    read_model_file,
    scale_problems,
    unexpected_members,
    write_model_file,
)
from ncd_ros.errors import ModelFileError
from ncd_ros.method.basis import Basis, feature_count
from ncd_ros.method.indicator import LinearIndicator
from ncd_ros.slip.dynamics import CONTROL_NAMES, OBSERVATION_NAMES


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

    @property
    def indicator(self) -> LinearIndicator:
        return LinearIndicator(self.indicator_weights, self.indicator_bias)

    def lift(self, observations: np.ndarray) -> np.ndarray:
        return self.basis.transform((np.atleast_2d(observations) - self.mean) / self.scale)

    def predict_mode(self, observations: np.ndarray) -> np.ndarray:
        """Learned mode id of body-frame observations (T, 4)."""
        return self.indicator.predict(self.lift(observations))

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
        """Write atomically (temp file beside the target, then rename), checksummed like every model file."""
        path = Path(path)
        if not path.parent.is_dir():
            raise ModelFileError(f"{path}: directory {path.parent} does not exist")
        header = {
            "basis": self.basis_spec,
            "observation_names": list(OBSERVATION_NAMES),
            "n_modes": self.n_modes,
            "n_features": self.basis.n_features,
            "control_features": CONTROL_FEATURES,
            "dt": self.dt,
        }
        write_model_file(path, SLIP_MODEL, header, {name: getattr(self, name) for name in _ARRAY_FIELDS})
        return path

    @classmethod
    def load(cls, path: str | Path) -> HybridKoopmanModel:
        """Read and validate a SLIP model file: the shared model-file checks (kind, version, checksum), then
        every field's range and every array's shape in closed form before anything is built."""
        header, arrays = read_model_file(path, SLIP_MODEL)
        problems = _header_problems(header) or _array_problems(header, arrays)
        if problems:
            raise ModelFileError(f"{path}: inconsistent SLIP model file ({', '.join(problems)}); re-train it "
                                 "with `ncd slip train`")
        return cls(basis_spec=header["basis"], dt=float(header["dt"]), **{name: arrays[name] for name in _ARRAY_FIELDS})


MAX_MODES = 64
MAX_FEATURES = 4096
DT_RANGE_S = (1e-5, 1.0)


def _header_problems(header: dict[str, Any]) -> list[str]:
    problems = []
    if header.get("observation_names") != list(OBSERVATION_NAMES):
        problems.append(f"observation_names must be {list(OBSERVATION_NAMES)}")
    if header.get("control_features") != CONTROL_FEATURES:
        problems.append(f"control_features must be {CONTROL_FEATURES!r}")
    if not is_int(header.get("n_modes"), 1, MAX_MODES):
        problems.append(f"n_modes must be an integer in [1, {MAX_MODES}]")
    if not is_number(header.get("dt"), *DT_RANGE_S):
        problems.append(f"dt must be a number in {list(DT_RANGE_S)} s")
    basis = header.get("basis")
    if not is_text(basis, 256):
        return [*problems, "basis must be a lift spec"]
    try:
        n_features = feature_count(basis, len(OBSERVATION_NAMES))
    except ValueError as error:
        return [*problems, f"basis {basis!r}: {error}"]
    if n_features > MAX_FEATURES or header.get("n_features") != n_features:
        problems.append(f"n_features {header.get('n_features')!r}, but basis {basis!r} gives {n_features} "
                        f"(at most {MAX_FEATURES})")
    return problems


def _array_problems(header: dict[str, Any], arrays: dict[str, np.ndarray]) -> list[str]:
    n_modes, n_obs, n_features = header["n_modes"], len(OBSERVATION_NAMES), header["n_features"]
    shapes = {
        "mean": (n_obs,), "scale": (n_obs,), "indicator_weights": (n_modes, n_features),
        "indicator_bias": (n_modes,), "operators": (n_modes, n_obs, n_features + N_CONTROL_FEATURES),
        "observation_low": (n_obs,), "observation_high": (n_obs,),
    }
    problems = array_problems(arrays, shapes) + unexpected_members(arrays, [*shapes, "stance_modes"])
    stance = arrays.get("stance_modes")
    if stance is None or stance.dtype != np.bool_ or stance.shape != (n_modes,):
        problems.append(f"array stance_modes must be {n_modes} booleans")
    if problems:
        return problems
    problems += scale_problems("scale", arrays)
    if not np.all(arrays["observation_low"] <= arrays["observation_high"]):
        problems.append("observation_low must not exceed observation_high")
    return problems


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
