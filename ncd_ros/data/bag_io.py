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
import functools
import heapq
import math
import os
import shutil
import sqlite3
import struct
import tempfile
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any, Literal, NamedTuple

import apsw
import numpy as np
import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.errors import ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from ncd_ros.data.atomic import check_stageable, staging_folder
from ncd_ros.data.bag_stream import (
    ALL_TIMES,
    Layout,
    RawBatch,
    TemplateDecoder,
    cdr_align,
    cdr_u32,
    folder_storage,
    header_end,
    index_used,
    make_layout,
    raw_batches,
    read_metadata,
    slot_values,
    storage_files,
    text_field,
)
from ncd_ros.data.mcap_scan import check_chunks, cut_short, zstd_pieces
from ncd_ros.data.paths import check_input_path, enclosing_bag
from ncd_ros.data.recording import ContactTruth, JointSeries, Recording, check_joint_names, check_magnitude
from ncd_ros.data.truth import FORCE_THRESHOLD_N, HYSTERESIS_N, MIN_DURATION_S, contact_from_force, truth_from_contact
from ncd_ros.data.units import check_units
from ncd_ros.data.walking_csv import read_walking_csv, read_walking_table
from ncd_ros.errors import InputDataError, NcdError, one_line
from ncd_ros.vocabulary import (
    BAG_FILE_SUFFIXES,
    JOINT_NAMES,
    JOINT_TOPIC,
    MAX_STAMP_S,
    NS_PER_S,
    SIDES,
    seconds_to_ns,
    stamp_parts,
    stamp_to_seconds,
)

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

# what reading a bag's metadata.yaml (and stat-ing its files) raises when it is damaged: left to rosbags to name
UNREADABLE_METADATA = (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, RecursionError)
BagMessage = tuple[str, Any, int]
"""What :func:`write_bag` takes: (topic, rosbags message instance or :class:`RawMessage`, log time in ns)."""


def make_header(seconds: float, frame_id: str = "") -> Any:
    """A ``std_msgs/msg/Header`` stamped ``seconds``."""
    sec, nanosec = stamp_parts(seconds)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _stamp_seconds(message: Any) -> float:
    """NaN for a nanosec of 1e9 or more: no time, as the node has it (``_TimeOrder`` refuses it by name)."""
    stamp = message.header.stamp
    return stamp_to_seconds(stamp.sec, stamp.nanosec) if stamp.nanosec < NS_PER_S else math.nan


def check_new_bag(bag_path: str | Path) -> None:
    """Refuse a bag name that exists (a dangling link too): bags are never overwritten (``--force`` is for files),
    nor written inside another bag's folder; a command that works before it writes one calls this first."""
    if os.path.lexists(bag_path):
        raise NcdError(f"{bag_path}: already exists; bags are never overwritten, remove it or choose another name")
    if (bag := enclosing_bag(bag_path)) is not None:
        raise NcdError(f"{bag_path}: is inside the bag folder {bag}; write the bag outside it")
    check_stageable(bag_path)


def write_bag(bag_path: str | Path, messages: Iterable[BagMessage], *, storage: str = "mcap") -> Path:
    """Write ``(topic, message, log_time_ns)`` triples to a new bag; one connection per topic, types taken
    from the messages (standard Jazzy types of :data:`TYPESTORE`). Atomic: nothing exists at ``bag_path``
    unless every message was written.
    """
    bag_path = Path(bag_path)
    if storage not in STORAGES:
        raise NcdError(f"unknown bag storage {storage!r} (choose one of {', '.join(STORAGES)})")
    check_new_bag(bag_path)
    with staging_folder(bag_path) as staging:
        # rosbag2 names the storage file after the bag folder, so stage under the final name.
        staged = staging / bag_path.name
        with Writer(staged, version=BAG_VERSION, storage_plugin=STORAGES[storage]) as writer:
            connections = {}
            for topic, message, log_time_ns in messages:
                raw = isinstance(message, RawMessage)
                msgtype = message.msgtype if raw else message.__msgtype__
                if topic not in connections:
                    connections[topic] = writer.add_connection(topic, msgtype, typestore=TYPESTORE)
                writer.write(connections[topic], log_time_ns,
                             message.data if raw else TYPESTORE.serialize_cdr(message, msgtype))
        os.rename(staged, bag_path)
    return bag_path


class RawMessage(NamedTuple):
    """A message already serialised to CDR: :func:`write_bag` writes it as is."""

    msgtype: str
    data: bytes


ENCODE_BLOCK = 10_000  # messages serialised by one template


