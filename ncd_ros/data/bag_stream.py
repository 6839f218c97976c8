"""Windowed, chunked reading of rosbag2 storage: the raw CDR of some topics in a log-time range, read through the
storage's index, decoded into numpy columns without building one object per message.

* MCAP: the summary's chunk index (``mcap_scan.read_summary``) names the chunks that overlap the range; only those
  are read and their records are walked directly (measured 2.5-4x faster than ``mcap``'s own message iterator, and
  rosbags builds per-message objects we do not need).
* sqlite3: one query on ``messages.timestamp`` (rosbag2 indexes it), each row's SQLite types checked.
* An MCAP file without a usable chunk index (none, or chunks that overlap in time) is read from its start
  (``mcap_scan``), every chunk unpacked within the same bounds.
* A split bag is read file after file; a message-compressed bag (``ros2 bag record --compression-mode message``)
  has each message unpacked here no further than ``MAX_MESSAGE_BYTES`` (rosbags unpacks a message whole: a 582 kB
  bag holding one zstd message of zeros asked for 16 GB).
* A file-compressed bag is unpacked whole into the temporary folder first (``bag_io``, within the free space),
  then read as any other bag, chunks and messages within the same bounds.
  A sequential read (an MCAP without index) says so once per file (a :class:`SequentialReadWarning`); so does a
  sqlite3 file without the timestamp index.

Messages of one layout (the same names, frame id and array lengths: nearly every message of a topic) are decoded by
a template - the byte offsets of their fields, checked once against rosbags' own deserialiser - in one vectorised
step per chunk; any other message goes through rosbags.
"""

from __future__ import annotations

import sqlite3
import struct
import warnings
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path, PurePath
from typing import Any

import numpy as np
import yaml

from ncd_ros.data.mcap_scan import DAMAGE, MESSAGE, MESSAGE_HEAD, RECORD, chunk_data, read_summary, unpack_zstd
from ncd_ros.data.mcap_scan import messages as mcap_messages
from ncd_ros.errors import InputDataError

ALL_TIMES = (0, 2**63 - 1)
# A batch of messages gathered one by one (sqlite3 rows, unpacked or sequentially read messages) is handed over at
# FALLBACK_BATCH messages or MAX_BATCH_BYTES bytes, whichever comes first: unpacked messages can be far larger than
# the bag that holds them.
FALLBACK_BATCH = 20_000
MAX_BATCH_BYTES = 2**27
MAX_LAYOUTS = 8  # distinct layouts tried per batch before the rest go through rosbags
MAX_MESSAGE_BYTES = 2**28  # what one message of a message-compressed bag may unpack to: above any camera image


class SequentialReadWarning(UserWarning):
    """A bag that cannot be read by its index: every read goes through the file from the start."""


@dataclass(frozen=True, eq=False)
class RawBatch:
    """Messages of one topic, in log-time order: message i is ``data[offsets[i] : offsets[i] + lengths[i]]``."""

    topic: str
    log_times: np.ndarray  # int64 ns
    data: np.ndarray  # uint8
    offsets: np.ndarray  # int64
    lengths: np.ndarray  # int64
    places: np.ndarray  # int64: each message's place in the bag's storage order, for order at equal log times

    def __len__(self) -> int:
        return int(self.log_times.size)

    def raw(self, index: int) -> bytes:
        return self.data[self.offsets[index]: self.offsets[index] + self.lengths[index]].tobytes()


def _batch(topic: str, log_times: list[int], messages: list[bytes], places: list[int]) -> RawBatch:
    lengths = np.fromiter(map(len, messages), np.int64, len(messages))
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    times, order = np.array(log_times, dtype=np.int64), np.array(places, dtype=np.int64)
    sort = np.argsort(times, kind="stable")  # storage order need not be log-time order
    return RawBatch(topic, times[sort], np.frombuffer(b"".join(messages), np.uint8), offsets[sort], lengths[sort],
                    order[sort])


