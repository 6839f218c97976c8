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
import math
import os
import zipfile
from dataclasses import asdict, dataclass, field, replace
from functools import cached_property
from operator import mul
from pathlib import Path
from typing import Any

import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.errors import ModelFileError
from ncd_ros.method.basis import Basis

FORMAT = "ncd_ros.gait_model"
FORMAT_VERSION = 1
CHANNEL_ARRAYS = ("state_mean", "state_scale", "weights", "bias")
VELOCITY_SOURCES = ("estimated", "measured")
MAX_MODES = 255  # mode ids travel as UInt8 and 255 means "unknown"
MAX_FILE_BYTES = 64 * 2**20  # a gait model is a few kB: anything near this is not one (or is a zip bomb)


@dataclass(frozen=True)
class PowerIndicator:
    """A channel's indicator rewritten on raw powers of its state: ``scores = offset + [x, x^2, ..] @ matrix``.

    For a lift whose coordinates are powers of single inputs (``Basis.powers``), ``W Psi((x - mean) / scale)
    + b`` expands by the binomial theorem into this form, so a sample costs no standardisation and no lift:
    the node's per-sample path is a few plain-float dot products (see ``Channel.mode``).
    """

    degree: int
    matrix: np.ndarray  # (degree * n, modes); row (k - 1) * n + i multiplies x_i ** k
    offset: np.ndarray  # (modes,)

    @classmethod
    def fold(cls, powers: list[tuple[int, int]], mean: np.ndarray, scale: np.ndarray, weights: np.ndarray,
             bias: np.ndarray) -> PowerIndicator:
        n, degree = len(mean), max([1, *(exponent for _, exponent in powers)])
        matrix = np.zeros((degree * n, len(bias)))
        offset = np.array(bias, dtype=float)
        for column, (i, exponent) in enumerate(powers):
            # ((x - m) / s) ** d = sum_k C(d, k) x ** k (-m) ** (d - k) / s ** d
            for k in range(exponent + 1):
                coefficient = math.comb(exponent, k) * (-mean[i]) ** (exponent - k) / scale[i] ** exponent
                term = coefficient * weights[:, column]
                if k == 0:
                    offset += term
                else:
                    matrix[(k - 1) * n + i] += term
        return cls(degree, matrix, offset)

    def features(self, states: np.ndarray) -> np.ndarray:
        """[x, x^2, ..., x^degree] along the last axis."""
        powers = [states]
        for _ in range(self.degree - 1):
            powers.append(powers[-1] * states)
        return np.concatenate(powers, axis=-1)

    @cached_property
    def rows(self) -> tuple[tuple[tuple[float, ...], float], ...]:
        """(weights, offset) of each mode in plain floats, for ``Channel.mode``."""
        return tuple(zip(map(tuple, self.matrix.T.tolist()), self.offset.tolist(), strict=True))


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

    @cached_property
    def power_indicator(self) -> PowerIndicator | None:
        """The indicator on raw powers of the state, when the lift allows it (built on first use, after
        ``GaitModel.load`` has checked the shapes)."""
        powers = self.lift.powers()
        if powers is None:
            return None
        return PowerIndicator.fold(powers, self.state_mean, self.state_scale, self.weights, self.bias)

    def modes(self, states: np.ndarray) -> np.ndarray:
        """Indicator output for channel states (..., n): argmax of the linear scores on Psi(standardised x)."""
        folded = self.power_indicator
        if folded is None:
            lifted = self.lift.transform((states - self.state_mean) / self.state_scale)
            return np.argmax(lifted @ self.weights.T + self.bias, axis=-1)
        return np.argmax(folded.features(states) @ folded.matrix + folded.offset, axis=-1)

    def mode(self, state: list[float]) -> int:
        """``modes`` of one state, in plain floats where the lift allows.

        At one sample, numpy's per-call overhead dominates, and on a core that idled since the last sample
        (as at 500 Hz) each numpy call costs tens of microseconds: plain-float dot products take a fraction
        of that. Rounding differs from ``modes`` only in the last bits (tests compare the two on recordings).
        """
        folded = self.power_indicator
        if folded is None:
            return int(self.modes(np.asarray(state)))
        features, power = list(state), state
        for _ in range(folded.degree - 1):
            power = list(map(mul, power, state))
            features += power
        scores = [sum(map(mul, weights, features), offset) for weights, offset in folded.rows]
        if any(score != score for score in scores):  # NaN (an overflowing state): np.argmax picks the first one
            return next(index for index, score in enumerate(scores) if score != score)
        return scores.index(max(scores))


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

    @cached_property
    def channel_sizes(self) -> tuple[int, ...]:
        """Modes per channel."""
        return tuple(channel.n_modes for channel in self.channels)

    def mode_id(self, channel_modes: list[int]) -> int:
        """``mode_ids`` for one sample, in plain integers (it runs for every sample in the node)."""
        mode = 0
        for size, channel_mode in zip(self.channel_sizes, channel_modes, strict=True):
            mode = mode * size + channel_mode
        return mode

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
            _check_header(header)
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
    """Header and arrays of a model file; sizes are checked before numpy allocates anything for them."""
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise ModelFileError(f"{path}: {path.stat().st_size} bytes is not an ncd_ros model file (at most "
                                 f"{MAX_FILE_BYTES})")
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise ModelFileError(f"{path}: not an ncd_ros model file (a bare array, not an .npz archive)")
        with archive:
            unpacked = sum(member.file_size for member in archive.zip.infolist())
            if unpacked > MAX_FILE_BYTES:
                raise ModelFileError(f"{path}: the archive unpacks to {unpacked} bytes, not an ncd_ros model file")
            contents = {name: archive[name] for name in archive.files}
    except FileNotFoundError:
        raise
    # RuntimeError: zipfile's "encrypted" and (NotImplementedError) "compression method not supported"
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, MemoryError, RuntimeError) as error:
        raise ModelFileError(
            f"{path}: not a readable ncd_ros model file ({error}); it may be truncated: re-train or copy it again"
        ) from None
    try:
        header_bytes = contents.pop("header").tobytes()
        stored_checksum = contents.pop("checksum").tobytes().decode()
        header = json.loads(header_bytes)
    except (KeyError, UnicodeDecodeError, json.JSONDecodeError):
        raise ModelFileError(f"{path}: not an ncd_ros model file (no readable header)") from None
    if not isinstance(header, dict):
        raise ModelFileError(f"{path}: not an ncd_ros model file (its header is not a JSON object)")
    if header.get("format") != FORMAT:
        raise ModelFileError(f"{path}: not an ncd_ros gait model (format {header.get('format')!r})")
    if header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: model format version {header.get('format_version')} but this ncd_ros reads version "
            f"{FORMAT_VERSION}; re-train the model with this version (`ncd train`)"
        )
    if _checksum(header_bytes, contents) != stored_checksum:
        raise ModelFileError(f"{path}: checksum mismatch, the file is corrupted; re-train or copy it again")
    return header, contents