def _stamp_columns(stamps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``seconds_to_ns`` and ``stamp_parts`` of every stamp at once: (ns, sec, nanosec)."""
    ns = np.rint(np.asarray(stamps, dtype=np.float64) * 1e9).astype(np.int64)
    sec, nanosec = np.divmod(ns, NS_PER_S)
    return ns, sec, nanosec


def _encoded(topic: str, message_at, stamps: np.ndarray, slots: Mapping[str, np.ndarray], decoder: TemplateDecoder,
             stamped: bool = True) -> Iterator[BagMessage]:
    """The ``count`` messages ``message_at(i)`` describes, serialised a block at a time: rosbags serialises the
    block's first message, the others are copies of it with their ``slots`` values written in (the layout of
    :class:`TemplateDecoder`); the block's last message is checked against rosbags, and a block that does not match
    is serialised message by message. Building and serialising a message object costs about 15 us, a copy 1 us.
    Messages are logged at their sample time; ``stamped`` ones carry it in ``header.stamp`` too."""
    count = len(stamps)
    for low in range(0, count, ENCODE_BLOCK):
        high = min(count, low + ENCODE_BLOCK)
        log_ns, sec, nanosec = _stamp_columns(stamps[low:high])
        block_slots = {name: values[low:high] for name, values in slots.items()}
        if stamped:
            block_slots.update(sec=sec, nanosec=nanosec)
        first = message_at(low)
        msgtype = first.__msgtype__
        template = bytes(TYPESTORE.serialize_cdr(first, msgtype))
        layout, size, blob = decoder.layout_of(template), len(template), None
        if layout is not None:
            rows = np.tile(np.frombuffer(template, np.uint8), (high - low, 1))
            for name, values in block_slots.items():
                offset, dtype, width = layout.slots[name]
                if width:
                    block = np.ascontiguousarray(values, dtype=dtype).reshape(high - low, width)
                    rows[:, offset: offset + block.itemsize * width] = block.view(np.uint8)
            blob = rows.tobytes()
            if blob[-size:] != bytes(TYPESTORE.serialize_cdr(message_at(high - 1), msgtype)):
                blob = None
        for index in range(low, high):
            data = (bytes(TYPESTORE.serialize_cdr(message_at(index), msgtype)) if blob is None
                    else blob[(index - low) * size: (index - low + 1) * size])
            yield topic, RawMessage(msgtype, data), int(log_ns[index - low])


def _joint_messages(joints: JointSeries, topic: str) -> Iterator[BagMessage]:
    names = list(joints.joint_names)
    empty = np.zeros(0, dtype=np.float64)

    def message_at(row: int) -> object:
        return JointState(
            header=make_header(joints.stamps[row]),
            name=names,
            position=joints.positions[row],
            velocity=empty if joints.velocities is None else joints.velocities[row],
            effort=empty if joints.efforts is None else joints.efforts[row],
        )

    slots = {"position": joints.positions}
    for field, values in (("velocity", joints.velocities), ("effort", joints.efforts)):
        if values is not None:
            slots[field] = values
    yield from _encoded(topic, message_at, joints.stamps, slots, _JointStateDecoder(Path(topic), topic, names))


def _wrench_messages(side: str, stamps: np.ndarray, force_z: np.ndarray, topic: str) -> Iterator[BagMessage]:
    zero = Vector3(x=0.0, y=0.0, z=0.0)

    def message_at(row: int) -> object:
        wrench = Wrench(force=Vector3(x=0.0, y=0.0, z=float(force_z[row])), torque=zero)
        return WrenchStamped(header=make_header(stamps[row], f"{side}_foot"), wrench=wrench)

    yield from _encoded(topic, message_at, stamps, {"value": np.asarray(force_z, dtype=np.float64)}, _WrenchDecoder())


def _contact_messages(stamps: np.ndarray, contact: np.ndarray, topic: str) -> Iterator[BagMessage]:
    def message_at(row: int) -> object:
        return Bool(data=bool(contact[row]))

    yield from _encoded(topic, message_at, stamps, {"value": np.asarray(contact, dtype=bool)}, _BoolDecoder(),
                        stamped=False)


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
    return write_recording_chunks([(joints, force, contact)], bag_path, storage=storage, joint_topic=joint_topic,
                                  wrench_topics=wrench_topics, contact_topics=contact_topics)


RecordingChunk = tuple[JointSeries, Mapping[str, tuple[np.ndarray, np.ndarray]] | None,
                       Mapping[str, tuple[np.ndarray, np.ndarray]] | None]
"""(joints, force, contact) of one stretch of a recording, as :func:`write_recording_bag` takes them."""


def write_recording_chunks(chunks: Iterable[RecordingChunk], bag_path: str | Path, *, storage: str = "mcap",
                           joint_topic: str = JOINT_TOPIC, wrench_topics: Sequence[str] = WRENCH_TOPICS,
                           contact_topics: Sequence[str] = CONTACT_TOPICS) -> Path:
    """:func:`write_recording_bag` of a recording given in consecutive stretches (each later than the last), so a
    writer never holds more than one stretch: the bag is the one the whole recording would give."""
    def messages() -> Iterator[BagMessage]:
        for joints, force, contact in chunks:
            if len(joints) and not (joints.stamps[0] >= 0 and joints.stamps[-1] < MAX_STAMP_S):
                raise InputDataError(f"{bag_path}: sample times {joints.stamps[0]:g} .. {joints.stamps[-1]:g} s do "
                                     f"not fit a bag (0 <= t < {MAX_STAMP_S} s); shift the recording's time column")
            streams: list[Iterator[BagMessage]] = [_joint_messages(joints, joint_topic)]
            for side, topic in zip(SIDES, wrench_topics, strict=True):
                if force and side in force:
                    streams.append(_wrench_messages(side, *force[side], topic))
            for side, topic in zip(SIDES, contact_topics, strict=True):
                if contact and side in contact:
                    streams.append(_contact_messages(*contact[side], topic))
            # Each stream is in time order: merged lazily, one message at a time (ties keep the stream order).
            yield from heapq.merge(*streams, key=lambda item: item[2])

    return write_bag(bag_path, messages(), storage=storage)


def import_walking_csv(csv_path: str | Path, bag_path: str | Path, *, storage: str = "mcap") -> Path:
    """``ncd import-csv``: a canonical walking CSV to a bag; ``*_grf`` -> wrench, ``*_contact`` -> Bool."""
    table = read_walking_table(csv_path)
    stamps = table.joints.stamps
    force = {side: (stamps, values) for side, values in table.force.items()} if table.force else None
    contact = {side: (stamps, values) for side, values in table.contact.items()} if table.contact else None
    return write_recording_bag(table.joints, bag_path, force=force, contact=contact, storage=storage)


_NOT_A_BAG_HINTS = {".csv": "; `ncd import-csv` makes a bag of a CSV recording",
                    ".npz": "; a model file, which commands take with --model"}


@contextmanager
def _open(path: Path) -> Iterator[Reader]:
    """An open Reader; a file that is not a bag, or is damaged anywhere, becomes an InputDataError naming it."""
    if not path.exists():
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(path))
    check_input_path(path, "a bag folder or storage file")
    if path.is_file() and path.suffix not in BAG_FILE_SUFFIXES:
        raise InputDataError(f"{path}: not a rosbag2 bag (a folder with metadata.yaml, or a storage file "
                             f"{' or '.join(BAG_FILE_SUFFIXES)}){_NOT_A_BAG_HINTS.get(path.suffix.lower(), '')}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        # a FIFO named *.mcap is not opened: the open would wait for a writer
        unfinished = sorted(file for file in path.glob("*.mcap") if file.is_file() and cut_short(file))
        if unfinished:  # rosbag2 writes metadata.yaml when it stops recording: a recorder that crashed left none
            raise InputDataError(_cut_short_advice(path, unfinished[0]))
        storage = sorted(str(file) for pattern in ("*.mcap", "*.db3") for file in path.glob(pattern))
        raise InputDataError(f"{path}: a folder without metadata.yaml, so not a rosbag2 bag; "
                             + (f"give its storage file ({', '.join(storage)}) instead, or " if storage else "")
                             + "`ros2 bag reindex` rebuilds a lost metadata.yaml")
    with ExitStack() as stack:
        readable = _unpacked(path, stack)
        try:
            files = storage_files(readable)[1]
        except UNREADABLE_METADATA as error:  # what is not read here is not checked: not left to rosbags' parser
            raise InputDataError(f"{path}: not a readable rosbag2 bag (metadata.yaml: {_described(error)})") from None
        for file in files:
            if not file.is_file():  # before anything opens it: a FIFO would hang the read
                raise InputDataError(f"{path}: its storage file {file.name} (listed in metadata.yaml) is "
                                     + ("not a regular file" if file.exists() else "missing"))
            try:
                check_chunks(file)
            except struct.error as error:  # check_chunks gives every damage as one
                raise InputDataError(f"{path}: damaged bag ({type(error).__name__}: {error})") from None
        try:
            reader = Reader(readable)
            reader.open()
        # TypeError: rosbags on an empty MCAP; RecursionError: a metadata.yaml nested thousands deep
        except (*CORRUPT_BAG_ERRORS, FileNotFoundError, TypeError, RecursionError) as error:
            raise InputDataError(_unreadable(path, error)) from None
        try:
            yield reader
        except CORRUPT_BAG_ERRORS as error:
            raise InputDataError(f"{path}: damaged bag ({type(error).__name__}: {error})") from None
        finally:
            reader.close()


def _unreadable(path: Path, error: BaseException) -> str:
    """Why rosbags could not open ``path``, and what to do when it is an MCAP file its recorder left unfinished."""
    try:
        storage, files, _ = storage_files(path)
    except UNREADABLE_METADATA:
        storage, files = "", []
    unfinished = [file for file in files if storage == "mcap" and cut_short(file)]
    if unfinished:
        return _cut_short_advice(path, unfinished[0])
    return f"{path}: not a readable rosbag2 bag ({_described(error)})"


def _described(error: BaseException) -> str:
    return f"{type(error).__name__}: {one_line(error)}"  # a YAML error spans lines


def _cut_short_advice(path: Path, file: Path) -> str:
    where = f"{path}" if file == path else f"{path}: its storage file {file.name}"
    return (f"{where} ends before its footer (a recording cut short: the recorder was stopped or the machine lost "
            f"power); `ncd recover-bag {file} -o recovered.mcap` copies its whole messages to a file every command "
            "reads")


UNPACK_HEADROOM_BYTES = 2**30
UNPACK_BLOCK_BYTES = 2**16  # a file-compressed storage file is read in blocks of this size (each zstd frame that ends
# in a block costs a copy of the rest of the block)
MAX_FILE_FRAMES = 2**16  # zstd frames in one storage file (rosbag2 writes one)
MAX_REPLAY_BYTES = 2**31  # a replay holds every message it publishes: more is an error, not the OOM killer's choice


def _unpack_budget() -> int:
    """What a file-compressed bag may unpack to: the temporary folder's free space, less a GiB for everyone else."""
    return shutil.disk_usage(tempfile.gettempdir()).free - UNPACK_HEADROOM_BYTES