class _Places:
    """Consecutive numbers handed out in storage order: a message's place (``RawBatch.places``)."""

    def __init__(self) -> None:
        self._next = 0

    def take(self, count: int = 1) -> int:
        """The first of ``count`` places."""
        first, self._next = self._next, self._next + count
        return first


class _Gathered:
    """Messages gathered per topic, handed over as RawBatches once FALLBACK_BATCH messages or MAX_BATCH_BYTES
    are held."""

    def __init__(self) -> None:
        self._pending: dict[str, tuple[list[int], list[bytes], list[int]]] = {}
        self._count = self._bytes = 0

    def add(self, topic: str, log_time: int, message: bytes, place: int) -> list[RawBatch]:
        """Gather one message; the batches to hand over now (none until the bound is reached)."""
        times, messages, places = self._pending.setdefault(topic, ([], [], []))
        times.append(log_time)
        messages.append(message)
        places.append(place)
        self._count += 1
        self._bytes += len(message)
        return self.take() if self._count >= FALLBACK_BATCH or self._bytes >= MAX_BATCH_BYTES else []

    def take(self) -> list[RawBatch]:
        batches = [_batch(topic, *lists) for topic, lists in self._pending.items()]
        self._pending, self._count, self._bytes = {}, 0, 0
        return batches


def unpack_message(data: bytes, where: str) -> bytes:
    """One message of a message-compressed bag, unpacked as rosbags would (every zstd frame in turn) but no further
    than MAX_MESSAGE_BYTES; damaged or oversized data is a struct.error, as a damaged record is (a damaged bag)."""
    return unpack_zstd(data, MAX_MESSAGE_BYTES, where, "a message may")


# libyaml's loader where PyYAML has it: metadata.yaml is read some ten times in a bag read, 3.7 ms each with the pure
# Python loader, 0.36 ms with it (together 40 % of a 20 s window of a 5-minute bag); it caps nesting at 1000 levels
_METADATA_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def read_metadata(path: Path) -> dict:
    """The bag folder's metadata.yaml, parsed."""
    return yaml.load((path / "metadata.yaml").read_text(), Loader=_METADATA_LOADER)


def text_field(info: dict, key: str) -> str:
    """A text field of metadata.yaml's ``rosbag2_bagfile_information`` ("" when absent); anything else is a TypeError
    (``str`` of nested YAML aliases would spell them out, exponentially)."""
    value = info.get(key) or ""
    if not isinstance(value, str):
        raise TypeError(f"{key} is no text")
    return value


def storage_files(path: Path) -> tuple[str, list[Path], str]:
    """Storage id, storage files and how rosbag2 compressed them ("none", "file" or "message"), from metadata.yaml
    or a bare file's suffix."""
    if path.is_dir():
        return folder_storage(path, read_metadata(path)["rosbag2_bagfile_information"])
    return ("sqlite3" if path.suffix == ".db3" else "mcap"), [path], "none"


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_metadata_types(info: object) -> None:
    """TypeError naming the first field of ``rosbag2_bagfile_information`` that rosbags or this package reads and
    that has the wrong type (a count that is null, a topic name that is a number, ``files`` that is text): read as
    they are, each ended a command in a traceback somewhere inside the reader or the summary."""
    if not isinstance(info, dict):
        raise TypeError("rosbag2_bagfile_information is no mapping")
    for key, inner in (("duration", "nanoseconds"), ("starting_time", "nanoseconds_since_epoch")):
        if not isinstance(info.get(key), dict) or not _is_count(info[key].get(inner)):
            raise TypeError(f"{key}.{inner} is no whole number")
    if not _is_count(info.get("message_count")):
        raise TypeError("message_count is no whole number")
    topics = info.get("topics_with_message_count")
    if not isinstance(topics, list):
        raise TypeError("topics_with_message_count is no list")
    for number, topic in enumerate(topics):
        metadata = topic.get("topic_metadata") if isinstance(topic, dict) else None
        if not isinstance(metadata, dict) or not _is_count(topic.get("message_count")):
            raise TypeError(f"topic {number}: no topic_metadata mapping with a whole message_count")
        for key in ("name", "type", "serialization_format"):
            if not isinstance(metadata.get(key), str):
                raise TypeError(f"topic {number}: {key} is no text")
    files = info.get("files", [])
    if not isinstance(files, list) or not all(isinstance(entry, dict) for entry in files):
        raise TypeError("files is no list of mappings")


