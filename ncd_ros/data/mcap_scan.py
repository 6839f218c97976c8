"""MCAP files record by record, every compressed chunk unpacked within bounds.

The chunk index reader (``bag_stream``) unpacks the chunks its index names with :func:`chunk_data`; files the index
cannot serve (none, or chunks that overlap in time) are read from the start by :func:`messages`, in log-time order;
a file whose writer stopped early is walked by ``mcap_recovery`` through :func:`top_records`, which also gives the
whole records of a chunk cut short. Only the records these need are read (header, schema, channel, message, chunk,
footer); the rest are skipped by their length.
"""

from __future__ import annotations

import heapq
import io
import struct
import zlib
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel, ChunkIndex, Statistics
from rosbags.rosbag2.reader import zstd as rosbags_zstd  # the zstd module rosbags unpacks with (by Python version)

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
CHUNK_INDEX, STATISTICS, SUMMARY_OFFSET = 0x08, 0x0B, 0x0E
_LAST_OPCODE = 0x0F  # DataEnd: the highest opcode MCAP defines
MAX_CHUNK_BYTES = 2**30  # what one compressed chunk (or any record read) may hold: chunks of joint samples and foot
# forces are kilobytes to megabytes; a zstd frame (or index) saying 1 TB had zstandard ask for the terabyte
RECORD = struct.Struct("<BQ")  # opcode, content length
MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (publish time follows)
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start and end time, uncompressed size and CRC (compression follows)
DAMAGE = (struct.error, McapError, UnicodeDecodeError)  # what damaged records raise while they are parsed
MAX_ZSTD_FRAMES = 64  # zstd frames in one chunk or message (writers write one; each further frame costs a copy of the
# rest of the data)
UNPACK_PIECE_BYTES = 2**20  # zstd data unpacks in pieces of this size: a buffer never doubles past its bound
MAX_WALKED_BYTES = 2**32  # what the chunks of such a file may unpack to in all (rosbags unpacks each whole; 4 GiB:
# about 20 s for the check, rosbags and the read together)
MAX_WALKED_RECORDS = 2**24  # records rosbags may step through to open a file without a usable summary (0.8 us each:
# 13 s; a 3-hour 500 Hz recording of joints and both feet holds 16 million messages)
_FOOTER_TAIL = RECORD.size + 20 + len(MAGIC)  # the footer record (summary start, summary offset start, CRC), the magic


def unpack_chunk(payload: bytes, compression: str, size: int, offset: int) -> bytes:
    """The chunk's records, a compressed chunk unpacked no further than ``size`` bytes (the index's, at most
    MAX_CHUNK_BYTES): damaged compressed data is a struct.error, as damaged records are (a damaged bag)."""
    if compression == "":
        return payload  # already read whole: nothing left to bound
    if size > MAX_CHUNK_BYTES:
        raise struct.error(f"chunk at byte {offset} says it unpacks to {size} bytes, more than the "
                           f"{MAX_CHUNK_BYTES} a compressed chunk may (re-chunk the bag with `ros2 bag convert` if "
                           "it is real)")
    if compression == "zstd":
        return unpack_zstd(payload, size, f"zstd chunk at byte {offset}", "its index says")
    if compression == "lz4":
        import lz4.frame

        decompressor = lz4.frame.LZ4FrameDecompressor()
        try:
            data = decompressor.decompress(payload, max_length=size)
        except RuntimeError as error:  # lz4.frame's only error type for bad frames
            raise struct.error(f"lz4 chunk at byte {offset}: {error}") from None
        if not decompressor.eof:  # stopped at the index's size with more to come: an lz4 bomb is 255 times its size
            raise struct.error(f"lz4 chunk at byte {offset} unpacks to more than the {size} bytes its index says")
        return data
    raise struct.error(f"chunk at byte {offset}: unsupported compression {compression!r} (MCAP's are zstd and lz4)")