def _unpacked(path: Path, stack: ExitStack) -> Path:
    """``path``, or for a file-compressed bag (zstd) a plain copy in the temporary folder, removed when ``stack``
    closes. rosbags would unpack such a bag itself, with no bound (a 64 kB zstd file of zeros is 2 GB), and read the
    copy with every chunk unpacked whole; this copy is refused as soon as it would leave less than
    UNPACK_HEADROOM_BYTES free, and is read as any plain bag is. Anything else (a metadata.yaml that cannot be read
    too: the caller refuses it) is given back as it is."""
    try:
        metadata = read_metadata(path)
        info = metadata["rosbag2_bagfile_information"]
        _, files, compression = folder_storage(path, info)
        if compression != "file" or text_field(info, "compression_format").lower() != "zstd" \
                or not all(file.is_file() for file in files):
            return path
    except UNREADABLE_METADATA:
        return path
    folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="ncd-unpacked-")))
    budget, total = _unpack_budget(), 0
    for file in files:
        try:
            with file.open("rb") as stream, (folder / file.stem).open("wb") as out:
                blocks = iter(functools.partial(stream.read, UNPACK_BLOCK_BYTES), b"")
                for piece in zstd_pieces(blocks, file.name, MAX_FILE_FRAMES):
                    total += len(piece)
                    if total > budget:
                        raise InputDataError(f"{path}: its zstd-compressed files unpack to more than the "
                                             f"{max(budget, 0) / 2**30:.1f} GiB the temporary folder can spare "
                                             f"({tempfile.gettempdir()}); decompress the bag elsewhere first")
                    out.write(piece)
        except struct.error as error:  # not zstd (metadata.yaml says so, wrongly), or cut short
            raise InputDataError(f"{path}: not a readable rosbag2 bag ({error})") from None
    info["compression_mode"] = info["compression_format"] = ""
    info["relative_file_paths"] = [file.stem for file in files]  # rosbags' names for the unpacked files too
    (folder / "metadata.yaml").write_text(yaml.safe_dump(metadata))
    return folder


def _topic_connections(path: Path, reader: Reader, topics: Iterable[str]) -> list:
    available = {connection.topic for connection in reader.connections}
    missing = [topic for topic in topics if topic not in available]
    if missing:
        raise InputDataError(f"{path}: no topic {', '.join(missing)} in the bag; it has: "
                             f"{', '.join(sorted(available)) or 'no topics'}")
    return [connection for connection in reader.connections if connection.topic in set(topics)]