def folder_storage(path: Path, info: dict) -> tuple[str, list[Path], str]:
    """:func:`storage_files` of the bag folder ``path`` from its parsed ``rosbag2_bagfile_information``, its fields'
    types checked first (``check_metadata_types``)."""
    check_metadata_types(info)
    names = info["relative_file_paths"]
    if not isinstance(names, list) or not all(isinstance(name, str) for name in names):
        raise TypeError("relative_file_paths is no list of file names")
    files = [path / PurePath(name).name for name in names]
    return text_field(info, "storage_identifier"), files, (text_field(info, "compression_mode") or "none").lower()


_SAID: set[Path] = set()  # the files a sequential read was already reported for, in this process


def _say_sequential(path: Path, why: str) -> None:
    if path.resolve() in _SAID:
        return
    _SAID.add(path.resolve())
    warnings.warn(f"{path}: {why}: reading it sequentially (slow for long recordings)", SequentialReadWarning,
                  stacklevel=4)


def raw_batches(path: Path, reader: Any, topics: Collection[str], start_ns: int = ALL_TIMES[0],
                stop_ns: int = ALL_TIMES[1]) -> Iterator[RawBatch]:
    """Batches of the messages of ``topics`` with log time in [start_ns, stop_ns), per topic in log order.

    The storage files are read in turn (rosbag2 splits a recording in time), each through its index where it has
    one, an MCAP file without a usable one from its start (``mcap_scan``); a message-compressed bag's messages are
    unpacked here (``unpack_message``). ``reader`` is the open rosbags Reader of ``path``, of a file-compressed
    bag's unpacked copy.
    """
    storage, files, compression = _storage(path, reader)
    places = _Places()
    unpack = unpack_message if compression == "message" else None
    for place, file in enumerate(files):
        if storage == "sqlite3":
            yield from _sqlite_batches(path, file, topics, start_ns, stop_ns, unpack, places)
            continue
        channels, chunks = _mcap_plan(file, topics)
        if channels is not None and chunks is not None:
            yield from _mcap_batches(file, channels, chunks, start_ns, stop_ns, unpack, places)
        else:
            named = storage_files(path)[1][place]  # of a file-compressed bag, not its temporary copy's name
            _say_sequential(named, "no usable MCAP chunk index (none, or chunks that overlap in time)")
            yield from _mcap_sequential_batches(file, topics, start_ns, stop_ns, unpack, places, channels)


def _storage(path: Path, reader: Any) -> tuple[str, list[Path], str]:
    """:func:`storage_files` of ``path``; of a file-compressed bag, those of the plain copy its rosbags ``reader``
    is open on (``bag_io`` unpacks it)."""
    storage, files, compression = storage_files(path)
    return storage_files(Path(reader.path)) if compression == "file" else (storage, files, compression)


def index_used(path: Path, reader: Any) -> str | None:
    """How :func:`raw_batches` seeks in ``path`` (open in rosbags' ``reader``): "MCAP chunk index", "sqlite3
    timestamp index", or None when it reads sequentially."""
    storage, files, _ = _storage(path, reader)
    if storage == "mcap":
        return "MCAP chunk index" if all(_mcap_plan(file, ())[1] is not None for file in files) else None
    if storage == "sqlite3":
        for file in files:
            connection = _read_only(file)
            try:
                if not _sqlite_indexed(connection):
                    return None
            finally:
                connection.close()
        return "sqlite3 timestamp index"
    return None


def _read_only(file: Path) -> sqlite3.Connection:
    return sqlite3.connect(f"{file.resolve().as_uri()}?mode=ro", uri=True)


def _sqlite_indexed(connection: sqlite3.Connection) -> bool:
    return connection.execute("SELECT 1 FROM sqlite_master WHERE type = 'index' AND tbl_name = 'messages' "
                              "AND sql LIKE '%timestamp%'").fetchone() is not None


