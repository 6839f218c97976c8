"""The deployable gait model and its file: versioned, self-describing, checksummed, loaded without pickle.

A model is one or more *channels* (an NCD segmentation of a subset of joints: each leg, or all joints), the
learned guard of each (a linear indicator on the lifted standardised state), and the transitions learned
between their modes, each optionally named after a gait event with its calibrated time offset. The channels give
the published mode; *voters* are further channels whose named transitions only vote on the time of an event:
an event named by several transitions is emitted once a majority of them agree (``estimator.Ballot``).

File format: the package's model file (:mod:`ncd_ros.data.model_file`, no pickle, bounded reading) with a header
of joint names, channels, voters, transitions and training record, and four float arrays per channel.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cached_property
from operator import mul
from typing import Any

import numpy as np

from ncd_ros.data.model_file import (
    GAIT_MODEL,
    array_problems,
    checksum,
    header_bytes,
    is_int,
    is_number,
    is_text,
    read_model_file,
    scale_problems,
    unexpected_members,
    write_model_file,
)
from ncd_ros.errors import InputDataError, ModelFileError
from ncd_ros.gait.features import OffsetTracker
from ncd_ros.method.basis import Basis, feature_count
from ncd_ros.method.indicator import LinearIndicator

CHANNEL_ARRAYS = ("state_mean", "state_scale", "weights", "bias")
ALL_JOINTS = "all"  # the name of a channel over every joint; a per-leg channel is named after its side

VELOCITY_SOURCES = ("estimated", "measured")
MAX_MODES = 255  # mode ids travel as UInt8 and 255 means "unknown"
# Ranges of a model file's fields, far beyond any gait model but small enough that nothing built from them
# (lift tables, indicator matrices, sample buffers) can exhaust memory.
MAX_JOINTS = 64
MAX_CHANNELS = 16
MAX_FEATURES = 4096
MAX_NAME = 256
MAX_VELOCITY_TAPS = 1000
SAMPLE_RATE_RANGE_HZ = (1.0, 100_000.0)
MAX_DURATION_S = 10.0  # dwell and event offsets
MAX_ANGLE_RAD = 100.0  # a reference joint angle (the data layer refuses angles that cannot be radians)
MAX_TIME_CONSTANT_S = 3600.0


def channel_events(channel_name: str, event_names: Iterable[str]) -> tuple[str, ...]:
    """The events a channel of that name answers for: every one over all joints, else its side's (sorted)."""
    return tuple(sorted(name for name in event_names
                        if channel_name == ALL_JOINTS or name.startswith(f"{channel_name}_")))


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

    @property
    def indicator(self) -> LinearIndicator:
        """The indicator on the lifted, standardised state."""
        return LinearIndicator(self.weights, self.bias)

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
            return self.indicator.predict(self.lift.transform((states - self.state_mean) / self.state_scale))
        return np.argmax(folded.features(states) @ folded.matrix + folded.offset, axis=-1)

    def mode(self, state: list[float]) -> int:
        """``modes`` of one state, in plain floats where the lift allows.

        At one sample, numpy's per-call overhead dominates, and on a core that idled since the last sample
        (as at 500 Hz) each numpy call costs tens of microseconds: plain-float dot products take a fraction
        of that. Rounding differs from ``modes`` only in the last bits (tests compare the two on recordings).
        """
        scores = self.scores(state)
        if any(score != score for score in scores):  # NaN (an overflowing state): np.argmax picks the first one
            return next(index for index, score in enumerate(scores) if score != score)
        return scores.index(max(scores))

    def scores(self, state: list[float]) -> list[float]:
        """The indicator's score of each mode for one state (``mode`` is their argmax), plain floats."""
        folded = self.power_indicator
        if folded is None:
            lifted = self.lift.transform((np.asarray(state, dtype=float) - self.state_mean) / self.state_scale)
            return (lifted @ self.weights.T + self.bias).tolist()
        features, power = list(state), state
        for _ in range(folded.degree - 1):
            power = list(map(mul, power, state))
            features += power
        return [sum(map(mul, weights, features), offset) for weights, offset in folded.rows]