def unpack_zstd(data: bytes, bound: int, where: str, bound_is: str) -> bytes:
    """``data`` unpacked as rosbags unpacks it (every zstd frame in turn), but no further than ``bound`` bytes
    (``bound_is`` says whose): damaged or oversized data is a struct.error naming ``where``, a first frame that
    states more than the bound before any of it is unpacked."""
    try:
        single = rosbags_zstd.get_frame_size(data) == len(data)
        stated = rosbags_zstd.get_frame_info(data).decompressed_size
    except rosbags_zstd.ZstdError:  # damaged or cut short: named as the frames are unpacked
        single, stated = False, None
    if stated is not None and stated > bound:
        raise struct.error(f"{where} says it unpacks to {stated} bytes, more than the {bound} bytes {bound_is}")
    if single and stated:  # as writers write it: zstandard, 5 times as fast here
        try:
            return zstandard.ZstdDecompressor().decompress(data)  # to the size its frame states, which libzstd keeps
        except zstandard.ZstdError as error:
            raise struct.error(f"{where}: {error}") from None
    pieces, total = [], 0
    for piece in zstd_pieces((data,), where, MAX_ZSTD_FRAMES):
        total += len(piece)
        if total > bound:
            raise struct.error(f"{where} unpacks to more than the {bound} bytes {bound_is}")
        pieces.append(piece)
    return b"".join(pieces)


def zstd_pieces(blocks: Iterable[bytes], where: str, max_frames: int) -> Iterator[bytes]:
    """The data of every zstd frame in ``blocks`` (the compressed bytes, in blocks), in pieces of at most
    UNPACK_PIECE_BYTES, so that the caller stops at its bound before a buffer doubles past it. Data that is no zstd,
    none, data that ends inside a frame (a file cut short) or more than ``max_frames`` frames is a struct.error
    naming ``where``."""
    decompressor, frames = None, 0
    try:
        for block in blocks:
            while block:
                if decompressor is None:
                    frames += 1
                    if frames > max_frames:
                        raise struct.error(f"{where} holds more than {max_frames} zstd frames (writers write one)")
                    decompressor = rosbags_zstd.ZstdDecompressor()
                piece = decompressor.decompress(block, max_length=UNPACK_PIECE_BYTES)
                while True:
                    if piece:
                        yield piece
                    if decompressor.eof or decompressor.needs_input:
                        break
                    piece = decompressor.decompress(b"", max_length=UNPACK_PIECE_BYTES)
                block = b""
                if decompressor.eof:  # the next frame starts with what is left of this block
                    block, decompressor = decompressor.unused_data, None
    except rosbags_zstd.ZstdError as error:
        raise struct.error(f"{where}: {error}") from None
    if decompressor is not None:
        raise struct.error(f"{where}: its zstd data ends inside a frame")
    if frames == 0:
        raise struct.error(f"{where}: no zstd data")


def check_chunks(file: Path) -> None:
    """rosbags walks an MCAP file from its header to its summary (to its footer without one) when it opens it, to
    learn its channels, unless the summary gives them (:func:`_walked_by_rosbags`), unpacking every chunk whole,
    whatever it holds, and stepping through every record in it: a 526 kB file holding a chunk of 4 GB of zeros
    took 393 s and 8.5 GB. The records of such a walk are walked here first as rosbags walks them (stepping over
    any record by its length, footers too, until one runs past the end of the file, where rosbags stops as well),
    each chunk unpacked within this module's bounds (:func:`chunk_data`) and its records checked; a struct.error
    names the first chunk that does not keep to them, or where the walk passes MAX_WALKED_BYTES or
    MAX_WALKED_RECORDS. A file rosbags does not walk, or one that is not MCAP, is left to rosbags."""
    with file.open("rb") as handle:
        if handle.read(len(MAGIC)) != MAGIC:
            return
        size = handle.seek(0, io.SEEK_END)
        end = _walked_by_rosbags(handle, size)
        position, records, unpacked = len(MAGIC), 0, 0
        while end is not None and position < end:
            handle.seek(position)
            head = handle.read(RECORD.size)
            if len(head) < RECORD.size:
                return
            opcode, length = RECORD.unpack(head)
            if position + RECORD.size + length > size:
                return  # rosbags' read of it fails, or its seek over it ends the walk: nothing more is unpacked
            if opcode == CHUNK:
                if length > MAX_CHUNK_BYTES:
                    raise struct.error(f"chunk at byte {position} holds {length} bytes, more than the "
                                       f"{MAX_CHUNK_BYTES} a chunk may")
                size_unpacked, inner = _checked_chunk(handle.read(length), position, MAX_WALKED_RECORDS - records)
                unpacked, records = unpacked + size_unpacked, records + inner
                if unpacked > MAX_WALKED_BYTES:
                    raise struct.error(_walk_too_long(f"chunks unpacking to more than {MAX_WALKED_BYTES} bytes",
                                                      position))
            records += 1
            if records > MAX_WALKED_RECORDS:
                raise struct.error(_walk_too_long(f"more than {MAX_WALKED_RECORDS} records", position))
            position += RECORD.size + length