# --- MCAP ------------------------------------------------------------------------------------------------------
_MESSAGE_BODY_HEAD = MESSAGE_HEAD.size + 8  # a message record's fields before its data (publish time last)
_MESSAGE_DATA = RECORD.size + _MESSAGE_BODY_HEAD  # where its data starts, from the record's start


def _mcap_plan(file: Path, topics: Collection[str]) -> tuple[dict[int, str] | None, list | None]:
    """The wanted channels from the file's summary (None without one, or when its statistics count other channels
    than it lists) and its chunk index in time order (None when it has none usable: none, or chunks that overlap
    in time, which would need a merge by time)."""
    with file.open("rb") as handle:
        try:
            summary = read_summary(handle, file.stat().st_size)
        except DAMAGE:
            return None, None
    statistics = summary.statistics if summary is not None else None
    if summary is None or not summary.channels or statistics is None \
            or statistics.channel_count != len(summary.channels):
        return None, None  # channels learnt as they come: a summary that may miss one cannot tell what to skip
    channels = {cid: channel.topic for cid, channel in summary.channels.items() if channel.topic in topics}
    chunks = sorted(summary.chunk_indexes, key=lambda chunk: (chunk.message_start_time, chunk.chunk_start_offset))
    if not chunks or any(later.message_start_time < earlier.message_end_time for earlier, later in pairwise(chunks)):
        return channels, None
    return channels, chunks


def _mcap_batches(file: Path, channels: dict[int, str], chunks: list, start_ns: int, stop_ns: int,
                  unpack: Callable[[bytes, str], bytes] | None, places: _Places) -> Iterator[RawBatch]:
    """The wanted messages of the chunks in the range, per chunk and channel; ``unpack`` each message, if given."""
    gathered = _Gathered()
    with file.open("rb") as handle:
        for chunk in chunks:
            if chunk.message_end_time < start_ns or chunk.message_start_time >= stop_ns:
                continue
            if not any(cid in chunk.message_index_offsets for cid in channels) and chunk.message_index_offsets:
                continue
            handle.seek(chunk.chunk_start_offset + RECORD.size)
            data = chunk_data(handle.read(chunk.chunk_length - RECORD.size), chunk.chunk_start_offset,
                              chunk.uncompressed_size)
            found: dict[int, tuple[list, list, list]] = {cid: ([], [], []) for cid in channels}
            position, end = 0, len(data)
            unpack_record, unpack_head = RECORD.unpack_from, MESSAGE_HEAD.unpack_from
            while position < end:
                opcode, length = unpack_record(data, position)
                if opcode == MESSAGE:
                    cid, _, log_time = unpack_head(data, position + 9)  # 9: RECORD.size, inlined in the hot loop
                    lists = found.get(cid)
                    if lists is not None and start_ns <= log_time < stop_ns:
                        lists[0].append(log_time)
                        lists[1].append(position + _MESSAGE_DATA)
                        lists[2].append(length - _MESSAGE_BODY_HEAD)
                position += 9 + length
            if position != end:
                raise struct.error(f"chunk at byte {chunk.chunk_start_offset}: a record runs past its end")
            # a message's place: the chunk's first place plus its byte offset there (unique, in record order)
            buffer, first = np.frombuffer(data, np.uint8), places.take(end)
            for cid, (log_times, offsets, lengths) in found.items():
                if not log_times:
                    continue
                times = np.array(log_times, dtype=np.int64)
                sort = np.argsort(times, kind="stable")
                starts = np.array(offsets, dtype=np.int64)[sort]
                if unpack is None:
                    yield RawBatch(channels[cid], times[sort], buffer, starts, np.array(lengths, dtype=np.int64)[sort],
                                   first + starts)
                    continue
                for row in sort.tolist():
                    message = unpack(data[offsets[row]: offsets[row] + lengths[row]],
                                     f"the message logged at {log_times[row] / 1e9:.6f} s on {channels[cid]} (chunk "
                                     f"at byte {chunk.chunk_start_offset})")
                    yield from gathered.add(channels[cid], log_times[row], message, first + offsets[row])
                yield from gathered.take()