def _is_int(value: Any, low: int, high: float = math.inf) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and low <= value < high


def _is_finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _check_header(header: dict[str, Any]) -> None:
    """Types and ranges of every header field. The checksum proves a file intact, not sensible: a file written
    or edited by another tool must fail here, with its reason, and not later in the estimator or the node."""
    names, channels, transitions = header["joint_names"], header["channels"], header["transitions"]
    problems = []
    if not (isinstance(names, list) and names and all(isinstance(name, str) for name in names)
            and len(set(names)) == len(names)):
        problems.append("joint_names must be distinct strings")
    if not (_is_finite(header["sample_rate_hz"]) and header["sample_rate_hz"] > 0):
        problems.append("sample_rate_hz must be a positive number")
    if not _is_int(header["velocity_taps"], 2):
        problems.append("velocity_taps must be an integer >= 2")
    if not (_is_finite(header["min_dwell_s"]) and header["min_dwell_s"] >= 0):
        problems.append("min_dwell_s must be a number >= 0")
    if header["velocity_source"] not in VELOCITY_SOURCES:
        problems.append(f"velocity_source must be one of {', '.join(VELOCITY_SOURCES)}")
    if not (isinstance(channels, list) and channels and all(isinstance(spec, dict) for spec in channels)):
        raise ValueError(", ".join([*problems, "channels must be a non-empty list"]))
    for index, spec in enumerate(channels):
        joints = spec["joint_indices"]
        if not (isinstance(spec["name"], str) and isinstance(spec["basis"], str) and _is_int(spec["n_modes"], 1)
                and isinstance(joints, list) and joints and len(set(joints)) == len(joints)
                and all(_is_int(joint, 0, len(names)) for joint in joints)):
            problems.append(f"channel {index}: name, basis, n_modes or joint_indices")
    if problems:
        raise ValueError(", ".join(problems))
    if math.prod(spec["n_modes"] for spec in channels) > MAX_MODES:
        problems.append(f"more than {MAX_MODES} combined modes")
    if not isinstance(transitions, list) or not all(
            isinstance(t, dict) and _is_int(t.get("channel"), 0, len(channels))
            and _is_int(t.get("source"), 0, channels[t["channel"]]["n_modes"])
            and _is_int(t.get("target"), 0, channels[t["channel"]]["n_modes"])
            and isinstance(t.get("event", ""), str) and _is_finite(t.get("offset_s", 0.0))
            for t in transitions):
        problems.append("transitions must name a channel and two of its modes, an event name and a finite offset")
    if problems:
        raise ValueError(", ".join(problems))


def _check_channel_shapes(index: int, channel: Channel, spec: dict[str, Any], n_joints: int) -> None:
    n_state = len(channel.state_mean)
    problems = []
    if not all(getattr(channel, name).dtype.kind == "f" and np.isfinite(getattr(channel, name)).all()
               for name in CHANNEL_ARRAYS):
        problems.append("arrays must hold finite floats")
    if any(not 0 <= j < n_joints for j in channel.joint_indices):
        problems.append("joint index out of range")
    if channel.state_scale.shape != (n_state,) or not np.all(channel.state_scale > 0):
        problems.append("state scale")
    if channel.weights.shape != (spec["n_modes"], channel.lift.n_features) or channel.bias.shape != (spec["n_modes"],):
        problems.append(f"indicator shape {channel.weights.shape}")
    if n_state != 2 * len(channel.joint_indices):  # [positions, velocities] of the channel's joints
        problems.append("state size")
    if problems:
        raise ValueError(f"channel {index}: {', '.join(problems)}")