def _walk_too_long(what: str, position: int) -> str:
    return (f"{what} (at byte {position}) in a file without a summary that gives its channels, which rosbags would "
            "unpack and step through to open it; `ncd recover-bag` writes a copy with one")


def _checked_chunk(body: bytes, offset: int, limit: int) -> tuple[int, int]:
    """The size of the chunk record ``body`` (at byte ``offset``) unpacked, and how many records it holds, counted
    no further than past ``limit`` (its records are let go on return: one chunk held at a time); a record that is
    no MCAP record (opcode 0: zeros) or runs past the chunk's end is a struct.error."""
    data = chunk_data(body, offset)
    count, end = 0, 0
    for span in _record_spans(data):
        count, end = count + 1, span[2]
        if count > limit:
            return len(data), count
    if end != len(data):
        raise struct.error(f"chunk at byte {offset}: a record runs past its end, or is no MCAP record")
    return len(data), count


@dataclass(frozen=True)
class Summary:
    """What the project reads of an MCAP file's summary section: its channels, statistics and chunk index."""

    channels: dict[int, Channel]
    statistics: Statistics | None
    chunk_indexes: list[ChunkIndex]


_SUMMARY_RECORDS: dict[int, type[Channel] | type[Statistics] | type[ChunkIndex]] = {
    CHANNEL: Channel, STATISTICS: Statistics, CHUNK_INDEX: ChunkIndex}


def read_summary(handle: BinaryIO, size: int) -> Summary | None:
    """The summary of an MCAP file (``size`` bytes), each record parsed from exactly the bytes its length gives
    (mcap's ``get_summary`` parses on past a record's end, and unpacks a chunk record it lands on, whole); None
    without a complete one. A record that does not parse is a damage (:data:`DAMAGE`)."""
    summary_start = _summary_start(handle, size)
    if not summary_start:
        return None
    summary = Summary({}, None, [])
    for opcode, offset, length in _summary_records(handle, size, summary_start):
        if opcode == FOOTER:
            return summary
        if opcode not in _SUMMARY_RECORDS:
            continue
        if length > MAX_CHUNK_BYTES:
            raise struct.error(f"summary record at byte {offset - RECORD.size} says it holds {length} bytes")
        handle.seek(offset)  # fields beyond those parsed (a later MCAP version's) are left, as MCAP says
        record = _SUMMARY_RECORDS[opcode].read(ReadDataStream(io.BytesIO(handle.read(length))))
        if isinstance(record, Channel):
            summary.channels[record.id] = record
        elif isinstance(record, ChunkIndex):
            summary.chunk_indexes.append(record)
        else:
            summary = Summary(summary.channels, record, summary.chunk_indexes)
    return None  # the records run past the end of the file before the footer


def _summary_start(handle: BinaryIO, size: int) -> int | None:
    """Where the summary section of an MCAP file (``size`` bytes) starts, from its footer (0: it has none); None
    when the file ends in no footer."""
    if size < len(MAGIC) + _FOOTER_TAIL:
        return None
    handle.seek(size - _FOOTER_TAIL)
    tail = handle.read(_FOOTER_TAIL)
    if tail[:RECORD.size] != RECORD.pack(FOOTER, _FOOTER_TAIL - RECORD.size - len(MAGIC)) \
            or tail[-len(MAGIC):] != MAGIC:
        return None
    return struct.unpack_from("<Q", tail, RECORD.size)[0]