def _mcap_sequential_batches(file: Path, topics: Collection[str], start_ns: int, stop_ns: int,
                             unpack: Callable[[bytes, str], bytes] | None, places: _Places,
                             channels: dict[int, str] | None) -> Iterator[RawBatch]:
    """The messages of ``topics`` in the range, read from the start of the file (``mcap_scan.messages``; with the
    summary's ``channels``, the chunks outside the range are skipped)."""
    gathered = _Gathered()
    with file.open("rb") as handle:
        for topic, log_time, message in mcap_messages(handle, file.stat().st_size, topics, start_ns, stop_ns,
                                                      channels):
            if unpack is not None:
                message = unpack(message, f"the message logged at {log_time / 1e9:.6f} s on {topic}")
            yield from gathered.add(topic, log_time, message, places.take())
    yield from gathered.take()


# --- sqlite3 ---------------------------------------------------------------------------------------------------
def _sqlite_batches(path: Path, file: Path, topics: Collection[str], start_ns: int, stop_ns: int,
                    unpack: Callable[[bytes, str], bytes] | None, places: _Places) -> Iterator[RawBatch]:
    """A time-range query; each row must hold an integer timestamp and a blob (another SQLite type is an error),
    ``unpack``ed if given."""
    connection = _read_only(file)
    try:
        if not _sqlite_indexed(connection):
            _say_sequential(path, "no timestamp index in the sqlite3 file")
        names = sorted(topics)
        query = ("SELECT messages.id, topics.name, messages.timestamp, messages.data FROM messages JOIN topics "
                 f"ON messages.topic_id = topics.id WHERE topics.name IN ({', '.join('?' * len(names))})")
        arguments: list = list(names)
        if (start_ns, stop_ns) != ALL_TIMES:
            query += " AND messages.timestamp >= ? AND messages.timestamp < ?"
            arguments += [start_ns, stop_ns]
        cursor = connection.execute(query + " ORDER BY messages.timestamp, messages.id", arguments)
        gathered = _Gathered()
        while rows := cursor.fetchmany(FALLBACK_BATCH):
            for row_id, topic, stamp, data in rows:
                if type(stamp) is not int or type(data) is not bytes:
                    raise InputDataError(
                        f"{path}: damaged bag (messages row {row_id} of topic {topic}: timestamp is "
                        f"{_sqlite_type(stamp)} and data {_sqlite_type(data)}; rosbag2 stores an integer and a blob)")
                if unpack is not None:
                    data = unpack(data, f"messages row {row_id} of {file.name}")
                yield from gathered.add(topic, stamp, data, places.take())
        yield from gathered.take()
    finally:
        connection.close()


def _sqlite_type(value: object) -> str:
    return {int: "integer", float: "real", str: "text", bytes: "blob", type(None): "null"}.get(type(value), "unknown")


# --- decoding by templates -------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Layout:
    """Where the fields of messages of one layout are: every message of ``length`` bytes whose bytes at ``key``
    equal ``key_bytes`` (encapsulation, frame id, names, array lengths) has ``slots[name] = (offset, dtype,
    count)``; ``info`` is what the decoder needs besides (e.g. the joint names)."""

    length: int
    key: np.ndarray
    key_bytes: np.ndarray
    slots: dict[str, tuple[int, str, int]]
    info: Any = None


def make_layout(raw: bytes, key_ranges: list[tuple[int, int]], slots: dict[str, tuple[int, str, int]],
                info: Any = None) -> Layout:
    key = np.concatenate([np.arange(begin, end, dtype=np.int64) for begin, end in key_ranges])
    return Layout(len(raw), key, np.frombuffer(raw, np.uint8)[key], slots, info)


def layout_rows(batch: RawBatch, candidates: np.ndarray, layout: Layout) -> np.ndarray:
    """The candidates (message indices) that have ``layout``: same length and key bytes."""
    same_length = candidates[batch.lengths[candidates] == layout.length]
    if same_length.size == 0:
        return same_length
    key_bytes = batch.data[batch.offsets[same_length, None] + layout.key[None, :]]
    return same_length[(key_bytes == layout.key_bytes).all(axis=1)]


