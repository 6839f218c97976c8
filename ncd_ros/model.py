"""The deployable gait model and its file: versioned, self-describing, checksummed, loaded without pickle.

A model is one or more *channels* (an NCD segmentation of a subset of joints: each leg, or all joints), the
learned guard of each (a linear indicator on the lifted standardised state), and the transitions learned
between their modes, each optionally named after a gait event with its calibrated time offset.

File format (``.npz``, read with ``allow_pickle=False``, so a file from elsewhere cannot run code): plain
numeric arrays plus ``header``, a UTF-8 JSON document (format name and version, joint names, channels,
transitions, training record) stored as bytes, and ``checksum``, the SHA-256 of header and arrays.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ncd_ros.atomic import atomic_output
from ncd_ros.basis import Basis
from ncd_ros.errors import ModelFileError

FORMAT = "ncd_ros.gait_model"
FORMAT_VERSION = 1
CHANNEL_ARRAYS = ("state_mean", "state_scale", "weights", "bias")


@dataclass(frozen=True)
class Channel:
    """One learned segmentation: its joints, the state standardisation, the lift and the indicator on it."""

    name: str
    joint_indices: tuple[int, ...]
    basis: str
    state_mean: np.ndarray
    state_scale: np.ndarray
    weights: np.ndarray
    bias: np.ndarray
    lift: Basis = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lift", Basis.from_spec(self.basis, len(self.state_mean)))

    @property
    def n_modes(self) -> int:
        return len(self.bias)

    def mode_name(self, mode: int) -> str:
        return f"{self.name}{mode}"

    def modes(self, states: np.ndarray) -> np.ndarray:
        """Indicator output for channel states (..., n): argmax of the linear scores on Psi(standardised x)."""
        lifted = self.lift.transform((states - self.state_mean) / self.state_scale)
        return np.argmax(lifted @ self.weights.T + self.bias, axis=-1)


@dataclass(frozen=True)
class Transition:
    """A learned mode switch of one channel; ``event`` names it ("" when it marks no gait event)."""

    channel: int
    source: int
    target: int
    event: str = ""
    offset_s: float = 0.0  # median (event time - switch time) in training, added to emitted times
    count: int = 0  # occurrences in the training window


@dataclass(frozen=True)
class GaitModel:
    """Everything the streaming estimator needs, and a record of how the model was trained."""

    joint_names: tuple[str, ...]
    sample_rate_hz: float
    velocity_taps: int
    min_dwell_s: float
    channels: tuple[Channel, ...]
    transitions: tuple[Transition, ...]
    velocity_source: str = "estimated"  # "measured": trained on recorded velocities, used when a sample has them
    training: dict[str, Any] = field(default_factory=dict)

    @property
    def channel_joint_names(self) -> list[list[str]]:
        return [[self.joint_names[i] for i in channel.joint_indices] for channel in self.channels]

    @property
    def n_modes(self) -> int:
        return int(np.prod([channel.n_modes for channel in self.channels]))

    @property
    def mode_names(self) -> tuple[str, ...]:
        """Names of the combined mode ids: one channel mode per channel, e.g. ``left1/right0``."""
        names = [""]
        for channel in self.channels:
            names = [f"{prefix}/{channel.mode_name(m)}" if prefix else channel.mode_name(m)
                     for prefix in names for m in range(channel.n_modes)]
        return tuple(names)

    def mode_ids(self, channel_modes: np.ndarray) -> np.ndarray:
        """Combined mode ids (row-major over channels) of per-channel modes (T, channels): the ``mode`` topic."""
        ids = np.zeros(len(channel_modes), dtype=np.int64)
        for column, channel in enumerate(self.channels):
            ids = ids * channel.n_modes + channel_modes[:, column]
        return ids

    def mode_id(self, channel_modes: list[int]) -> int:
        return int(self.mode_ids(np.asarray([channel_modes]))[0])

    def transition_name(self, transition: Transition) -> str:
        """The event name, or ``mode_a->mode_b`` for a transition that names no event."""
        if transition.event:
            return transition.event
        channel = self.channels[transition.channel]
        return f"{channel.mode_name(transition.source)}->{channel.mode_name(transition.target)}"

    @property
    def event_names(self) -> tuple[str, ...]:
        return tuple(self.transition_name(t) for t in self.transitions)

    @property
    def model_id(self) -> str:
        """Hash of what decides the output (not of the training record, which holds e.g. the time it took)."""
        behaviour = replace(self, training={})
        return _checksum(*behaviour._payload())[:12]

    # --- file format ----------------------------------------------------------------------------------------
    def _payload(self) -> tuple[bytes, dict[str, np.ndarray]]:
        header = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "joint_names": list(self.joint_names),
            "sample_rate_hz": self.sample_rate_hz,
            "velocity_taps": self.velocity_taps,
            "velocity_source": self.velocity_source,
            "min_dwell_s": self.min_dwell_s,
            "channels": [
                {"name": c.name, "joint_indices": list(c.joint_indices), "basis": c.basis,
                 "n_modes": c.n_modes, "n_features": c.lift.n_features}
                for c in self.channels
            ],
            "transitions": [asdict(t) for t in self.transitions],
            "training": self.training,
        }
        arrays = {
            f"channel{i}_{name}": np.asarray(getattr(channel, name), dtype=np.float64)
            for i, channel in enumerate(self.channels)
            for name in CHANNEL_ARRAYS
        }
        return json.dumps(header, sort_keys=True).encode(), arrays

    def save(self, path: str | os.PathLike) -> None:
        """Write atomically (temporary file beside the target, then rename): never a half-written model."""
        header, arrays = self._payload()
        with atomic_output(path) as tmp, tmp.open("wb") as stream:
            np.savez(stream, header=np.frombuffer(header, dtype=np.uint8),
                     checksum=np.frombuffer(_checksum(header, arrays).encode(), dtype=np.uint8), **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, joint_names: tuple[str, ...] | list[str] | None = None) -> GaitModel:
        """Read and validate a model file; ``joint_names`` (the data's) must contain the model's joints."""
        header, arrays = _read_file(Path(path))
        try:
            channels = tuple(
                Channel(c["name"], tuple(c["joint_indices"]), c["basis"],
                        *(arrays[f"channel{i}_{name}"] for name in CHANNEL_ARRAYS))
                for i, c in enumerate(header["channels"])
            )
            model = cls(
                joint_names=tuple(header["joint_names"]),
                sample_rate_hz=float(header["sample_rate_hz"]),
                velocity_taps=int(header["velocity_taps"]),
                min_dwell_s=float(header["min_dwell_s"]),
                channels=channels,
                transitions=tuple(Transition(**t) for t in header["transitions"]),
                velocity_source=header["velocity_source"],
                training=header["training"],
            )
            for i, (channel, spec) in enumerate(zip(channels, header["channels"], strict=True)):
                _check_channel_shapes(i, channel, spec, len(model.joint_names))
        except (KeyError, TypeError, ValueError) as error:
            raise ModelFileError(f"{path}: inconsistent model file ({error}); re-train it with `ncd train`") from None
        if joint_names is not None:
            missing = [name for name in model.joint_names if name not in joint_names]
            if missing:
                raise ModelFileError(
                    f"{path}: the model needs joints {list(model.joint_names)} but the data has {list(joint_names)} "
                    f"(missing {missing}); pass the data's joint names (--joint-names / joint_names) or re-train"
                )
        return model


def _checksum(header: bytes, arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256(header)
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name], dtype=np.float64).tobytes())
    return digest.hexdigest()


def _read_file(path: Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    try:
        with np.load(path, allow_pickle=False) as archive:
            contents = {name: archive[name] for name in archive.files}
    except FileNotFoundError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as error:
        raise ModelFileError(
            f"{path}: not a readable ncd_ros model file ({error}); it may be truncated: re-train or copy it again"
        ) from None
    try:
        header_bytes = contents.pop("header").tobytes()
        stored_checksum = contents.pop("checksum").tobytes().decode()
        header = json.loads(header_bytes)
    except (KeyError, UnicodeDecodeError, json.JSONDecodeError):
        raise ModelFileError(f"{path}: not an ncd_ros model file (no readable header)") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not an ncd_ros gait model (format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format version {header.get('format_version')} but this ncd_ros reads version "
            f"{FORMAT_VERSION}; re-train the model with this version (`ncd train`)"
        )
    if _checksum(header_bytes, contents) != stored_checksum:
        raise ModelFileError(f"{path}: checksum mismatch, the file is corrupted; re-train or copy it again")
    return header, contents


def _check_channel_shapes(index: int, channel: Channel, spec: dict[str, Any], n_joints: int) -> None:
    n_state = len(channel.state_mean)
    problems = []
    if any(not 0 <= j < n_joints for j in channel.joint_indices):
        problems.append("joint index out of range")
    if channel.state_scale.shape != (n_state,) or not np.all(channel.state_scale > 0):
        problems.append("state scale")
    if channel.weights.shape != (spec["n_modes"], channel.lift.n_features) or channel.bias.shape != (spec["n_modes"],):
        problems.append(f"indicator shape {channel.weights.shape}")
    if n_state % len(channel.joint_indices):
        problems.append("state size")
    if problems:
        raise ValueError(f"channel {index}: {', '.join(problems)}")