def _summary_records(handle: BinaryIO, size: int, position: int) -> Iterator[tuple[int, int, int]]:
    """(opcode, where its body starts, its length) of each record from ``position`` to the footer (included), read
    by their headers alone, until one would start past the end of the file."""
    while position + RECORD.size <= size:
        handle.seek(position)
        opcode, length = RECORD.unpack(handle.read(RECORD.size))
        yield opcode, position + RECORD.size, length
        if opcode == FOOTER:
            return
        position += RECORD.size + length


def _walked_by_rosbags(handle: BinaryIO, size: int) -> int | None:
    """Where rosbags' walk of an MCAP file on opening ends (its ``meta_scan``), or None when it does not walk it.
    As its reader decides: a file with a summary is not walked when the summary's records up to its first footer
    or summary offset give the schemas (with statistics) or a chunk index (without); a file whose footer or
    summary it cannot read it refuses."""
    summary_start, footer_start = _summary_start(handle, size), size - _FOOTER_TAIL
    if summary_start is None or not len(MAGIC) < summary_start <= footer_start:
        return None if summary_start != 0 else footer_start
    read: set[int] = set()
    for opcode, _, _ in _summary_records(handle, size, summary_start):
        if opcode in (FOOTER, SUMMARY_OFFSET):
            if STATISTICS in read:
                return None if SCHEMA in read else summary_start
            return None if CHUNK_INDEX in read else summary_start
        read.add(opcode)
    return None  # its records run past the end of the file: rosbags refuses it


class CutShort(Exception):
    """The file ends inside a record (its writer stopped early), or a record's length is damaged: where. What comes
    after cannot be found."""


@dataclass(frozen=True)
class PartialChunk:
    """A chunk whose records end with the file: its compression and the part of its records that is there."""

    compression: str
    uncompressed_size: int
    data: bytes


def cut_short(file: Path) -> bool:
    """Whether ``file`` starts as an MCAP file but does not end as one: its writer stopped before the footer."""
    try:
        with file.open("rb") as handle:
            if handle.read(len(MAGIC)) != MAGIC:
                return False
            handle.seek(0, io.SEEK_END)
            if handle.tell() < 2 * len(MAGIC):
                return True
            handle.seek(-len(MAGIC), io.SEEK_END)
            return handle.read(len(MAGIC)) != MAGIC
    except OSError:
        return False


def top_records(handle: BinaryIO, size: int, skip_chunk: Callable[[int, int], bool] | None = None
                ) -> Iterator[tuple[int, bytes | PartialChunk, int]]:
    """(opcode, body, offset) of the header, schema, channel, message, chunk and footer records after the magic, up
    to the end of the file (``size`` bytes) or its footer; other records are skipped by their length, and so is a
    whole chunk for which ``skip_chunk(its first, its last log time)`` is true. A chunk cut short comes as a
    :class:`PartialChunk`, then CutShort; any other cut, or a header, schema, channel, message or chunk that says it
    holds more than MAX_CHUNK_BYTES (a damaged length), is a CutShort too."""
    while True:
        offset = handle.tell()
        head = handle.read(RECORD.size)
        if not head:
            return
        if len(head) < RECORD.size:
            raise CutShort(f"cut short inside the opcode and length of a record at byte {offset}")
        opcode, length = RECORD.unpack(head)
        remaining = size - handle.tell()
        if opcode not in (HEADER, SCHEMA, CHANNEL, MESSAGE, CHUNK, FOOTER):
            if length > remaining:
                raise CutShort(f"cut short inside the record at byte {offset} (opcode {opcode:#04x})")
            handle.seek(length, io.SEEK_CUR)
            continue
        if length > MAX_CHUNK_BYTES:
            raise CutShort(f"damaged at byte {offset}: a record (opcode {opcode:#04x}) says it holds {length} "
                           f"bytes, more than the {MAX_CHUNK_BYTES} a record may; nothing after it can be found")
        if length <= remaining:
            if opcode == CHUNK and skip_chunk is not None and length >= 16:
                times = handle.read(16)
                if skip_chunk(*struct.unpack("<QQ", times)):
                    handle.seek(length - 16, io.SEEK_CUR)
                    continue
                yield opcode, times + handle.read(length - 16), offset
                continue
            yield opcode, handle.read(length), offset
            if opcode == FOOTER:
                return
            continue
        if opcode == CHUNK:
            yield opcode, _partial_chunk(handle.read(remaining)), offset
            raise CutShort(f"cut short inside the chunk at byte {offset} (its whole records kept)")
        raise CutShort(f"cut short inside the record at byte {offset} (opcode {opcode:#04x})")