def slot_values(batch: RawBatch, rows: np.ndarray, layout: Layout, name: str) -> np.ndarray:
    """Field ``name`` of messages ``rows`` as an array (len(rows), count)."""
    offset, dtype, count = layout.slots[name]
    width = np.dtype(dtype).itemsize * count
    raw = batch.data[batch.offsets[rows, None] + (offset + np.arange(width))[None, :]]
    return raw.view(dtype).reshape(len(rows), count)


def cdr_u32(raw: bytes, body_offset: int) -> int:
    """A little-endian uint32 at ``body_offset`` after the 4-byte CDR encapsulation header."""
    return struct.unpack_from("<I", raw, 4 + body_offset)[0]


def cdr_align(body_offset: int, size: int) -> int:
    return body_offset + (-body_offset) % size


def header_end(raw: bytes) -> int:
    """Body offset just past a ``std_msgs/Header`` at the start of a little-endian CDR message (stamp, frame id)."""
    return 12 + cdr_u32(raw, 8)


class TemplateDecoder:
    """Decodes raw batches of one message type into arrays: by layout templates where it can, else by
    ``deserialize`` message by message. Subclasses say how to find a layout and fill the arrays."""

    def __init__(self, deserialize) -> None:
        self._deserialize = deserialize
        self._layouts: list[Layout] = []

    def build(self, raw: bytes) -> Layout | None:
        """The layout of ``raw`` if it is little-endian CDR whose fields are where the template says."""
        raise NotImplementedError

    def empty(self, n: int) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def fill_layout(self, out: dict, rows: np.ndarray, batch: RawBatch, layout: Layout) -> None:
        raise NotImplementedError

    def fill_message(self, out: dict, row: int, message: Any, log_time: int) -> None:
        raise NotImplementedError

    def decode(self, batch: RawBatch) -> dict[str, np.ndarray]:
        out = self.empty(len(batch))
        remaining = np.arange(len(batch))
        for layout in self._layouts:
            remaining = self._take(out, batch, remaining, layout)
        attempts = 0
        while remaining.size and attempts < MAX_LAYOUTS:
            attempts += 1
            first = int(remaining[0])
            found = self.layout_of(batch.raw(first))
            if found is None:
                self.fill_message(out, first, self._deserialize(batch.raw(first)), int(batch.log_times[first]))
                remaining = remaining[1:]
                continue
            self._layouts = [found, *self._layouts[: MAX_LAYOUTS - 1]]
            remaining = self._take(out, batch, remaining, found)
        for row in remaining.tolist():
            self.fill_message(out, row, self._deserialize(batch.raw(row)), int(batch.log_times[row]))
        return out

    def _take(self, out: dict, batch: RawBatch, remaining: np.ndarray, layout: Layout) -> np.ndarray:
        rows = layout_rows(batch, remaining, layout)
        if rows.size:
            self.fill_layout(out, rows, batch, layout)
            remaining = np.setdiff1d(remaining, rows, assume_unique=True)
        return remaining

    def layout_of(self, raw: bytes) -> Layout | None:
        """``build``, kept only if decoding ``raw`` by it gives what rosbags gives."""
        if raw[:2] != b"\x00\x01":  # CDR little-endian
            return None
        try:
            layout = self.build(raw)
        except (struct.error, UnicodeDecodeError, IndexError):
            return None
        if layout is None or layout.length != len(raw):
            return None
        single = _batch("", [0], [raw], [0])
        by_layout, by_rosbags = self.empty(1), self.empty(1)
        self.fill_layout(by_layout, np.zeros(1, np.int64), single, layout)
        self.fill_message(by_rosbags, 0, self._deserialize(raw), 0)
        same = all(np.array_equal(by_layout[name], by_rosbags[name], equal_nan=True) for name in by_layout
                   if name != "log_time")
        return layout if same else None
