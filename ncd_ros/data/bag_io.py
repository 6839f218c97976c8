"""rosbag2 bags (MCAP or sqlite3) in the layout of docs/interfaces.md, read and written with ``rosbags`` only.

No rclpy here: bags are data, and the library, the CLI and the tests must work without a ROS runtime.

Writing: :func:`write_bag` is the one generic writer (any standard message type, built with
:data:`TYPESTORE`); it writes into a temporary folder beside the target and renames it at the end, so a
failure never leaves half a bag. :func:`write_recording_bag` and :func:`import_walking_csv` build the
documented layout on top of it.

Reading: sample time is ``header.stamp`` where a message has one, else the bag's log time; if every
``header.stamp`` on a topic is zero (publishers that never set it), the log time is used for that topic.
Samples are sorted by that time: a bag's log order is arrival order, which transport may shuffle slightly.
Two samples of one topic with the same time are rejected, since no estimator could order them.
"""

from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import apsw
import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from ncd_ros.data.recording import ContactTruth, JointSeries, Recording
from ncd_ros.data.truth import FORCE_THRESHOLD_N, HYSTERESIS_N, MIN_DURATION_S, contact_from_force, truth_from_contact
from ncd_ros.data.walking_csv import read_walking_csv, read_walking_table
from ncd_ros.errors import InputDataError, NcdError
from ncd_ros.vocabulary import JOINT_NAMES, JOINT_TOPIC, SIDES, seconds_to_ns, stamp_parts, stamp_to_seconds

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}  # keys: vocabulary.BAG_STORAGES
BAG_VERSION: Literal[9] = 9  # rosbag2 metadata version written by Jazzy

WRENCH_TOPICS = tuple(f"/{side}_foot/wrench" for side in SIDES)
CONTACT_TOPICS = tuple(f"/{side}_foot/contact" for side in SIDES)

JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"
BOOL = "std_msgs/msg/Bool"

Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
Header = TYPESTORE.types["std_msgs/msg/Header"]
Vector3 = TYPESTORE.types["geometry_msgs/msg/Vector3"]
Wrench = TYPESTORE.types["geometry_msgs/msg/Wrench"]
JointState = TYPESTORE.types[JOINT_STATE]
WrenchStamped = TYPESTORE.types[WRENCH_STAMPED]
Bool = TYPESTORE.types[BOOL]

# What rosbags raises on a damaged file: bad records, bad CDR, bad text, lengths that are garbage (a huge
# "size" read from a flipped byte ends in MemoryError or OverflowError), a damaged database (rosbags reads
# .db3 with apsw). Each means "not a readable bag".
CORRUPT_BAG_ERRORS = (ReaderError, SerdeError, UnicodeDecodeError, struct.error, OverflowError, MemoryError,
                      sqlite3.DatabaseError, apsw.Error)
MAX_STAMP_S = 2**31  # builtin_interfaces/Time.sec is an int32 and a bag's log time an unsigned count of ns

BagMessage = tuple[str, Any, int]
"""What :func:`write_bag` takes: (topic, rosbags message instance, log time in ns)."""


def make_header(seconds: float, frame_id: str = "") -> Any:
    """A ``std_msgs/msg/Header`` stamped ``seconds``."""
    sec, nanosec = stamp_parts(seconds)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _stamp_seconds(message: Any) -> float:
    return stamp_to_seconds(message.header.stamp.sec, message.header.stamp.nanosec)


