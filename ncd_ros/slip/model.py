"""The learned hybrid model of the SLIP hopper and its file: NCD indicator + one Koopman-with-control model per mode.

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

from ncd_ros.errors import ModelFileError
from ncd_ros.method.basis import Basis
from ncd_ros.slip.dynamics import CONTROL_NAMES, OBSERVATION_NAMES

FORMAT = "ncd_ros.slip_model"
FORMAT_VERSION = 1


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