def iter_bag_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """``(topic, msgtype, log_time_ns, raw_cdr)`` of the given topics (default all), in log order, for replay.

    Raw CDR can be published as is or decoded with ``TYPESTORE.deserialize_cdr(raw, msgtype)``. The messages are
    read as :func:`read_recording` reads them (``raw_batches``) and put in log order across topics, at equal log
    times in the order they were written, before the first is given: a replay holds them all anyway, up to
    MAX_REPLAY_BYTES.
    """
    path = Path(path)
    with _open(path) as reader:
        wanted = _topic_connections(path, reader, topics) if topics is not None else reader.connections
        types: dict[str, str] = {}
        for connection in wanted:
            types.setdefault(connection.topic, connection.msgtype)
        messages: list[tuple[int, int, str, bytes]] = []
        held = 0
        for batch in raw_batches(path, reader, list(types)):
            held += int(batch.lengths.sum())
            if held > MAX_REPLAY_BYTES:
                raise InputDataError(f"{path}: its messages{' on ' + ', '.join(types) if topics else ''} hold more "
                                     f"than the {MAX_REPLAY_BYTES / 2**30:g} GiB a replay keeps in memory; replay "
                                     "fewer topics (--topics) or a shorter bag")
            messages.extend((int(batch.log_times[row]), int(batch.places[row]), batch.topic, batch.raw(row))
                            for row in range(len(batch)))
    messages.sort()  # by log time, then by place in the storage (at equal log times, as they were written)
    for log_time_ns, _, topic, raw in messages:
        yield topic, types[topic], log_time_ns, raw


# --- decoding: templates for the three message types the recordings use ------------------------------------
def _header_stamps(batch: RawBatch, rows: np.ndarray, layout: Layout) -> np.ndarray:
    """The header stamps (s) of a batch's ``rows``, as :func:`ncd_ros.vocabulary.stamp_to_seconds` reads one (NaN
    as ``_stamp_seconds`` has it)."""
    nanosec = slot_values(batch, rows, layout, "nanosec")[:, 0].astype(np.int64)
    stamps = (slot_values(batch, rows, layout, "sec")[:, 0].astype(np.int64) * NS_PER_S + nanosec) / 1e9
    return np.where(nanosec < NS_PER_S, stamps, np.nan)


class _JointStateDecoder(TemplateDecoder):
    """JointState -> sample stamp, and position / velocity / effort in ``joint_names`` order (with validation)."""

    FIELDS = ("position", "velocity", "effort")

    def __init__(self, path: Path, topic: str, joint_names: Sequence[str]) -> None:
        super().__init__(lambda raw: TYPESTORE.deserialize_cdr(raw, JOINT_STATE))
        self.path, self.topic, self.joint_names = path, topic, tuple(joint_names)

    def build(self, raw: bytes) -> Layout | None:
        position = cdr_align(header_end(raw), 4)
        count = cdr_u32(raw, position)
        position += 4
        names = []
        for _ in range(count):
            position = cdr_align(position, 4)
            size = cdr_u32(raw, position)
            names.append(raw[8 + position: 7 + position + size].decode())
            position += 4 + size
        keys, slots = [(0, 4), (12, 4 + position)], {"sec": (4, "<i4", 1), "nanosec": (8, "<u4", 1)}
        for field in self.FIELDS:
            position = cdr_align(position, 4)
            count = cdr_u32(raw, position)
            keys.append((4 + position, 8 + position))
            position += 4
            if count:
                position = cdr_align(position, 8)
            slots[field] = (4 + position, "<f8", count)
            position += 8 * count
        return make_layout(raw, keys, slots, tuple(names)) if 4 + position == len(raw) else None

    def empty(self, n: int) -> dict[str, np.ndarray]:
        shape = (n, len(self.joint_names))
        return {"log_time": np.zeros(n, np.int64), "stamp": np.zeros(n), "position": np.zeros(shape),
                "velocity": np.zeros(shape), "velocity_given": np.zeros(n, bool), "effort": np.zeros(shape),
                "effort_given": np.zeros(n, bool)}

    def _columns(self, names: tuple[str, ...], sizes: dict[str, int], when: float) -> np.ndarray:
        missing = [joint for joint in self.joint_names if joint not in names]
        if missing:
            hint = ("; if these are the same joints under other names, `ncd train` / `evaluate` / `bench-node` "
                    "take them with --joint-names, in the model's order"
                    if len(missing) == len(self.joint_names) and names else "")
            raise InputDataError(f"{self.path}: topic {self.topic}: joint {', '.join(missing)} missing at "
                                 f"t={when:.6f} s; names present: {', '.join(names) or 'none'}{hint}")
        repeated = [joint for joint in self.joint_names if names.count(joint) > 1]
        if repeated:  # which of the two is the joint? (the node refuses such a message too)
            raise InputDataError(f"{self.path}: topic {self.topic}: joint {', '.join(repeated)} named twice at "
                                 f"t={when:.6f} s")
        for field, size in sizes.items():
            if size != len(names) and (field == "position" or size):
                raise InputDataError(f"{self.path}: topic {self.topic}: {size} {field} values for {len(names)} "
                                     f"names at t={when:.6f} s")
        return np.array([names.index(joint) for joint in self.joint_names])

    def fill_layout(self, out: dict, rows: np.ndarray, batch: RawBatch, layout: Layout) -> None:
        stamps = _header_stamps(batch, rows, layout)
        out["stamp"][rows] = stamps
        out["log_time"][rows] = batch.log_times[rows]
        when = stamps[0] or batch.log_times[rows[0]] / 1e9
        columns = self._columns(layout.info, {f: layout.slots[f][2] for f in self.FIELDS}, when)
        for field in self.FIELDS:
            if layout.slots[field][2]:
                out[field][rows] = slot_values(batch, rows, layout, field)[:, columns]
                if field != "position":
                    out[f"{field}_given"][rows] = True

    def fill_message(self, out: dict, row: int, message: Any, log_time: int) -> None:
        stamp = _stamp_seconds(message)
        out["stamp"][row], out["log_time"][row] = stamp, log_time
        names = tuple(message.name)
        values = {field: getattr(message, field) for field in self.FIELDS}
        columns = self._columns(names, {f: len(v) for f, v in values.items()}, stamp or log_time / 1e9)
        for field, value in values.items():
            if len(value):
                out[field][row] = np.asarray(value, dtype=np.float64)[columns]
                if field != "position":
                    out[f"{field}_given"][row] = True