def chunk_records(body: bytes | PartialChunk, offset: int) -> tuple[bytes, list[tuple[int, int, int]]]:
    """A chunk's records unpacked, and (opcode, start, end) of each record's body there: of a whole chunk, all of
    them once its size, CRC and record lengths are checked (a damaged one is a struct.error before any is given);
    of one cut short, those before the first cut or invalid one (an lz4 one, or a zstd one cut inside its first
    block: none)."""
    whole = isinstance(body, bytes)
    data = chunk_data(body, offset) if isinstance(body, bytes) else _salvage(body)
    records = list(_record_spans(data))
    if whole and (records[-1][2] if records else 0) != len(data):
        raise struct.error(f"chunk at byte {offset}: a record runs past its end, or is no MCAP record")
    return data, records


def _record_spans(data: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, start, end) of each record's body in unpacked chunk records ``data``, up to the first that is cut
    or is no record (opcode 0: zeros past the end of what a chunk cut short unpacked to)."""
    position, unpack_record = 0, RECORD.unpack_from
    while position + RECORD.size <= len(data):
        opcode, length = unpack_record(data, position)
        start = position + RECORD.size
        if not HEADER <= opcode <= _LAST_OPCODE or start + length > len(data):
            return
        yield opcode, start, start + length
        position = start + length


def chunk_data(body: bytes, offset: int, indexed_size: int | None = None) -> bytes:
    """The records of the chunk record ``body`` (at byte ``offset``), unpacked no further than the size the chunk
    index states (``indexed_size``) or, without one, the chunk itself, at most MAX_CHUNK_BYTES, and checked against
    the chunk's size and CRC (a damaged block of zstd data can unpack without an error; a chunk written without a
    CRC, 0, is checked by size only): a struct.error if damaged."""
    try:
        _, _, uncompressed_size, crc = _CHUNK_HEAD.unpack_from(body)
        stream = ReadDataStream(io.BytesIO(body[_CHUNK_HEAD.size:]))
        compression = stream.read_prefixed_string()
        size = stream.read8()
    except DAMAGE:  # cut short, or a compression's name that is no UTF-8
        raise struct.error(f"chunk at byte {offset}: its header is damaged") from None
    start = _CHUNK_HEAD.size + stream.count
    bound = uncompressed_size if indexed_size is None else indexed_size
    data = unpack_chunk(body[start: start + size], compression, bound, offset)
    if len(data) != uncompressed_size or len(data) != bound or (crc != 0 and zlib.crc32(data) != crc):
        raise struct.error(f"chunk at byte {offset}: its records ({len(data)} bytes) do not match its size "
                           f"({uncompressed_size}, index {bound}) and CRC")
    return data


def _partial_chunk(body: bytes) -> PartialChunk:
    try:
        _, _, uncompressed_size, _ = _CHUNK_HEAD.unpack_from(body)
        stream = ReadDataStream(io.BytesIO(body[_CHUNK_HEAD.size:]))
        compression = stream.read_prefixed_string()
        stream.read8()  # the records' length, which the file no longer holds
        return PartialChunk(compression, uncompressed_size, body[_CHUNK_HEAD.size + stream.count:])
    except DAMAGE:  # cut inside the chunk's own header: nothing in it
        return PartialChunk("", 0, b"")


def _salvage(chunk: PartialChunk) -> bytes:
    if chunk.compression == "":
        return chunk.data
    if chunk.compression != "zstd" or chunk.uncompressed_size > MAX_CHUNK_BYTES:
        return b""
    try:  # streamed: the whole zstd blocks of the part that is there, at most the chunk's size
        return rosbags_zstd.ZstdDecompressor().decompress(chunk.data, max_length=chunk.uncompressed_size)
    except rosbags_zstd.ZstdError:
        return b""


def messages(handle: BinaryIO, size: int, topics: Collection[str], start_ns: int, stop_ns: int,
             channels: dict[int, str] | None = None) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time, data) of the messages of ``topics`` logged in [start_ns, stop_ns), in log-time order (at
    equal times, in file order), read from the start of a whole MCAP file (``size`` bytes); damage, or a file cut
    short, is a struct.error.

    The channels are learnt as they come, unless the file's summary gave them (``channels``: id -> topic of the
    wanted ones), and then the chunks outside the range are not read. Chunks may overlap in time or come out of
    time order: a first pass reads only each chunk's (and top-level message's) log times from its header, and a
    message is given once no chunk still to come can hold an earlier one, so only the overlap is held in memory.
    """
    outside = (lambda first, last: last < start_ns or first >= stop_ns) if channels is not None else None
    try:
        if handle.read(len(MAGIC)) != MAGIC:
            raise struct.error("not an MCAP file (no MCAP magic at its start)")
        spans = _spans(handle, size)
        handle.seek(len(MAGIC))
        place_of = {offset: place for place, (offset, _, _) in enumerate(spans)}
        # the earliest log time any chunk or top-level message from the k-th on can give (one not read: none)
        earliest = [2**64 if outside is not None and outside(first, last) else first for _, first, last in spans]
        still_to_come = [*reversed(list(_running_minima(reversed(earliest)))), 2**64]
        wanted = dict(channels or {})
        pending: list[tuple[int, int, str, bytes]] = []  # a heap of (log time, place in the file, topic, data)
        places = 0
        unpack_head, data_start = MESSAGE_HEAD.unpack_from, MESSAGE_HEAD.size + 8
        for opcode, body, offset in top_records(handle, size, outside):
            if opcode not in (CHANNEL, MESSAGE, CHUNK) or not isinstance(body, bytes):
                continue
            data, records = chunk_records(body, offset) if opcode == CHUNK else (body, [(opcode, 0, len(body))])
            for inner_opcode, start, end in records:
                if inner_opcode == MESSAGE:
                    channel_id, _, log_time = unpack_head(data, start)
                    if channel_id in wanted and start_ns <= log_time < stop_ns:
                        heapq.heappush(pending, (log_time, places, wanted[channel_id], data[start + data_start: end]))
                        places += 1
                elif inner_opcode == CHANNEL:
                    channel = Channel.read(ReadDataStream(io.BytesIO(data[start:end])))
                    if channel.topic in topics:
                        wanted[channel.id] = channel.topic
            if opcode != CHANNEL:
                threshold = still_to_come[place_of[offset] + 1]
                while pending and pending[0][0] < threshold:
                    log_time, _, topic, message = heapq.heappop(pending)
                    yield topic, log_time, message
        while pending:  # none: the last chunk or message gave every one still held
            log_time, _, topic, message = heapq.heappop(pending)
            yield topic, log_time, message
    except CutShort as cut:
        raise struct.error(str(cut)) from None
    except (McapError, UnicodeDecodeError) as error:  # struct.error goes through as it is
        raise struct.error(f"{type(error).__name__}: {error}") from None


def _spans(handle: BinaryIO, size: int) -> list[tuple[int, int, int]]:
    """(offset, first log time, last log time) of each chunk and top-level message record, in file order, from
    their headers alone."""
    spans: list[tuple[int, int, int]] = []
    while True:
        offset = handle.tell()
        head = handle.read(RECORD.size)
        if len(head) < RECORD.size:
            return spans
        opcode, length = RECORD.unpack(head)
        end = offset + RECORD.size + length
        if opcode == FOOTER:
            return spans
        if end > size or (opcode == CHUNK and length < 16) or (opcode == MESSAGE and length < MESSAGE_HEAD.size):
            raise CutShort(f"cut short inside the record at byte {offset} (opcode {opcode:#04x})")
        if opcode == CHUNK:
            first, last = struct.unpack("<QQ", handle.read(16))
            spans.append((offset, first, last))
        elif opcode == MESSAGE:
            log_time = MESSAGE_HEAD.unpack(handle.read(MESSAGE_HEAD.size))[2]
            spans.append((offset, log_time, log_time))
        handle.seek(end)


def _running_minima(values: Iterator[int]) -> Iterator[int]:
    lowest = 2**64
    for value in values:
        lowest = min(lowest, value)
        yield lowest