@dataclass(frozen=True)
class Transition:
    """A learned mode switch of one channel; ``event`` names it ("" when it marks no gait event)."""

    channel: int
    source: int
    target: int
    event: str = ""
    offset_s: float = 0.0  # event time - switch time in training (median, then re-centred), added to emitted times
    count: int = 0  # occurrences in the training window
    period_s: float = 0.0  # median interval between its switches in training (the stride); 0: a constant offset

    def event_time(self, switch_s: float, period_s: float | None) -> float:
        """The event time a switch announces: the offset, scaled by the current stride over the training one.

        ``period_s``: the interval since this transition's previous switch (None: no previous one). Within a
        factor 1.5 of the training stride the offset follows it (a walk 20 % faster shortens the anticipation
        with it); outside (a missed or spurious switch in between) the training offset holds.
        """
        if self.period_s > 0 and period_s is not None and 1 / 1.5 <= period_s / self.period_s <= 1.5:
            return switch_s + self.offset_s * period_s / self.period_s
        return switch_s + self.offset_s


TRANSITION_FIELDS = {f.name for f in fields(Transition)}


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
    # The joint-offset tracker (``features.OffsetTracker``): each joint's mean angle over the training window, and
    # the tracker's time constant (0: the angles are used as measured).
    position_reference: tuple[float, ...] = ()
    offset_time_constant_s: float = 0.0
    training: dict[str, Any] = field(default_factory=dict)
    # Channels that only vote on event times, and their transitions (``channel`` indexes ``voters``).
    voters: tuple[Channel, ...] = ()
    voter_transitions: tuple[Transition, ...] = ()

    @cached_property
    def votes_needed(self) -> dict[str, int]:
        """Per event name, the majority of the transitions (channels and voters) that name it."""
        named = [t.event for t in (*self.transitions, *self.voter_transitions) if t.event]
        return {name: named.count(name) // 2 + 1 for name in dict.fromkeys(named)}

    @property
    def tracks_offsets(self) -> bool:
        """Whether the estimator follows the joint offsets (a reference to start from, a time constant to do it)."""
        return bool(self.position_reference) and self.offset_time_constant_s > 0

    def offset_tracker(self) -> OffsetTracker:
        """A tracker that starts at the training offsets (none without a reference)."""
        if not self.position_reference:
            return OffsetTracker((0.0,) * len(self.joint_names), self.sample_rate_hz, 0.0)
        return OffsetTracker(self.position_reference, self.sample_rate_hz, self.offset_time_constant_s)

    def data_joint_names(self, names: Sequence[str] | None) -> tuple[str, ...]:
        """The data's names of the model's joints (``--joint-names``): ``names``, one per model joint in the model's
        order, or, if None, the model's own; InputDataError when the count differs."""
        if names is None:
            return self.joint_names
        if len(names) != len(self.joint_names):
            raise InputDataError(f"--joint-names: the model needs {len(self.joint_names)} joints "
                                 f"({', '.join(self.joint_names)}), got {len(names)}")
        return tuple(names)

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
        """The names the estimator can emit: every transition of the channels, and the events voters name."""
        return tuple(dict.fromkeys([*(self.transition_name(t) for t in self.transitions),
                                    *(t.event for t in self.voter_transitions if t.event)]))

    @property
    def model_id(self) -> str:
        """Hash of what decides the output (not of the training record, which holds e.g. the time it took)."""
        header, arrays = replace(self, training={})._payload()
        return checksum(header_bytes(GAIT_MODEL, header), arrays)[:12]

    # --- file format ----------------------------------------------------------------------------------------
    def _payload(self) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
        header = {
            "joint_names": list(self.joint_names),
            "sample_rate_hz": self.sample_rate_hz,
            "velocity_taps": self.velocity_taps,
            "velocity_source": self.velocity_source,
            "min_dwell_s": self.min_dwell_s,
            "position_reference": list(self.position_reference),
            "offset_time_constant_s": self.offset_time_constant_s,
            "channels": [_channel_spec(c) for c in self.channels],
            "transitions": [asdict(t) for t in self.transitions],
            "voters": [_channel_spec(c) for c in self.voters],
            "voter_transitions": [asdict(t) for t in self.voter_transitions],
            "training": self.training,
        }
        arrays = {
            f"{kind}{i}_{name}": np.asarray(getattr(channel, name), dtype=np.float64)
            for kind, channels in (("channel", self.channels), ("voter", self.voters))
            for i, channel in enumerate(channels)
            for name in CHANNEL_ARRAYS
        }
        return header, arrays

    def save(self, path: str | os.PathLike) -> None:
        """Write atomically (temporary file beside the target, then rename): never a half-written model."""
        write_model_file(path, GAIT_MODEL, *self._payload())

    @classmethod
    def load(cls, path: str | os.PathLike, joint_names: tuple[str, ...] | list[str] | None = None) -> GaitModel:
        """Read and validate a model file; ``joint_names`` (the data's) must contain the model's joints.

        Every field and array shape is checked in closed form before anything is built from it, so a
        crafted file (with a valid checksum) costs no more than its own size to refuse.
        """
        header, arrays = read_model_file(path, GAIT_MODEL)
        problems = _header_problems(header)
        if not problems:
            owners = [(kind, i, spec) for kind in ("channel", "voter") for i, spec in enumerate(header[f"{kind}s"])]
            problems = [f"{kind} {i}: {problem}" for kind, i, spec in owners
                        for problem in _channel_problems(f"{kind}{i}", spec, arrays)]
            problems += unexpected_members(arrays, [f"{kind}{i}_{name}" for kind, i, _ in owners
                                                    for name in CHANNEL_ARRAYS])
        if problems:
            raise ModelFileError(f"{path}: inconsistent model file ({', '.join(problems)}); "
                                 "re-train it with `ncd train`")
        channels, voters = (tuple(Channel(c["name"], tuple(c["joint_indices"]), c["basis"],
                                          *(arrays[f"{kind}{i}_{name}"] for name in CHANNEL_ARRAYS))
                                  for i, c in enumerate(header[f"{kind}s"]))
                            for kind in ("channel", "voter"))
        model = cls(
            joint_names=tuple(header["joint_names"]),
            sample_rate_hz=float(header["sample_rate_hz"]),
            velocity_taps=header["velocity_taps"],
            min_dwell_s=float(header["min_dwell_s"]),
            channels=channels,
            transitions=tuple(Transition(**t) for t in header["transitions"]),
            velocity_source=header["velocity_source"],
            position_reference=tuple(float(value) for value in header["position_reference"]),
            offset_time_constant_s=float(header["offset_time_constant_s"]),
            training=header["training"],
            voters=voters,
            voter_transitions=tuple(Transition(**t) for t in header["voter_transitions"]),
        )
        if joint_names is not None:
            missing = [name for name in model.joint_names if name not in joint_names]
            if missing:
                raise ModelFileError(
                    f"{path}: the model needs joints {list(model.joint_names)} but the data has {list(joint_names)} "
                    f"(missing {missing}); pass the data's joint names (--joint-names / joint_names) or re-train"
                )
        return model


def _channel_spec(channel: Channel) -> dict[str, Any]:
    return {"name": channel.name, "joint_indices": list(channel.joint_indices), "basis": channel.basis,
            "n_modes": channel.n_modes, "n_features": channel.lift.n_features}


def holdable_joint_names(names: Sequence[Any]) -> bool:
    """Whether a model file can hold these joint names: 1 to MAX_JOINTS distinct printable names of up to MAX_NAME
    characters (the loader's check, which training applies before it works, so that it never saves a model the
    loader refuses)."""
    return 0 < len(names) <= MAX_JOINTS and all(is_text(n, MAX_NAME) for n in names) and len(set(names)) == len(names)


def _header_problems(header: dict[str, Any]) -> list[str]:
    """Types and ranges of every header field (the checksum proves a file intact, not sensible)."""
    names, channels, voters = (header.get(key) for key in ("joint_names", "channels", "voters"))
    problems = []
    if not (isinstance(names, list) and holdable_joint_names(names)):
        problems.append(f"joint_names must be 1 to {MAX_JOINTS} distinct printable names")
    if not is_number(header.get("sample_rate_hz"), *SAMPLE_RATE_RANGE_HZ):
        problems.append(f"sample_rate_hz must be a number in {list(SAMPLE_RATE_RANGE_HZ)}")
    if not is_int(header.get("velocity_taps"), 2, MAX_VELOCITY_TAPS):
        problems.append(f"velocity_taps must be an integer in [2, {MAX_VELOCITY_TAPS}]")
    if not is_number(header.get("min_dwell_s"), 0.0, MAX_DURATION_S):
        problems.append(f"min_dwell_s must be a number in [0, {MAX_DURATION_S:g}]")
    reference = header.get("position_reference")
    if not (isinstance(reference, list) and len(reference) in {0, len(names) if isinstance(names, list) else 0}
            and all(is_number(value, -MAX_ANGLE_RAD, MAX_ANGLE_RAD) for value in reference)):
        problems.append(f"position_reference must be empty or one angle in [-{MAX_ANGLE_RAD:g}, "
                        f"{MAX_ANGLE_RAD:g}] rad per joint")
    if not is_number(header.get("offset_time_constant_s"), 0.0, MAX_TIME_CONSTANT_S):
        problems.append(f"offset_time_constant_s must be a number in [0, {MAX_TIME_CONSTANT_S:g}]")
    if header.get("velocity_source") not in VELOCITY_SOURCES:
        problems.append(f"velocity_source must be one of {', '.join(VELOCITY_SOURCES)}")
    if not isinstance(header.get("training"), dict):
        problems.append("training must be an object")
    if not (isinstance(channels, list) and 0 < len(channels) <= MAX_CHANNELS
            and all(isinstance(spec, dict) for spec in channels)):
        return [*problems, f"channels must be a list of 1 to {MAX_CHANNELS} objects"]
    if not (isinstance(voters, list) and len(voters) <= MAX_CHANNELS
            and all(isinstance(spec, dict) for spec in voters)):
        return [*problems, f"voters must be a list of at most {MAX_CHANNELS} objects"]
    for kind, specs in (("channel", channels), ("voter", voters)):
        for index, spec in enumerate(specs):
            joints = spec.get("joint_indices")
            if not (is_text(spec.get("name"), MAX_NAME) and is_text(spec.get("basis"), MAX_NAME)
                    and is_int(spec.get("n_modes"), 1, MAX_MODES) and isinstance(joints, list) and joints
                    and isinstance(names, list) and all(is_int(joint, 0, len(names) - 1) for joint in joints)
                    and len(set(joints)) == len(joints)):
                problems.append(f"{kind} {index}: name, basis, n_modes or joint_indices")
    if problems:
        return problems
    if math.prod(spec["n_modes"] for spec in channels) > MAX_MODES:
        problems.append(f"more than {MAX_MODES} combined modes")
    for key, owners in (("transitions", channels), ("voter_transitions", voters)):
        listed = header.get(key)
        if not (isinstance(listed, list) and all(_is_transition(t, owners) for t in listed)):
            problems.append(f"{key} must name a channel and two different modes of it, an event name, an offset "
                            f"within {MAX_DURATION_S:g} s, a period in [0, {MAX_DURATION_S:g}] s and a count")
    return problems


def _is_transition(transition: Any, channels: list[dict[str, Any]]) -> bool:
    if not (isinstance(transition, dict) and set(transition) <= TRANSITION_FIELDS
            and is_int(transition.get("channel"), 0, len(channels) - 1)):
        return False
    n_modes = channels[transition["channel"]]["n_modes"]
    return (is_int(transition.get("source"), 0, n_modes - 1) and is_int(transition.get("target"), 0, n_modes - 1)
            and transition["source"] != transition["target"]  # a mode filter never switches to the mode it is in
            and is_text(transition.get("event", ""), MAX_NAME, allow_empty=True)
            and is_number(transition.get("offset_s", 0.0), -MAX_DURATION_S, MAX_DURATION_S)
            and is_number(transition.get("period_s", 0.0), 0.0, MAX_DURATION_S)
            and is_int(transition.get("count", 0), 0, 2**62))


def _channel_problems(prefix: str, spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> list[str]:
    """Shapes from the header alone (the lift's size in closed form), then the arrays against them."""
    n_state = 2 * len(spec["joint_indices"])  # [positions, velocities] of the channel's joints
    try:
        n_features = feature_count(spec["basis"], n_state)
    except ValueError as error:
        return [f"basis {spec['basis']!r}: {error}"]
    if n_features > MAX_FEATURES:
        return [f"basis {spec['basis']!r} on {n_state} state coordinates lifts to {n_features} features "
                f"(at most {MAX_FEATURES})"]
    stored = spec.get("n_features", n_features)
    if not is_int(stored, 1, MAX_FEATURES) or stored != n_features:  # an int: "10" or 10.0 is not 10 here
        return [f"n_features {stored!r}, but basis {spec['basis']!r} on a state size of {n_state} "
                f"(positions and velocities of {n_state // 2} joints) gives {n_features}"]
    n_modes = spec["n_modes"]
    shapes = {"state_mean": (n_state,), "state_scale": (n_state,), "weights": (n_modes, n_features),
              "bias": (n_modes,)}
    problems = array_problems(arrays, {f"{prefix}_{name}": shape for name, shape in shapes.items()})
    if problems:
        return problems
    return scale_problems(f"{prefix}_state_scale", arrays)