class _WrenchDecoder(TemplateDecoder):
    """WrenchStamped -> sample stamp and ``wrench.force.z``."""

    def __init__(self) -> None:
        super().__init__(lambda raw: TYPESTORE.deserialize_cdr(raw, WRENCH_STAMPED))

    def build(self, raw: bytes) -> Layout | None:
        end = header_end(raw)
        force = cdr_align(end, 8)
        slots = {"sec": (4, "<i4", 1), "nanosec": (8, "<u4", 1), "value": (4 + force + 16, "<f8", 1)}
        return make_layout(raw, [(0, 4), (12, 4 + end)], slots) if 4 + force + 48 == len(raw) else None

    def empty(self, n: int) -> dict[str, np.ndarray]:
        return {"log_time": np.zeros(n, np.int64), "stamp": np.zeros(n), "value": np.zeros(n)}

    def fill_layout(self, out: dict, rows: np.ndarray, batch: RawBatch, layout: Layout) -> None:
        out["stamp"][rows] = _header_stamps(batch, rows, layout)
        out["log_time"][rows] = batch.log_times[rows]
        out["value"][rows] = slot_values(batch, rows, layout, "value")[:, 0]

    def fill_message(self, out: dict, row: int, message: Any, log_time: int) -> None:
        out["stamp"][row], out["log_time"][row] = _stamp_seconds(message), log_time
        out["value"][row] = message.wrench.force.z


class _BoolDecoder(TemplateDecoder):
    """Bool -> ``data`` (no header: the sample time is the log time)."""

    def __init__(self) -> None:
        super().__init__(lambda raw: TYPESTORE.deserialize_cdr(raw, BOOL))

    def build(self, raw: bytes) -> Layout | None:
        return make_layout(raw, [(0, 4)], {"value": (4, "u1", 1)}) if len(raw) == 5 else None

    def empty(self, n: int) -> dict[str, np.ndarray]:
        return {"log_time": np.zeros(n, np.int64), "value": np.zeros(n, bool)}

    def fill_layout(self, out: dict, rows: np.ndarray, batch: RawBatch, layout: Layout) -> None:
        out["log_time"][rows] = batch.log_times[rows]
        out["value"][rows] = slot_values(batch, rows, layout, "value")[:, 0] != 0

    def fill_message(self, out: dict, row: int, message: Any, log_time: int) -> None:
        out["log_time"][row], out["value"][row] = log_time, bool(message.data)


# --- time order and windows ------------------------------------------------------------------------------------
REORDER_S = 1.0
"""How far a bag's log order may disagree with its sample times (transport reordering): a message whose sample
time is more than this before one logged earlier is an error, whether or not the chunked reader has released the
samples before it yet: a stray stamp (a second publisher's) then gives the same error on every read of the bag,
windowed or whole, instead of a different first sample for each."""
WINDOW_MARGIN_S = 2.0
"""Read this much beyond a window: it covers the reordering, and contact truth computed on the margin gives the
window's events exactly as a whole-bag read unless the force stays inside the hysteresis band for that long."""
PROBE_S = 3.0  # log time read from the start of a bag to find a topic's first sample


def _take(columns: dict[str, np.ndarray], index: np.ndarray | slice) -> dict[str, np.ndarray]:
    return {name: values[index] for name, values in columns.items()}


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {name: np.concatenate([part[name] for part in parts]) for name in parts[-1]}


