"""MCAP files record by record, every compressed chunk unpacked within bounds.

The chunk index reader (``bag_stream``) unpacks the chunks its index names with :func:`unpack_chunk`; files the
index cannot serve (none, or chunks that overlap in time) are read from the start by :func:`messages`; a file whose
writer stopped early is walked by ``mcap_recovery`` through :func:`top_records`, which also gives the whole records
of a chunk cut short. Only the records these need are read (header, schema, channel, message, chunk, footer); the
rest are skipped by their length.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.records import Channel
from rosbags.rosbag2.reader import zstd as rosbags_zstd  # the zstd module rosbags unpacks with (by Python version)

from ncd_ros.errors import InputDataError

MAGIC = b"\x89MCAP0\r\n"
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
MAX_CHUNK_BYTES = 2**30  # what one compressed chunk (or any record read) may hold: chunks of joint samples and foot
# forces are kilobytes to megabytes; a zstd frame (or index) saying 1 TB had zstandard ask for the terabyte
RECORD = struct.Struct("<BQ")  # opcode, content length
MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (publish time follows)
_CHUNK_HEAD = struct.Struct("<QQQI")  # message start and end time, uncompressed size and CRC (compression follows)
DAMAGE = (struct.error, McapError, UnicodeDecodeError)  # what damaged records raise while they are parsed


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
        import zstandard

        try:
            # a frame that states its size is unpacked to that size, whatever max_output_size says
            stated = zstandard.frame_content_size(payload)
            if stated not in (-1, size):
                raise struct.error(f"zstd chunk at byte {offset} says it unpacks to {stated} bytes, its index {size}")
            return zstandard.ZstdDecompressor().decompress(payload, max_output_size=size)
        except zstandard.ZstdError as error:
            raise struct.error(f"zstd chunk at byte {offset}: {error}") from None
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
    raise InputDataError(f"unsupported MCAP chunk compression {compression!r}")


class CutShort(Exception):
    """The file ends inside a record (its writer stopped early): where."""


@dataclass(frozen=True)
class PartialChunk:
    """A chunk whose records end with the file: its compression and the part of its records that is there."""

    compression: str
    uncompressed_size: int
    data: bytes


def top_records(handle: BinaryIO, size: int) -> Iterator[tuple[int, bytes | PartialChunk, int]]:
    """(opcode, body, offset) of the records after the magic up to the end of the file (``size`` bytes) or its
    footer. A chunk cut short comes as a :class:`PartialChunk`, then CutShort; any other cut is a CutShort too. A
    record that says it holds more than MAX_CHUNK_BYTES is a struct.error."""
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
            raise struct.error(f"the record at byte {offset} says it holds {length} bytes, more than the "
                               f"{MAX_CHUNK_BYTES} a record may")
        if length <= remaining:
            yield opcode, handle.read(length), offset
            if opcode == FOOTER:
                return
            continue
        if opcode == CHUNK:
            yield opcode, _partial_chunk(handle.read(remaining)), offset
            raise CutShort(f"cut short inside the chunk at byte {offset} (its whole records kept)")
        raise CutShort(f"cut short inside the record at byte {offset} (opcode {opcode:#04x})")


def chunk_records(body: bytes | PartialChunk, offset: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of the records in a chunk: of a whole one, once its size and CRC are checked (a damaged block
    of zstd data can unpack without an error), a damaged one a struct.error; of one cut short, those that are whole
    (an lz4 one: none)."""
    whole = isinstance(body, bytes)
    data = _whole_chunk(body, offset) if isinstance(body, bytes) else _salvage(body)
    position = 0
    while position + RECORD.size <= len(data):
        opcode, length = RECORD.unpack_from(data, position)
        start = position + RECORD.size
        if start + length > len(data):
            break
        yield opcode, data[start: start + length]
        position = start + length
    if whole and position != len(data):
        raise struct.error(f"chunk at byte {offset}: a record runs past its end")


def _whole_chunk(body: bytes, offset: int) -> bytes:
    _, _, uncompressed_size, crc = _CHUNK_HEAD.unpack_from(body)
    stream = ReadDataStream(io.BytesIO(body[_CHUNK_HEAD.size:]))
    compression = stream.read_prefixed_string()
    size = stream.read8()
    start = _CHUNK_HEAD.size + stream.count
    data = unpack_chunk(body[start: start + size], compression, uncompressed_size, offset)
    if len(data) != uncompressed_size or (crc != 0 and zlib.crc32(data) != crc):
        raise struct.error(f"chunk at byte {offset}: its records do not match its size and CRC")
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
    try:
        return rosbags_zstd.ZstdDecompressor().decompress(chunk.data, max_length=chunk.uncompressed_size)
    except rosbags_zstd.ZstdError:
        return b""


def messages(handle: BinaryIO, size: int, topics: Collection[str]) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log time, data) of the messages of ``topics`` in file order, read from the start of a whole MCAP
    file (``size`` bytes): its channels as they come; damage, or a file cut short, is a struct.error."""
    if handle.read(len(MAGIC)) != MAGIC:
        raise struct.error("not an MCAP file (no MCAP magic at its start)")
    wanted: dict[int, str] = {}

    def record(opcode: int, body: bytes) -> Iterator[tuple[str, int, bytes]]:
        if opcode == CHANNEL:
            channel = Channel.read(ReadDataStream(io.BytesIO(body)))
            if channel.topic in topics:
                wanted[channel.id] = channel.topic
        elif opcode == MESSAGE:
            channel_id, _, log_time = MESSAGE_HEAD.unpack_from(body)
            if channel_id in wanted:
                yield wanted[channel_id], log_time, body[MESSAGE_HEAD.size + 8:]

    try:
        for opcode, body, offset in top_records(handle, size):
            if opcode == CHUNK:
                for inner_opcode, inner in chunk_records(body, offset):
                    yield from record(inner_opcode, inner)
            elif isinstance(body, bytes):
                yield from record(opcode, body)
    except CutShort as cut:
        raise struct.error(str(cut)) from None
    except (McapError, UnicodeDecodeError) as error:  # struct.error goes through as it is
        raise struct.error(f"{type(error).__name__}: {error}") from None
