"""``ncd recover-bag``: the whole messages of an MCAP file cut short (a recorder stopped, the power lost) kept."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_exit_2, copy_mcap, ncd_here
from mcap.writer import CompressionType

from ncd_ros.data.bag_io import bag_summary, iter_bag_messages, read_recording, write_recording_bag
from ncd_ros.data.mcap_recovery import MAGIC, recover_mcap
from ncd_ros.errors import InputDataError


@pytest.fixture(scope="module")
def recorded(dev_recordings, tmp_path_factory) -> Path:
    """20 s of a real recording (joints and foot forces, 6,000 messages) as rosbags writes it: one MCAP file."""
    recording = dev_recordings[0]
    joints = recording.joints.between(10, 30)
    force = {side: (joints.stamps, np.interp(joints.stamps, recording.joints.stamps, recording.joints.positions[:, 0]))
             for side in ("left", "right")}
    bag = write_recording_bag(joints, tmp_path_factory.mktemp("recorded") / "bag", force=force)
    return next(bag.glob("*.mcap"))


def chunked(source: Path, target: Path, compression: str) -> Path:
    """``source`` rewritten in chunks of 16 kB, as a recorder writes them (rosbag2: 768 kB)."""
    copy_mcap(source, target, compression=CompressionType[compression], chunk_size=16_384)
    return target


def chunk_offsets(data: bytes) -> list[int]:
    """Where the chunk records of an MCAP file start."""
    offsets, at = [], len(MAGIC)
    while at + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, at)
        if opcode == 0x06:
            offsets.append(at)
        at += 9 + length
    return offsets


def cut(source: Path, target: Path, fraction: float) -> Path:
    data = source.read_bytes()
    target.write_bytes(data[: int(len(data) * fraction)])
    return target


@pytest.mark.parametrize("compression", ["NONE", "ZSTD", "LZ4"])
def test_a_file_cut_short_gives_every_message_before_the_cut(recorded, tmp_path, compression):
    """Before: every command refused the file ("File end magic is invalid"), however much of it was there."""
    whole = chunked(recorded, tmp_path / "whole.mcap", compression)
    expected = list(iter_bag_messages(whole))
    kept_before = 0
    for fraction in (0.25, 0.5, 0.9):
        broken = cut(whole, tmp_path / f"cut{fraction}.mcap", fraction)
        with pytest.raises(InputDataError, match=r"ends before its footer .*`ncd recover-bag .*cut"):
            read_recording(broken)
        kept = recover_mcap(broken, tmp_path / f"recovered{fraction}.mcap")
        recovered = list(iter_bag_messages(tmp_path / f"recovered{fraction}.mcap"))
        assert recovered == expected[: len(recovered)] and len(recovered) == kept.messages
        # in 16 kB chunks, what a cut loses is at most about a chunk: 30 messages of 2 kB each at most
        assert kept.messages >= fraction * len(expected) - (60 if compression == "LZ4" else 30)
        assert kept.messages > kept_before and kept.ended.startswith("cut short inside the ")
        kept_before = kept.messages
    assert bag_summary(tmp_path / "recovered0.9.mcap")["window_reads"] == "MCAP chunk index"


def test_a_chunk_cut_short_keeps_its_whole_records(recorded, tmp_path):
    """rosbags writes one chunk per megabyte: a cut inside it must not lose the chunk."""
    broken = cut(recorded, tmp_path / "cut.mcap", 0.6)
    kept = recover_mcap(broken, tmp_path / "recovered.mcap")
    original, recovered = read_recording(recorded), read_recording(tmp_path / "recovered.mcap")
    n = len(recovered.joints)
    assert n > 0.55 * len(original.joints)
    np.testing.assert_array_equal(recovered.joints.positions, original.joints.positions[:n])
    np.testing.assert_array_equal(recovered.joints.stamps, original.joints.stamps[:n])
    assert kept.topics["/joint_states"] == n


def test_a_complete_file_is_copied_whole(recorded, tmp_path):
    kept = recover_mcap(recorded, tmp_path / "copy.mcap")
    assert kept.ended == "complete" and kept.damaged == 0
    assert list(iter_bag_messages(tmp_path / "copy.mcap")) == list(iter_bag_messages(recorded))


def test_a_damaged_chunk_is_skipped_and_the_messages_after_it_kept(recorded, tmp_path):
    """A chunk whose zstd data is overwritten (a bad disk block), the file cut short after it. (The first chunk
    holds the schemas and channels: lost with it, nothing after it could be read by anyone.)"""
    whole = chunked(recorded, tmp_path / "whole.mcap", "ZSTD")
    data = bytearray(whole.read_bytes())
    second = chunk_offsets(data)[1]
    data[second + 200: second + 400] = bytes(200)
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data[: int(0.8 * len(data))]))
    kept = recover_mcap(broken, tmp_path / "recovered.mcap")
    assert kept.damaged == 1
    expected = list(iter_bag_messages(whole))
    recovered = list(iter_bag_messages(tmp_path / "recovered.mcap"))
    lost = len(expected) - len(recovered)
    assert 0 < lost < 0.3 * len(expected)
    assert set(recovered) <= set(expected)


def test_a_chunk_that_says_it_unpacks_to_a_terabyte_is_skipped(recorded, tmp_path):
    """The recovery unpacks within the chunk reader's bound (2**30 bytes), however a chunk states its size."""
    whole = chunked(recorded, tmp_path / "whole.mcap", "ZSTD")
    data = bytearray(whole.read_bytes())
    struct.pack_into("<Q", data, chunk_offsets(data)[1] + 9 + 16, 2**40)  # the chunk's uncompressed size
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data[:-100]))
    kept = recover_mcap(broken, tmp_path / "recovered.mcap")
    assert kept.damaged == 1 and kept.messages > 0.9 * len(list(iter_bag_messages(whole)))