def write_bag(bag_path: str | Path, messages: Iterable[BagMessage], *, storage: str = "mcap") -> Path:
    """Write ``(topic, message, log_time_ns)`` triples to a new bag; one connection per topic, types taken
    from the messages (standard Jazzy types of :data:`TYPESTORE`). Atomic: nothing exists at ``bag_path``
    unless every message was written.
    """
    bag_path = Path(bag_path)
    if storage not in STORAGES:
        raise NcdError(f"unknown bag storage {storage!r} (choose one of {', '.join(STORAGES)})")
    if bag_path.exists():
        raise NcdError(f"{bag_path}: already exists; bags are never overwritten, remove it or choose another name")
    staging = Path(tempfile.mkdtemp(prefix=f".{bag_path.name}.", suffix=".partial", dir=bag_path.parent))
    try:
        # rosbag2 names the storage file after the bag folder, so stage under the final name.
        staged = staging / bag_path.name
        with Writer(staged, version=BAG_VERSION, storage_plugin=STORAGES[storage]) as writer:
            connections = {}
            for topic, message, log_time_ns in messages:
                msgtype = message.__msgtype__
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                writer.write(connections[topic], log_time_ns, TYPESTORE.serialize_cdr(message, msgtype))
        os.rename(staged, bag_path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return bag_path


def _joint_messages(joints: JointSeries, topic: str) -> Iterator[BagMessage]:
    names = list(joints.joint_names)
    empty = np.zeros(0, dtype=np.float64)
    for row, stamp in enumerate(joints.stamps):
        message = JointState(
            header=make_header(stamp),
            name=names,
            position=joints.positions[row],
            velocity=empty if joints.velocities is None else joints.velocities[row],
            effort=empty if joints.efforts is None else joints.efforts[row],
        )
        yield topic, message, seconds_to_ns(stamp)


def _wrench_messages(side: str, stamps: np.ndarray, force_z: np.ndarray, topic: str) -> Iterator[BagMessage]:
    zero = Vector3(x=0.0, y=0.0, z=0.0)
    for stamp, value in zip(stamps, force_z, strict=True):
        wrench = Wrench(force=Vector3(x=0.0, y=0.0, z=float(value)), torque=zero)
        yield topic, WrenchStamped(header=make_header(stamp, f"{side}_foot"), wrench=wrench), seconds_to_ns(stamp)


def _contact_messages(stamps: np.ndarray, contact: np.ndarray, topic: str) -> Iterator[BagMessage]:
    for stamp, value in zip(stamps, contact, strict=True):
        yield topic, Bool(data=bool(value)), seconds_to_ns(stamp)


def write_recording_bag(joints: JointSeries, bag_path: str | Path, *,
                        force: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                        contact: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
                        storage: str = "mcap", joint_topic: str = JOINT_TOPIC,
                        wrench_topics: Sequence[str] = WRENCH_TOPICS,
                        contact_topics: Sequence[str] = CONTACT_TOPICS) -> Path:
    """A bag of the documented layout: JointState samples, and per side ``(stamps, values)`` of vertical force
    (WrenchStamped ``wrench.force.z``) and/or contact (Bool). Messages are logged at their sample time, in
    time order. A :class:`Recording` is written with ``contact=recording.truth.contact``.
    """
    if len(joints) and not (joints.stamps[0] >= 0 and joints.stamps[-1] < MAX_STAMP_S):
        raise InputDataError(f"{bag_path}: sample times {joints.stamps[0]:g} .. {joints.stamps[-1]:g} s do not fit "
                             f"a bag (0 <= t < {MAX_STAMP_S} s); shift the recording's time column")
    streams: list[BagMessage] = list(_joint_messages(joints, joint_topic))
    for side, topic in zip(SIDES, wrench_topics, strict=True):
        if force and side in force:
            streams.extend(_wrench_messages(side, *force[side], topic))
    for side, topic in zip(SIDES, contact_topics, strict=True):
        if contact and side in contact:
            streams.extend(_contact_messages(*contact[side], topic))
    streams.sort(key=lambda item: item[2])
    return write_bag(bag_path, streams, storage=storage)


def import_walking_csv(csv_path: str | Path, bag_path: str | Path, *, storage: str = "mcap") -> Path:
    """``ncd import-csv``: a canonical walking CSV to a bag; ``*_grf`` -> wrench, ``*_contact`` -> Bool."""
    table = read_walking_table(csv_path)
    stamps = table.joints.stamps
    force = {side: (stamps, values) for side, values in table.force.items()} if table.force else None
    contact = {side: (stamps, values) for side, values in table.contact.items()} if table.contact else None
    return write_recording_bag(table.joints, bag_path, force=force, contact=contact, storage=storage)


@contextmanager
def _open(path: Path) -> Iterator[Reader]:
    """An open Reader; a file that is not a bag, or is damaged anywhere, becomes an InputDataError naming it."""
    if not path.exists():
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))
    try:
        reader = Reader(path)
        reader.open()
    except (*CORRUPT_BAG_ERRORS, FileNotFoundError, TypeError) as error:  # TypeError: rosbags on an empty MCAP
        raise InputDataError(f"{path}: not a readable rosbag2 bag ({type(error).__name__}: {error})") from None
    try:
        yield reader
    except CORRUPT_BAG_ERRORS as error:
        raise InputDataError(f"{path}: damaged bag ({type(error).__name__}: {error})") from None
    finally:
        reader.close()


