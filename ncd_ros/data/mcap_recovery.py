"""The whole messages of an MCAP file whose writer stopped early, copied into a complete one.

A recorder that is killed, or a machine that loses power, leaves an MCAP file with no summary and no footer, often
with its last record cut short; rosbags refuses it whole ("File end magic is invalid"), so an hour of walking was
lost to every command. :func:`recover_mcap` reads the file record by record from the start (``mcap_scan``, chunks
unpacked within bounds) and writes every whole message, with its schema and channel as recorded, to a new MCAP file
that has a summary and an index. A chunk cut short gives the records it holds whole (a zstd chunk, its whole
blocks); a damaged chunk (its size or CRC wrong: a chunk written without a CRC is taken as it is) is skipped and
the chunks after it are kept. Messages that rosbag2 compressed one by one (``--compression-mode message``, whose
``metadata.yaml`` a crashed recorder never wrote) are unpacked, so the copy is a plain bag. Indexes, statistics,
attachments and metadata records are not copied (the writer makes new indexes and statistics).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Header, Message, Schema
from mcap.writer import Writer

from ncd_ros.data.atomic import atomic_output
from ncd_ros.data.bag_stream import unpack_message
from ncd_ros.data.mcap_scan import (
    CHANNEL,
    CHUNK,
    DAMAGE,
    FOOTER,
    HEADER,
    MAGIC,
    MESSAGE,
    SCHEMA,
    CutShort,
    PartialChunk,
    chunk_records,
    top_records,
)
from ncd_ros.data.paths import check_input_path
from ncd_ros.errors import InputDataError


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover_mcap` kept, and where and why the source ended."""

    messages: int
    topics: dict[str, int]  # messages per topic
    start_ns: int
    end_ns: int
    source_bytes: int
    ended: str  # "complete" (the source had its footer) or how it was cut short
    damaged: int  # records and chunks skipped as damaged (their messages lost, the ones after them kept)


def recover_mcap(source: str | Path, target: str | Path) -> Recovery:
    """Copy the whole messages of ``source`` (an MCAP file, possibly cut short, or a bag folder holding one) to a
    new MCAP file ``target``, atomically. InputDataError when there is no MCAP file or no whole message in it."""
    source, target = _mcap_file(Path(source)), Path(target)
    size = source.stat().st_size
    with source.open("rb") as handle, atomic_output(target) as staged, staged.open("wb") as out:
        if handle.read(len(MAGIC)) != MAGIC:
            raise InputDataError(f"{source}: not an MCAP file (it does not start with the MCAP magic)")
        copy = _Copy(out)
        ended = f"cut short at byte {size}, between records (no footer)"
        try:
            for opcode, body, offset in top_records(handle, size):
                if opcode == FOOTER:
                    ended = "complete"
                elif opcode == CHUNK:
                    copy.chunk(body, offset)
                elif isinstance(body, bytes):  # only a chunk comes cut short
                    copy.record(opcode, body)
        except CutShort as cut:
            ended = str(cut)
        if not copy.topics:
            raise InputDataError(f"{source}: no whole message to recover (the file, {size} bytes, was {ended})")
        copy.writer.finish()
    return Recovery(sum(copy.topics.values()), dict(copy.topics), copy.start_ns, copy.end_ns, size, ended,
                    copy.damaged)


def _mcap_file(source: Path) -> Path:
    """The MCAP file to copy: ``source`` or the one in the folder ``source``, refused before it is opened when it is
    a FIFO, a device or a socket (opening one waits for a writer)."""
    files = [source] if not source.is_dir() else sorted(source.glob("*.mcap"))
    if len(files) != 1:
        raise InputDataError(f"{source}: a folder with {len(files)} MCAP files"
                             + (f" ({', '.join(file.name for file in files)}): recover each one" if files else ""))
    check_input_path(files[0], "an MCAP file")
    return files[0]


class _Copy:
    """The target file's writer, and the schemas and channels of the source mapped to the target's ids."""

    def __init__(self, out: BinaryIO) -> None:
        self.writer = Writer(out)
        self._started = False
        self._schemas: dict[int, int] = {0: 0}  # schema id 0: a channel without a schema
        self._channels: dict[int, tuple[int, str, str]] = {}  # source id: target id, topic, message encoding
        self.topics: dict[str, int] = {}
        self.start_ns = self.end_ns = 0
        self.damaged = 0

    def chunk(self, body: bytes | PartialChunk, offset: int) -> None:
        """Copy the records of a chunk (``mcap_scan.chunk_records``); a damaged chunk is counted and skipped."""
        try:
            data, records = chunk_records(body, offset)
            for opcode, start, end in records:
                self.record(opcode, data[start:end])
        except (*DAMAGE, InputDataError):  # InputDataError: a compression MCAP does not define
            self.damaged += 1

    def record(self, opcode: int, body: bytes) -> None:
        """Copy one header, schema, channel or message record (anything else is not needed); a damaged one is
        counted and skipped."""
        try:
            self._record(opcode, body)
        except DAMAGE:
            self.damaged += 1

    def _record(self, opcode: int, body: bytes) -> None:
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == HEADER:
            self._start(Header.read(stream).profile)
            return
        self._start("")
        if opcode == SCHEMA:
            schema = Schema.read(stream)
            if schema.id not in self._schemas:
                self._schemas[schema.id] = self.writer.register_schema(schema.name, schema.encoding, schema.data)
        elif opcode == CHANNEL:
            channel = Channel.read(stream)
            if channel.id not in self._channels and channel.schema_id in self._schemas:
                self._channels[channel.id] = (self.writer.register_channel(
                    channel.topic, channel.message_encoding, self._schemas[channel.schema_id], channel.metadata),
                    channel.topic, channel.message_encoding)
        elif opcode == MESSAGE:
            message = Message.read(stream, len(body))
            if message.channel_id not in self._channels:
                return  # a message of a channel the file never described: nothing could read it
            channel_id, topic, encoding = self._channels[message.channel_id]
            data = message.data
            if encoding == "cdr" and data[:4] == zstandard.FRAME_HEADER:  # rosbag2 compressed it (CDR: 00 0x)
                data = unpack_message(data, f"the message logged at {message.log_time / 1e9:.6f} s on {topic}")
            self.writer.add_message(channel_id, message.log_time, data, message.publish_time, message.sequence)
            self.start_ns = message.log_time if not self.topics else min(self.start_ns, message.log_time)
            self.end_ns = max(self.end_ns, message.log_time)
            self.topics[topic] = self.topics.get(topic, 0) + 1

    def _start(self, profile: str) -> None:
        if not self._started:
            self.writer.start(profile=profile, library="ncd_ros recover-bag")
            self._started = True