def test_a_bag_folder_its_recorder_left_without_metadata_says_what_to_do(recorded, tmp_path):
    """rosbag2 writes metadata.yaml when it stops: a recorder that crashed leaves a folder with the MCAP only."""
    folder = tmp_path / "rosbag2_2026_12_24-10_00_00"
    folder.mkdir()
    cut(recorded, folder / "rosbag2_2026_12_24-10_00_00_0.mcap", 0.5)
    with pytest.raises(InputDataError, match=r"rosbag2_2026_12_24-10_00_00: its storage file "
                                             r"rosbag2_2026_12_24-10_00_00_0\.mcap ends before its footer"):
        read_recording(folder)
    assert recover_mcap(folder, tmp_path / "recovered.mcap").messages > 0


def test_the_command_says_what_it_kept_and_refuses_what_it_cannot_do(recorded, tmp_path):
    broken = cut(recorded, tmp_path / "cut.mcap", 0.5)
    result = ncd_here("recover-bag", broken, "-o", tmp_path / "recovered.mcap")
    assert result.returncode == 0, result.stderr
    assert "messages (/joint_states " in result.stdout and "cut short inside the chunk at byte" in result.stdout
    assert_one_line_exit_2(ncd_here("recover-bag", broken, "-o", tmp_path / "recovered.mcap"), "already exists")
    assert_one_line_exit_2(ncd_here("recover-bag", broken, "-o", tmp_path / "recovered.bag"), "name it *.mcap")
    (tmp_path / "not.mcap").write_bytes(b"%PDF-1.4 not an mcap file")
    assert_one_line_exit_2(ncd_here("recover-bag", tmp_path / "not.mcap", "-o", tmp_path / "x.mcap"),
                           "not an MCAP file")
    cut(recorded, tmp_path / "header_only.mcap", 30 / recorded.stat().st_size)
    assert_one_line_exit_2(ncd_here("recover-bag", tmp_path / "header_only.mcap", "-o", tmp_path / "x.mcap"),
                           "no whole message to recover")
    assert not (tmp_path / "x.mcap").exists() and not list(tmp_path.glob(".x.mcap*"))


def test_the_copy_is_never_written_into_a_bag_folder_even_with_force(recorded, tmp_path):
    """`-o other_bag/other_bag_0.mcap --force` replaced another bag's data and exited 0, leaving its metadata to
    describe a file it no longer matched; the folder a crashed recorder left (an MCAP, no metadata) took the copy
    beside the file being read, or over it."""
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    data = cut(recorded, crashed / "crashed_0.mcap", 0.5)
    other = recorded.parent  # a whole bag: metadata.yaml and its MCAP
    before = {path: path.read_bytes() for folder in (crashed, other) for path in folder.iterdir()}
    assert_one_line_exit_2(ncd_here("recover-bag", crashed, "-o", data, "--force"), "inside the input bag",
                           str(crashed))
    assert_one_line_exit_2(ncd_here("recover-bag", crashed, "-o", crashed / "fixed.mcap"), "inside the input bag")
    assert_one_line_exit_2(ncd_here("recover-bag", crashed, "-o", recorded, "--force"), "inside the bag folder",
                           str(other))
    assert {path: path.read_bytes() for folder in (crashed, other) for path in folder.iterdir()} == before
    assert ncd_here("recover-bag", crashed, "-o", tmp_path / "fixed.mcap").returncode == 0


def test_a_message_compressed_recording_cut_short_is_recovered_as_a_plain_bag(recorded, tmp_path):
    """rosbag2 compressed each message (`--compression-mode message`); the crashed recorder wrote no metadata.yaml
    saying so: the copy held zstd frames that no reader took ("Invalid or unsupported CDR encapsulation")."""
    import zstandard

    packed = tmp_path / "packed.mcap"
    copy_mcap(recorded, packed, message=zstandard.compress, chunk_size=16_384)
    kept = recover_mcap(cut(packed, tmp_path / "cut.mcap", 0.5), tmp_path / "recovered.mcap")
    recovered = list(iter_bag_messages(tmp_path / "recovered.mcap"))
    assert len(recovered) == kept.messages > 0
    assert recovered == list(iter_bag_messages(recorded))[: len(recovered)]


def test_a_damaged_record_length_ends_the_recovery_there_keeping_what_came_before(recorded, tmp_path):
    """A record whose length says more than 2**30 bytes ended the recovery with nothing (exit 2), even when every
    message came before it (here: the first record of the summary)."""
    data = bytearray(recorded.read_bytes())
    summary_start = struct.unpack_from("<Q", data, len(data) - len(MAGIC) - 8 - 4 - 8)[0]  # the footer's field
    struct.pack_into("<Q", data, summary_start + 1, 2**40)
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(bytes(data))
    kept = recover_mcap(broken, tmp_path / "recovered.mcap")
    assert kept.ended.startswith(f"damaged at byte {summary_start}: a record")
    assert list(iter_bag_messages(tmp_path / "recovered.mcap")) == list(iter_bag_messages(recorded))


def test_the_zeros_after_what_a_partial_chunk_unpacked_to_are_no_records():
    """A zstd chunk cut short unpacks as far as its data goes; a chunk of zeros claiming 2**30 bytes took 134 s
    and 2.1 GB, walking 119 million empty "records" of opcode 0."""
    from ncd_ros.data.mcap_scan import PartialChunk, chunk_records

    record = struct.pack("<BQ", 0x0C, 3) + b"abc"  # a metadata record, then zeros
    data, records = chunk_records(PartialChunk("", 10**6, record + bytes(10**5)), 0)
    assert [(opcode, data[start:end]) for opcode, start, end in records] == [(0x0C, b"abc")]