class _TimeOrder:
    """One topic's decoded batches as chunks sorted by sample time ``t`` (see the module docstring for which time),
    each released once no later message can come before it (``REORDER_S``), kept only inside [begin, end)."""

    def __init__(self, path: Path, topic: str, stamped: bool, begin: float = -np.inf, end: float = np.inf):
        self.path, self.topic, self.begin, self.end = path, topic, begin, end
        self._use_log_time = None if stamped else True
        self._pending: dict[str, np.ndarray] | None = None
        self._checked = 0  # leading rows of _pending already checked for order (sorted); the rest in log order
        self._last = -np.inf

    def push(self, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
        invalid = np.flatnonzero(np.isnan(columns.get("stamp", np.zeros(0))))  # Bool contact has no header
        if invalid.size:
            raise InputDataError(f"{self.path}: topic {self.topic}: a header.stamp with nanosec of 1e9 or more "
                                 f"(logged at {columns['log_time'][invalid[0]] / 1e9:.6f} s): not a time, which the "
                                 "node rejects too")
        pending = columns if self._pending is None else _concat([self._pending, columns])
        self._pending = pending
        if self._use_log_time is None:
            if pending["stamp"].size < 2:
                return None
            # Publishers that never set header.stamp: the log time. Two zero stamps cannot both be sample times.
            self._use_log_time = bool(pending["stamp"][0] == 0 and pending["stamp"][1] == 0)
        return self._release(int(np.searchsorted(self._pending["t"], self._pending["t"][-1] - REORDER_S,
                                                side="right")) if self._order() else 0)

    def finish(self) -> dict[str, np.ndarray] | None:
        if self._pending is None:
            return None
        if self._use_log_time is None:
            self._use_log_time = bool(np.all(self._pending["stamp"] == 0))
        self._order()
        return self._release(len(self._pending["t"]))

    def _order(self) -> bool:
        """Sample times of the pending rows, sorted; True when there is any row."""
        pending = self._pending
        assert pending is not None  # called with rows pending
        if self._use_log_time and "stamp" in pending and np.any(pending["stamp"] != 0):
            raise InputDataError(f"{self.path}: topic {self.topic}: header.stamp is zero in its first messages and "
                                 "set in later ones; stamp every message or none")
        times = pending["t"] = pending["log_time"] / 1e9 if self._use_log_time else pending["stamp"]
        checked, arrived = times[:self._checked], times[self._checked:]
        if arrived.size:
            latest = max(self._last, checked[-1]) if checked.size else self._last
            before = np.maximum.accumulate(np.concatenate([[latest], arrived[:-1]]))  # the latest logged before each
            late = np.flatnonzero(arrived < before - REORDER_S)
            if late.size:
                row = late[0]
                raise InputDataError(f"{self.path}: topic {self.topic}: a sample stamped {arrived[row]:.6f} s is "
                                     f"logged after one stamped {before[row]:.6f} s (more than {REORDER_S:g} s out "
                                     "of order in the bag: a stray stamp, or a second publisher)")
        self._pending = _take(pending, np.argsort(times, kind="stable"))
        self._checked = len(times)
        return times.size > 0

    def _release(self, count: int) -> dict[str, np.ndarray] | None:
        assert self._pending is not None  # called with rows pending
        ready, self._pending = _take(self._pending, slice(0, count)), _take(self._pending, slice(count, None))
        self._checked -= count
        times = ready["t"]
        if times.size == 0:
            return None
        if times[0] <= self._last:  # equal: an earlier time is out of order by more than REORDER_S (_order)
            raise InputDataError(f"{self.path}: topic {self.topic} has two samples stamped {times[0]:.9f} s")
        repeated = np.flatnonzero(np.diff(times) == 0)
        if repeated.size:
            raise InputDataError(f"{self.path}: topic {self.topic} has two samples stamped {times[repeated[0]]:.9f} s")
        self._last = float(times[-1])
        inside = (times >= self.begin) & (times < self.end)
        return _take(ready, inside) if inside.any() else None


_DECODERS = {WRENCH_STAMPED: _WrenchDecoder, BOOL: _BoolDecoder}


def _sorted_chunks(path: Path, reader: Reader, topics: Mapping[str, tuple[TemplateDecoder, bool, float, float]],
                   log_range: tuple[int, int] = ALL_TIMES) -> Iterator[tuple[str, dict[str, np.ndarray]]]:
    """``(topic, chunk)`` in one pass over the bag: ``topics[topic] = (decoder, stamped, begin, end)``."""
    orders = {topic: _TimeOrder(path, topic, stamped, begin, end)
              for topic, (_, stamped, begin, end) in topics.items()}
    for batch in raw_batches(path, reader, list(topics), *log_range):
        ready = orders[batch.topic].push(topics[batch.topic][0].decode(batch))
        if ready is not None:
            yield batch.topic, ready
    for topic, order in orders.items():
        if (ready := order.finish()) is not None:
            yield topic, ready


def _typed_connections(path: Path, reader: Reader, topic: str, msgtype: str) -> None:
    wrong = {connection.msgtype for connection in _topic_connections(path, reader, [topic])} - {msgtype}
    if wrong:
        raise InputDataError(f"{path}: topic {topic} has type {', '.join(sorted(wrong))}, expected {msgtype}")


def _joint_and_truth_topics(path: Path, reader: Reader, joint_topic: str, joint_names: Sequence[str],
                            wrench_topics: Sequence[str], contact_topics: Sequence[str]
                            ) -> tuple[_JointStateDecoder, dict[str, tuple[str, str]]]:
    """The checks and choices every bag read starts with: the joint topic's decoder, and side -> (topic, msgtype)
    of the truth (:func:`_truth_topics`), every topic of the type it must have."""
    check_joint_names(joint_names, f"{path}: topic {joint_topic}")
    _typed_connections(path, reader, joint_topic, JOINT_STATE)
    chosen = _truth_topics(reader, wrench_topics, contact_topics)
    for topic, msgtype in chosen.values():
        _typed_connections(path, reader, topic, msgtype)
    return _JointStateDecoder(path, joint_topic, joint_names), chosen


def _first_sample(path: Path, reader: Reader, topic: str, decoder: TemplateDecoder, stamped: bool
                  ) -> tuple[float, float]:
    """The first sample time of ``topic`` and its log time minus sample time (s), from the start of the bag only
    (its first ``PROBE_S`` of log time, the whole bag if the topic starts later)."""
    begin = reader.start_time if reader.message_count else 0
    for log_range in ((begin, begin + seconds_to_ns(PROBE_S)), ALL_TIMES):
        for _, chunk in _sorted_chunks(path, reader, {topic: (decoder, stamped, -np.inf, np.inf)}, log_range):
            return float(chunk["t"][0]), float(np.median(chunk["log_time"] / 1e9 - chunk["t"]))
    raise InputDataError(f"{path}: topic {topic} has no messages")


class _JointCollector:
    """Joint chunks -> JointSeries, with the checks a whole topic needs (finite values, velocity/effort in all
    messages or in none)."""

    def __init__(self, path: Path, topic: str, joint_names: Sequence[str]) -> None:
        self.path, self.topic, self.joint_names = path, topic, tuple(joint_names)
        self.count = 0
        self.given = {"velocity": 0, "effort": 0}

    def series(self, chunk: dict[str, np.ndarray]) -> JointSeries:
        stamps = chunk["t"]
        self.count += stamps.size
        # a velocity of NaN for every joint is none: ros2_control's joint_state_broadcaster sends that for joints
        # without a velocity interface (position-only joints), and the model then estimates its own
        unset = chunk["velocity_given"] & np.isnan(chunk["velocity"]).all(axis=1)
        chunk["velocity_given"] &= ~unset
        chunk["velocity"][unset] = 0.0
        for field in self.given:
            self.given[field] += int(chunk[f"{field}_given"].sum())
        for field in ("position", "velocity"):
            values = chunk[field]
            if not np.isfinite(values).all():
                row, column = np.argwhere(~np.isfinite(values))[0]
                raise InputDataError(f"{self.path}: topic {self.topic}: {field} of {self.joint_names[column]} is "
                                     f"{values[row, column]} at t={stamps[row]:.6f} s (must be a finite number)")
        check_magnitude(f"{self.path}: topic {self.topic}", stamps, chunk["position"], self.joint_names)
        check_magnitude(f"{self.path}: topic {self.topic}", stamps, chunk["velocity"], self.joint_names, "velocity")
        return JointSeries(stamps, self.joint_names, chunk["position"],
                           chunk["velocity"] if chunk["velocity_given"].any() else None,
                           chunk["effort"] if chunk["effort_given"].any() else None)

    def check_complete(self) -> None:
        if self.count == 0:
            raise InputDataError(f"{self.path}: topic {self.topic} has no messages")
        for field, given in self.given.items():
            if 0 < given < self.count:
                raise InputDataError(f"{self.path}: topic {self.topic}: {field} is empty in {self.count - given} of "
                                     f"{self.count} messages; give it in all of them or in none")


def _join(parts: list[JointSeries], names: tuple[str, ...]) -> JointSeries:
    def optional(field: str) -> np.ndarray | None:
        values = [getattr(part, field) for part in parts]
        return None if any(value is None for value in values) else np.concatenate(values)

    return JointSeries(np.concatenate([part.stamps for part in parts]), names,
                       np.concatenate([part.positions for part in parts]), optional("velocities"),
                       optional("efforts"))


def _truth_topics(reader: Reader, wrench_topics: Sequence[str], contact_topics: Sequence[str]
                  ) -> dict[str, tuple[str, str]]:
    """side -> (topic, msgtype) of its truth: the wrench topic where the bag has it, else the Bool contact topic."""
    available = {connection.topic for connection in reader.connections}
    chosen = {}
    for side, wrench_topic, contact_topic in zip(SIDES, wrench_topics, contact_topics, strict=True):
        if wrench_topic in available:
            chosen[side] = (wrench_topic, WRENCH_STAMPED)
        elif contact_topic in available:
            chosen[side] = (contact_topic, BOOL)
    return chosen


def _truth(path: Path, chosen: Mapping[str, tuple[str, str]], signals: Mapping[str, list[dict[str, np.ndarray]]],
           force_threshold: float, hysteresis: float, min_duration: float) -> ContactTruth | None:
    sides = []
    for side, (topic, msgtype) in chosen.items():
        if not signals[side]:
            raise InputDataError(f"{path}: topic {topic} has no messages")
        samples = _concat(signals[side])
        signals[side].clear()  # one side's chunks and its joined copy at a time
        stamps, values = samples["t"], samples["value"]
        force = None
        if msgtype == WRENCH_STAMPED:  # the force times the edges between samples, then it is let go
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:  # as a CSV's force column: a NaN force would only look like no contact
                raise InputDataError(f"{path}: topic {topic}: force {values[bad[0]]} at t={stamps[bad[0]]:.6f} s is "
                                     "not a finite number")
            force, values = {side: values}, contact_from_force(stamps, values, force_threshold, hysteresis, 0.0)
        sides.append(truth_from_contact({side: (stamps, values)}, min_duration, force, force_threshold))
    if not sides:
        return None
    return ContactTruth({side: signal for truth in sides for side, signal in truth.contact.items()},
                        {name: times for truth in sides for name, times in truth.events.items()})


class BagRecordingStream:
    """A bag's joint samples in chunks (``JointSeries`` in time order, up to ``end`` s after the first sample), in
    bounded memory; after the iteration ``truth`` holds the contact truth of the samples read (the truth signals
    are kept as arrays, a few bytes per sample, and turned into events at the end)."""

    def __init__(self, path: str | Path, *, end: float | None = None, joint_topic: str = JOINT_TOPIC,
                 joint_names: Sequence[str] = JOINT_NAMES, wrench_topics: Sequence[str] = WRENCH_TOPICS,
                 contact_topics: Sequence[str] = CONTACT_TOPICS, force_threshold: float = FORCE_THRESHOLD_N,
                 hysteresis: float = HYSTERESIS_N, min_duration: float = MIN_DURATION_S) -> None:
        self.path, self.source = Path(path), str(path)
        self.end, self.joint_topic, self.joint_names = end, joint_topic, tuple(joint_names)
        self.wrench_topics, self.contact_topics = tuple(wrench_topics), tuple(contact_topics)
        self.truth_options = (force_threshold, hysteresis, min_duration)
        self.truth: ContactTruth | None = None

    def __iter__(self) -> Iterator[JointSeries]:
        path = self.path
        with _open(path) as reader:
            joints, chosen = _joint_and_truth_topics(path, reader, self.joint_topic, self.joint_names,
                                                     self.wrench_topics, self.contact_topics)
            log_range, stop = ALL_TIMES, np.inf
            if self.end is not None:
                first, offset = _first_sample(path, reader, self.joint_topic, joints, True)
                stop = first + self.end
                log_range = (0, max(0, seconds_to_ns(stop + offset + WINDOW_MARGIN_S)))
            topics: dict[str, tuple[TemplateDecoder, bool, float, float]] = {
                self.joint_topic: (joints, True, -np.inf, stop)}
            for topic, msgtype in chosen.values():
                topics[topic] = (_DECODERS[msgtype](), msgtype != BOOL, -np.inf, stop + WINDOW_MARGIN_S)
            collector = _JointCollector(path, self.joint_topic, self.joint_names)
            signals: dict[str, list] = {side: [] for side in chosen}
            side_of = {topic: side for side, (topic, _) in chosen.items()}
            for topic, chunk in _sorted_chunks(path, reader, topics, log_range):
                if topic == self.joint_topic:
                    yield collector.series(chunk)
                else:
                    signals[side_of[topic]].append({"t": chunk["t"], "value": chunk["value"]})
            collector.check_complete()
            self.truth = _truth(path, chosen, signals, *self.truth_options)


def read_recording(path: str | Path, *, joint_topic: str = JOINT_TOPIC, joint_names: Sequence[str] = JOINT_NAMES,
                   wrench_topics: Sequence[str] = WRENCH_TOPICS, contact_topics: Sequence[str] = CONTACT_TOPICS,
                   force_threshold: float = FORCE_THRESHOLD_N, hysteresis: float = HYSTERESIS_N,
                   min_duration: float = MIN_DURATION_S, start: float = 0.0,
                   duration: float | None = None) -> Recording:
    """A bag (folder, bare ``.mcap`` or ``.db3``) as a :class:`Recording`, joints in ``joint_names`` order.

    JointState name order is free and extra joints are ignored; topics are ``(left, right)`` pairs. Contact
    truth per side: the wrench topic thresholded (see :mod:`ncd_ros.data.truth`) if the bag has it, else the Bool
    contact topic, else none; ``truth`` is None when neither side has either.

    ``start`` / ``duration`` (s, relative to the first joint sample) read only that window, through the bag's
    index: the result equals ``read_recording(path).window(start, duration)`` (truth computed on the window plus
    ``WINDOW_MARGIN_S``).
    """
    path = Path(path)
    windowed = start != 0.0 or duration is not None
    with _open(path) as reader:
        joints, chosen = _joint_and_truth_topics(path, reader, joint_topic, joint_names, wrench_topics,
                                                 contact_topics)
        begin, end, log_range = -np.inf, np.inf, ALL_TIMES
        decoders: dict[str, tuple[TemplateDecoder, bool, float, float]] = {}
        if windowed:
            first, offset = _first_sample(path, reader, joint_topic, joints, True)
            begin = first + start
            end = np.inf if duration is None else begin + duration
            offsets = [offset]
            for topic, msgtype in chosen.values():
                decoder, stamped = _DECODERS[msgtype](), msgtype != BOOL
                offsets.append(_first_sample(path, reader, topic, decoder, stamped)[1])
                decoders[topic] = (decoder, stamped, begin - WINDOW_MARGIN_S, end + WINDOW_MARGIN_S)
            low = max(0, seconds_to_ns(begin + min(offsets) - WINDOW_MARGIN_S))
            high = ALL_TIMES[1] if end == np.inf else seconds_to_ns(end + max(offsets) + WINDOW_MARGIN_S)
            log_range = (low, min(high, ALL_TIMES[1]))
        else:
            decoders = {topic: (_DECODERS[msgtype](), msgtype != BOOL, -np.inf, np.inf)
                        for topic, msgtype in chosen.values()}
        decoders[joint_topic] = (joints, True, begin, end)
        collector = _JointCollector(path, joint_topic, joint_names)
        parts: list[JointSeries] = []
        signals: dict[str, list] = {side: [] for side in chosen}
        side_of = {topic: side for side, (topic, _) in chosen.items()}
        for topic, chunk in _sorted_chunks(path, reader, decoders, log_range):
            if topic == joint_topic:
                parts.append(collector.series(chunk))
            else:
                signals[side_of[topic]].append({"t": chunk["t"], "value": chunk["value"]})
        if windowed and not parts:
            return Recording(JointSeries(np.zeros(0), tuple(joint_names), np.zeros((0, len(joint_names)))),
                             None, str(path))
        collector.check_complete()
        truth = _truth(path, chosen, signals, force_threshold, hysteresis, min_duration)
    if windowed and truth is not None:
        truth = truth.between(begin, end)
    return Recording(_join(parts, tuple(joint_names)), truth, str(path))


def bag_summary(path: str | Path) -> dict:
    """What a bag holds, from its metadata and index only (no message is read where the bag has an index):
    storage, duration, log-time range, messages per topic and how window reads seek in it."""
    path = Path(path)
    with _open(path) as reader:
        storage, files, _ = storage_files(path)
        counts = [reader.message_count, *(connection.msgcount for connection in reader.connections)]
        start, end = (reader.start_time, reader.end_time) if reader.message_count else (0, 0)
        if min(counts) < 0 or end < start:  # shown as read, these would be figures no bag has
            raise InputDataError(f"{path}: metadata.yaml is damaged (message counts {counts[0]}, "
                                 f"{', '.join(map(str, counts[1:])) or 'no topics'}; log time {start / 1e9:.3f} .. "
                                 f"{end / 1e9:.3f} s); `ros2 bag reindex` rebuilds it")
        try:
            seek = index_used(path, reader)
        except sqlite3.DatabaseError as error:
            raise InputDataError(f"{path}: damaged bag ({type(error).__name__}: {error})") from None
        return {
            "bag": str(path), "storage": storage, "files": [file.name for file in files],
            "duration_s": (end - start) / 1e9, "start_s": start / 1e9, "end_s": end / 1e9,
            "messages": reader.message_count, "window_reads": seek or "sequential (no index)",
            "topics": [{"topic": c.topic, "type": c.msgtype, "messages": c.msgcount}
                       for c in sorted(reader.connections, key=lambda c: c.topic)],
        }


def load_recording(path: str | Path, *, start: float = 0.0, duration: float | None = None, **options) -> Recording:
    """A recording from a canonical CSV (``*.csv``) or a bag (anything else), or its window [start, start +
    duration) s relative to the first sample (a bag reads only that window); ``options`` go to
    :func:`read_recording` for bags; for a CSV only the contact-truth options apply.
    """
    path = Path(path)
    if path.suffix.lower() == ".csv":
        truth_options = {key: options[key] for key in ("force_threshold", "hysteresis", "min_duration")
                         if key in options}
        recording = read_walking_csv(path, **truth_options)
        return recording if start == 0.0 and duration is None else recording.window(start, duration)
    return read_recording(path, start=start, duration=duration, **options)


def load_joint_recording(path: str | Path, joint_names: Sequence[str] | None = None, joint_topic: str = JOINT_TOPIC,
                         start: float = 0.0, duration: float | None = None,
                         names_from: str = "--joint-names") -> Recording:
    """:func:`load_recording` with its joints ``joint_names`` (given by ``names_from``, for the error; default the
    canonical names), in that order, refused if its angles or times cannot be radians and seconds: what every
    command that feeds a recording to a model reads (``ncd train``, ``evaluate``, ``bench-node``)."""
    check_joint_names(joint_names or [], names_from)  # before the recording is read
    if Path(path).suffix.lower() == ".csv":
        recording = load_recording(path, start=start, duration=duration)
        if joint_names:
            recording = Recording(recording.joints.select(joint_names, str(path)), recording.truth, recording.source)
    else:
        recording = load_recording(path, start=start, duration=duration,
                                   joint_names=tuple(joint_names or JOINT_NAMES), joint_topic=joint_topic)
    check_units(recording.joints, str(path))
    return recording
