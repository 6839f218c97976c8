"""In-memory walking recordings: joint samples plus optional contact truth, independent of their file format.

Pure numpy, so the estimator, the scorer and the tests share one representation whether the data came from a
CSV, a bag or a simulation.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ncd_ros.errors import InputDataError, names_shown

MAX_JOINT_VALUE = 1e6
"""Largest joint position or velocity magnitude a reader accepts: far beyond any joint in radians or degrees, so
only a broken sensor or export gets there, and squared or cubed by a lift such values overflow to inf."""


def check_magnitude(where: str, stamps: np.ndarray, values: np.ndarray, joint_names: tuple[str, ...],
                    field: str = "position") -> None:
    """InputDataError naming the first sample whose ``field`` exceeds :data:`MAX_JOINT_VALUE` in magnitude."""
    beyond = np.abs(values) > MAX_JOINT_VALUE
    if beyond.any():
        row, column = np.argwhere(beyond)[0]
        raise InputDataError(f"{where}: {field} of {joint_names[column]} is {values[row, column]:g} at "
                             f"t={stamps[row]:.6f} s: beyond +-{MAX_JOINT_VALUE:g}, not a joint measurement")


def check_joint_names(names: Sequence[str], where: str) -> None:
    """InputDataError naming ``where`` if a joint is named twice (each name is one column, and the same joint fed
    into two model columns gives events that are wrong, not an error), or with a character a model file may not
    hold (a control character or an invisible space: the model would be written, then refused when read), or
    blank (no JointState names a joint so: the node's ``joint_names`` would reject every sample). The names are
    shown escaped and bounded: the node's parameter request comes from anyone on the network."""
    repeated = sorted({name for name in names if list(names).count(name) > 1})
    if repeated:
        raise InputDataError(f"{where}: joint names {names_shown(repeated)} given twice (each joint is one column)")
    unfit = [name for name in names if not (name.isprintable() and name.strip())]
    if unfit:
        raise InputDataError(f"{where}: joint names {names_shown(unfit)} hold a control character or an invisible "
                             "space, or are blank; name the joints in printable characters")


def _time_mask(stamps: np.ndarray, start: float, end: float) -> np.ndarray:
    return (stamps >= start) & (stamps < end)


def _optional_rows(array: np.ndarray | None, mask: np.ndarray) -> np.ndarray | None:
    return None if array is None else array[mask]


@dataclass(frozen=True, eq=False)
class JointSeries:
    """Time-aligned joint samples; column j of every array is joint ``joint_names[j]``.

    ``stamps`` are seconds, strictly increasing (every reader sorts or rejects before building one), so
    windows and finite differences never meet repeated or backward times.
    """

    stamps: np.ndarray
    joint_names: tuple[str, ...]
    positions: np.ndarray
    velocities: np.ndarray | None = None
    efforts: np.ndarray | None = None

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps, dtype=np.float64)
        if stamps.ndim != 1 or not np.all(np.diff(stamps) > 0):
            raise ValueError("JointSeries.stamps must be a 1-D strictly increasing array")
        expected = (stamps.size, len(self.joint_names))
        for field in ("positions", "velocities", "efforts"):
            value = getattr(self, field)
            if value is None:
                continue
            value = np.asarray(value, dtype=np.float64)
            if value.shape != expected:
                raise ValueError(f"JointSeries.{field} has shape {value.shape}, expected {expected}")
            object.__setattr__(self, field, value)
        object.__setattr__(self, "stamps", stamps)
        object.__setattr__(self, "joint_names", tuple(self.joint_names))

    def __len__(self) -> int:
        return int(self.stamps.size)

    @property
    def duration(self) -> float:
        """Seconds from the first to the last sample (0 for fewer than two samples)."""
        return float(self.stamps[-1] - self.stamps[0]) if self.stamps.size else 0.0

    def select(self, names: Sequence[str], where: str) -> JointSeries:
        """The columns of ``names``, in that order (a CSV's joints have fixed names; a model's may be in another
        order or a subset); InputDataError naming ``where`` and the joints it has if one is not there."""
        check_joint_names(names, where)
        missing = [name for name in names if name not in self.joint_names]
        if missing:
            raise InputDataError(f"{where}: no joint {', '.join(missing)} (its joints: {', '.join(self.joint_names)}); "
                                 "--joint-names names which of them feed the model's joints, in the model's order")
        columns = [self.joint_names.index(name) for name in names]
        return JointSeries(self.stamps, tuple(names), self.positions[:, columns],
                           None if self.velocities is None else self.velocities[:, columns],
                           None if self.efforts is None else self.efforts[:, columns])

    def between(self, start: float, end: float) -> JointSeries:
        """The samples with absolute stamps in [start, end) (``Recording.window`` takes relative times)."""
        mask = _time_mask(self.stamps, start, end)
        return JointSeries(self.stamps[mask], self.joint_names, self.positions[mask],
                           _optional_rows(self.velocities, mask), _optional_rows(self.efforts, mask))


@dataclass(frozen=True, eq=False)
class ContactTruth:
    """Ground-truth foot contact per side and the gait events derived from it.

    ``contact[side] = (stamps, in_contact)``; ``events[name]`` holds the sorted times (s) of one
    :data:`EVENT_NAMES` entry. Events are edges of the contact signal only: a recording that starts in
    contact has no heel strike at its first sample.
    """

    contact: Mapping[str, tuple[np.ndarray, np.ndarray]]
    events: Mapping[str, np.ndarray]

    def between(self, start: float, end: float) -> ContactTruth:
        """Contact samples and events with absolute times in [start, end) (``Recording.window``: relative)."""
        contact = {}
        for side, (stamps, in_contact) in self.contact.items():
            mask = _time_mask(stamps, start, end)
            contact[side] = (stamps[mask], in_contact[mask])
        events = {name: times[_time_mask(times, start, end)] for name, times in self.events.items()}
        return ContactTruth(contact, events)


@dataclass(frozen=True, eq=False)
class Recording:
    """One walking recording: joint samples, contact truth if the source had any, and where it came from."""

    joints: JointSeries
    truth: ContactTruth | None
    source: str

    @property
    def truth_events(self) -> dict[str, np.ndarray]:
        """The truth's events that occur at least once (none without truth): what training can name and score."""
        if self.truth is None:
            return {}
        return {name: times for name, times in self.truth.events.items() if len(times)}

    @property
    def start_time(self) -> float:
        """Absolute stamp of the first joint sample, the origin of :meth:`window` times."""
        return float(self.joints.stamps[0])

    def window(self, start: float = 0.0, duration: float | None = None) -> Recording:
        """The part [start, start + duration) in seconds RELATIVE to the first joint sample (CLI semantics).

        ``duration=None`` keeps everything after ``start``.
        """
        begin = self.start_time + start
        end = np.inf if duration is None else begin + duration
        truth = None if self.truth is None else self.truth.between(begin, end)
        return Recording(self.joints.between(begin, end), truth, self.source)


class RecordingChunks(Protocol):
    """A recording read in chunks (e.g. ``bag_io.BagRecordingStream``): joint chunks in time order, then ``truth``
    (known once every chunk has been read)."""

    @property
    def source(self) -> str: ...

    @property
    def truth(self) -> ContactTruth | None: ...

    def __iter__(self) -> Iterator[JointSeries]: ...