def _topic_connections(path: Path, reader: Reader, topics: Iterable[str]) -> list:
    available = {connection.topic for connection in reader.connections}
    missing = [topic for topic in topics if topic not in available]
    if missing:
        raise InputDataError(f"{path}: no topic {', '.join(missing)} in the bag; it has: "
                             f"{', '.join(sorted(available)) or 'no topics'}")
    return [connection for connection in reader.connections if connection.topic in set(topics)]


def iter_bag_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, log_time_ns, raw_cdr)`` of the given topics (default all), in log order, for replay.

    Raw CDR can be published as is or decoded with ``TYPESTORE.deserialize_cdr(raw, msgtype)``.
    """
    path = Path(path)
    with _open(path) as reader:
        wanted = _topic_connections(path, reader, topics) if topics is not None else reader.connections
        for connection, log_time_ns, raw in reader.messages(connections=wanted):
            yield connection.topic, connection.msgtype, log_time_ns, bytes(raw)


def _read_topic(path: Path, reader: Reader, topic: str, msgtype: str) -> tuple[np.ndarray, list]:
    """Sample times (s) and decoded messages of one topic, sorted by time (see the module docstring)."""
    connections = _topic_connections(path, reader, [topic])
    wrong = {connection.msgtype for connection in connections} - {msgtype}
    if wrong:
        raise InputDataError(f"{path}: topic {topic} has type {', '.join(sorted(wrong))}, expected {msgtype}")
    log_times, messages = [], []
    for connection, log_time_ns, raw in reader.messages(connections=connections):
        messages.append(TYPESTORE.deserialize_cdr(raw, connection.msgtype))
        log_times.append(log_time_ns / 1e9)
    if not messages:
        raise InputDataError(f"{path}: topic {topic} has no messages")
    stamps = np.array(log_times)
    if hasattr(messages[0], "header"):
        header_stamps = np.array([_stamp_seconds(message) for message in messages])
        if np.any(header_stamps != 0):
            stamps = header_stamps
    order = np.argsort(stamps, kind="stable")
    stamps = stamps[order]
    repeated = np.flatnonzero(np.diff(stamps) == 0)
    if repeated.size:
        raise InputDataError(f"{path}: topic {topic} has two samples stamped {stamps[repeated[0]]:.9f} s")
    return stamps, [messages[index] for index in order]


def _optional_field(path: Path, topic: str, field: str, values: list[np.ndarray],
                    columns: list[np.ndarray]) -> np.ndarray | None:
    """A JointState array field (velocity/effort): empty in every message, or given for every joint."""
    given = np.array([value.size > 0 for value in values])
    if not given.any():
        return None
    if not given.all():
        raise InputDataError(f"{path}: topic {topic}: {field} is empty in {int((~given).sum())} of "
                             f"{given.size} messages; give it in all of them or in none")
    return np.array([value[index] for value, index in zip(values, columns, strict=True)])


def _read_joints(path: Path, reader: Reader, topic: str, joint_names: Sequence[str]) -> JointSeries:
    stamps, messages = _read_topic(path, reader, topic, JOINT_STATE)
    columns = []
    layouts: dict[tuple[str, ...], np.ndarray] = {}
    for number, message in enumerate(messages):
        names = tuple(message.name)
        if names not in layouts:
            missing = [joint for joint in joint_names if joint not in names]
            if missing:
                raise InputDataError(f"{path}: topic {topic}: joint {', '.join(missing)} missing at "
                                     f"t={stamps[number]:.6f} s; names present: {', '.join(names) or 'none'}")
            layouts[names] = np.array([names.index(joint) for joint in joint_names])
        for field in ("position", "velocity", "effort"):
            size = len(getattr(message, field))
            if size != len(names) and (field == "position" or size):
                raise InputDataError(f"{path}: topic {topic}: {size} {field} values for {len(names)} names "
                                     f"at t={stamps[number]:.6f} s")
        columns.append(layouts[names])
    positions = np.array([message.position[index] for message, index in zip(messages, columns, strict=True)])
    velocities = _optional_field(path, topic, "velocity", [m.velocity for m in messages], columns)
    efforts = _optional_field(path, topic, "effort", [m.effort for m in messages], columns)
    for field, values in (("position", positions), ("velocity", velocities)):
        if values is not None and not np.isfinite(values).all():
            row, column = np.argwhere(~np.isfinite(values))[0]
            raise InputDataError(f"{path}: topic {topic}: {field} of {joint_names[column]} is {values[row, column]} "
                                 f"at t={stamps[row]:.6f} s (must be a finite number)")
    return JointSeries(stamps, tuple(joint_names), positions, velocities, efforts)


def _read_truth(path: Path, reader: Reader, wrench_topics: Sequence[str], contact_topics: Sequence[str],
                force_threshold: float, hysteresis: float, min_duration: float) -> ContactTruth | None:
    """Per side: force thresholding where the wrench topic exists, else the Bool contact topic, else none."""
    available = {connection.topic for connection in reader.connections}
    signals = {}
    for side, wrench_topic, contact_topic in zip(SIDES, wrench_topics, contact_topics, strict=True):
        if wrench_topic in available:
            stamps, messages = _read_topic(path, reader, wrench_topic, WRENCH_STAMPED)
            force = np.array([message.wrench.force.z for message in messages])
            signals[side] = (stamps, contact_from_force(stamps, force, force_threshold, hysteresis, 0.0))
        elif contact_topic in available:
            stamps, messages = _read_topic(path, reader, contact_topic, BOOL)
            signals[side] = (stamps, np.array([message.data for message in messages], dtype=bool))
    return truth_from_contact(signals, min_duration) if signals else None


def read_recording(path: str | Path, *, joint_topic: str = JOINT_TOPIC, joint_names: Sequence[str] = JOINT_NAMES,
                   wrench_topics: Sequence[str] = WRENCH_TOPICS, contact_topics: Sequence[str] = CONTACT_TOPICS,
                   force_threshold: float = FORCE_THRESHOLD_N, hysteresis: float = HYSTERESIS_N,
                   min_duration: float = MIN_DURATION_S) -> Recording:
    """A bag (folder, bare ``.mcap`` or ``.db3``) as a :class:`Recording`, joints in ``joint_names`` order.

    JointState name order is free and extra joints are ignored; topics are ``(left, right)`` pairs. Contact
    truth per side: the wrench topic thresholded (see :mod:`ncd_ros.data.truth`) if the bag has it, else the Bool
    contact topic, else none; ``truth`` is None when neither side has either.
    """
    path = Path(path)
    with _open(path) as reader:
        joints = _read_joints(path, reader, joint_topic, joint_names)
        truth = _read_truth(path, reader, wrench_topics, contact_topics, force_threshold, hysteresis,
                            min_duration)
    return Recording(joints, truth, str(path))


def load_recording(path: str | Path, **options) -> Recording:
    """A recording from a canonical CSV (``*.csv``) or a bag (anything else); ``options`` go to
    :func:`read_recording` for bags; for a CSV only the contact-truth options apply.
    """
    path = Path(path)
    if path.suffix.lower() == ".csv":
        truth_options = {key: options[key] for key in ("force_threshold", "hysteresis", "min_duration")
                         if key in options}
        return read_walking_csv(path, **truth_options)
    return read_recording(path, **options)
