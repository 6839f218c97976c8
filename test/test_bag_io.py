"""Bags: dev CSVs round-trip through MCAP and sqlite3; JointState by name; clear errors; atomic writes."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import copy_mcap
from mcap.writer import CompressionType

from ncd_ros.data.bag_io import (
    TYPESTORE,
    Bool,
    JointState,
    bag_summary,
    import_walking_csv,
    iter_bag_messages,
    load_recording,
    make_header,
    read_recording,
    write_bag,
    write_recording_bag,
)
from ncd_ros.data.bag_stream import SequentialReadWarning
from ncd_ros.data.recording import JointSeries
from ncd_ros.data.walking_csv import read_walking_table
from ncd_ros.errors import InputDataError, NcdError
from ncd_ros.vocabulary import JOINT_NAMES, seconds_to_ns

DEV_FILES = ["moore2015_s15_pre", "moore2015_s15_post"]
EMPTY = np.zeros(0)


def joint_state(stamp, names, positions, velocity=EMPTY, stamped=True):
    return JointState(header=make_header(stamp if stamped else 0.0), name=list(names),
                      position=np.asarray(positions, dtype=np.float64),
                      velocity=np.asarray(velocity, dtype=np.float64), effort=EMPTY)


def joint_bag(path, states, topic="/joint_states", storage="mcap"):
    return write_bag(path, [(topic, state, seconds_to_ns(0.01 * n)) for n, state in enumerate(states)],
                     storage=storage)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("name", DEV_FILES)
def test_dev_csv_round_trip(walking_dir, tmp_path, name, storage):
    table = read_walking_table(walking_dir / f"{name}.csv")
    bag = import_walking_csv(table.path, tmp_path / name, storage=storage)
    recording = read_recording(bag)
    np.testing.assert_array_equal(recording.joints.positions, table.joints.positions)
    np.testing.assert_allclose(recording.joints.stamps, table.joints.stamps, rtol=0, atol=1e-9)
    assert recording.joints.velocities is None
    # The CSV's truth is the plain 50 N rule (test_truth); the bag's, from WrenchStamped, must be the same events,
    # timed between samples from the force as well.
    expected = table.truth().events
    for side in table.force:
        for name in (f"{side}_heel_strike", f"{side}_toe_off"):
            assert expected[name].size > 30
            np.testing.assert_allclose(recording.truth.events[name], expected[name], rtol=0, atol=1e-9)
        off_grid = np.abs(expected[f"{side}_heel_strike"] - np.round(expected[f"{side}_heel_strike"], 2)) > 1e-4
        assert np.any(off_grid)  # Moore is on a 10 ms grid; the crossings are not


def test_bare_storage_files_and_csv_dispatch(walking_dir, tmp_path):
    csv_path = walking_dir / "moore2015_s15_post.csv"
    from_csv = load_recording(csv_path)
    for storage, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        bag = import_walking_csv(csv_path, tmp_path / storage, storage=storage)
        from_file = load_recording(bag / f"{storage}{suffix}")
        np.testing.assert_array_equal(from_file.joints.positions, from_csv.joints.positions)
        assert from_file.truth.events["left_toe_off"].size == from_csv.truth.events["left_toe_off"].size


def test_joints_shuffled_and_extra_joints_are_read_by_name(tmp_path):
    names = ["ankle", "right_knee", "left_hip", "right_hip", "waist", "left_knee"]
    values = {"left_hip": 1.0, "left_knee": 2.0, "right_hip": 3.0, "right_knee": 4.0, "ankle": 9.0, "waist": 8.0}
    states = []
    for n in range(5):
        order = names[n:] + names[:n]  # the order changes from message to message
        states.append(joint_state(0.01 * n, order, [values[j] + n for j in order], [10 * values[j] for j in order]))
    recording = read_recording(joint_bag(tmp_path / "b", states))
    assert recording.joints.joint_names == JOINT_NAMES
    np.testing.assert_array_equal(recording.joints.positions[3], [4.0, 5.0, 6.0, 7.0])
    np.testing.assert_array_equal(recording.joints.velocities[0], [10.0, 20.0, 30.0, 40.0])
    assert recording.truth is None
    custom = read_recording(tmp_path / "b", joint_names=("waist", "ankle"))
    np.testing.assert_array_equal(custom.joints.positions[0], [8.0, 9.0])


def test_custom_topic_and_names_round_trip(tmp_path):
    joints = JointSeries(np.array([0.5, 0.6, 0.7]), ("hip", "knee"), np.arange(6.0).reshape(3, 2),
                         efforts=np.ones((3, 2)))
    write_recording_bag(joints, tmp_path / "b", joint_topic="/exo/joints", storage="sqlite3")
    recording = read_recording(tmp_path / "b", joint_topic="/exo/joints", joint_names=("knee", "hip"))
    np.testing.assert_array_equal(recording.joints.positions[:, 0], [1.0, 3.0, 5.0])
    np.testing.assert_array_equal(recording.joints.efforts, np.ones((3, 2)))


def test_missing_joint_names_joint_topic_and_present_names(tmp_path):
    bag = joint_bag(tmp_path / "b", [joint_state(0.0, ["left_hip", "left_knee", "right_hip"], [1, 2, 3])])
    with pytest.raises(InputDataError) as caught:
        read_recording(bag)
    message = str(caught.value)
    assert "right_knee" in message and "/joint_states" in message and "left_hip, left_knee, right_hip" in message


def test_a_joint_named_twice_is_refused_as_the_node_refuses_it(tmp_path):
    """Offline, the first of the two values was taken, while the node rejects the message: the offline score was
    of samples the robot never gets."""
    states = [*(joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(5)),
              *(joint_state(0.01 * n, [*JOINT_NAMES, "left_knee"], [1, 2, 3, 4, 5]) for n in range(5, 10))]
    with pytest.raises(InputDataError, match=r"/joint_states: joint left_knee named twice at t=0\.050000 s"):
        read_recording(joint_bag(tmp_path / "b", states))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_stamp_with_a_nanosec_of_a_second_or_more_is_refused_as_the_node_refuses_it(tmp_path, storage):
    """sec - 1, nanosec + 1e9 reads as the same seconds, so it was accepted offline; the node rejects it."""
    states = [joint_state(1.0 + 0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(10)]
    stamp = states[6].header.stamp
    stamp.sec, stamp.nanosec = stamp.sec - 1, stamp.nanosec + 1_000_000_000
    with pytest.raises(InputDataError, match=r"/joint_states: a header.stamp with nanosec of 1e9 or more \(logged at "
                                             r"0\.060000 s\): not a time"):
        read_recording(joint_bag(tmp_path / "b", states, storage=storage))


@pytest.mark.parametrize("damage", ["says compressed", "nested deep"])
def test_a_metadata_yaml_that_lies_or_nests_deep_is_one_clear_error(tmp_path, damage):
    """A ZstdError or a RecursionError traceback (exit 1) before; in `ncd benchmark --data` it stopped the run."""
    import re

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(10)])
    metadata = bag / "metadata.yaml"
    if damage == "says compressed":
        text = re.sub(r"compression_mode: .*", "compression_mode: FILE", metadata.read_text())
        metadata.write_text(re.sub(r"compression_format: .*", "compression_format: zstd", text))
    else:
        metadata.write_text("rosbag2_bagfile_information: " + "[" * 100_000 + "]" * 100_000)
    refusal = (r"b\.mcap: Unable to decompress Zstandard data: Unknown frame descriptor" if damage == "says compressed"
               else r"metadata\.yaml: (ScannerError: while increasing flow level / exceeded maximum nesting depth|"
                    r"RecursionError: )")  # libyaml's limit, or the pure-Python loader's
    with pytest.raises(InputDataError, match=rf"not a readable rosbag2 bag \({refusal}"):
        read_recording(bag)


@pytest.mark.parametrize(("damage", "named"), [
    (("\n  message_count: ", "\n  message_count: null\n  old_count: "), "message_count is no whole number"),
    (("      name: ", "      name: 7\n      old_name: "), "topic 0: name is no text"),
    (("  files:", "  files: x\n  old_files:"), "files is no list of mappings")])
def test_a_metadata_yaml_field_of_the_wrong_type_is_named_not_a_traceback(tmp_path, damage, named):
    """A null count, a numeric topic name or text for `files` ended `ncd bag-info` / `evaluate` in a TypeError or
    an AttributeError inside the reader (exit 1)."""
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(10)])
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace(*damage, 1))
    for read in (read_recording, bag_summary):
        with pytest.raises(InputDataError, match=rf"not a readable rosbag2 bag \(metadata\.yaml: TypeError: {named}"):
            read(bag)


def file_compressed(bag):
    """What `ros2 bag record --compression-mode file --compression-format zstd` writes: each storage file zstd."""
    import re

    import zstandard

    plain = next(bag.glob("*.mcap"))
    packed = plain.with_name(plain.name + ".zstd")
    packed.write_bytes(zstandard.ZstdCompressor().compress(plain.read_bytes()))
    plain.unlink()
    metadata = bag / "metadata.yaml"
    text = re.sub(r"compression_mode: .*", "compression_mode: FILE", metadata.read_text())
    text = re.sub(r"compression_format: .*", "compression_format: zstd", text)
    metadata.write_text(text.replace(plain.name, packed.name))
    return packed


def test_a_file_compressed_bag_reads_unless_it_would_unpack_beyond_the_free_space(tmp_path, monkeypatch):
    """rosbags unpacks such a bag whole into the temporary folder first: a 64 kB file of zeros took 2 GB there
    (and any size more with a larger file) before it was refused as no bag."""
    from ncd_ros.data import bag_io

    states = [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(200)]
    bag = joint_bag(tmp_path / "b", states)
    packed = file_compressed(bag)
    assert len(read_recording(bag).joints) == 200  # unpacked by rosbags, as rosbag2 writes such bags
    assert bag_io.bag_summary(bag)["window_reads"] == "MCAP chunk index"  # the unpacked file's
    monkeypatch.setattr(bag_io, "_unpack_budget", lambda: packed.stat().st_size)
    with pytest.raises(InputDataError, match=r"b: its zstd-compressed files unpack to more than the 0\.0 GiB the "
                                             r"temporary folder can spare"):
        read_recording(bag)


@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")  # the one without index
@pytest.mark.parametrize("index", ["indexed", "without index"])
def test_a_file_compressed_bags_chunks_unpack_within_the_bound_of_any_other(tmp_path, monkeypatch, index):
    """rosbags read the unpacked files itself, each compressed chunk unpacked whole: an MCAP without index holding
    a chunk of 16 GB of zeros, file-compressed, took ... (reliability.md). The bound is lowered here so that the
    bag's own chunks exceed it."""
    from mcap.writer import IndexType

    from ncd_ros.data import mcap_scan

    states = [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(200)]
    bag = joint_bag(tmp_path / "b", states)
    written = next(bag.glob("*.mcap"))  # rosbags writes its chunks uncompressed: copied with zstd chunks
    options = {"index_types": IndexType.NONE, "use_summary_offsets": False} if index == "without index" else {}
    copy_mcap(written.rename(tmp_path / "written.mcap"), written, **options)
    file_compressed(bag)
    expected = read_recording(bag)
    np.testing.assert_array_equal(expected.joints.positions, np.tile([1.0, 2, 3, 4], (200, 1)))
    monkeypatch.setattr(mcap_scan, "MAX_CHUNK_BYTES", 2**12)  # above the compressed chunk, below its records
    for read in (read_recording, lambda path: list(iter_bag_messages(path))):
        with pytest.raises(InputDataError, match=r"b: damaged bag \(error: chunk at byte \d+ says it unpacks to "
                                                 r"\d+ bytes, more than the 4096 a compressed chunk may"):
            read(bag)


def chunk_record(stated_size, payload, compression="zstd", packed=None):
    """An MCAP chunk record holding ``payload`` packed (zstd, unless ``packed`` is given) that says it unpacks to
    ``stated_size`` bytes."""
    import struct

    import zstandard

    packed = zstandard.ZstdCompressor().compress(payload) if packed is None else packed
    body = struct.pack("<QQQI", 0, 1, stated_size, 0) + struct.pack("<I", len(compression)) + compression.encode() \
        + struct.pack("<Q", len(packed)) + packed
    return struct.pack("<BQ", 6, len(body)) + body


def after_header(file, records):
    """``file`` (an MCAP file without chunk index: no offsets to move) with ``records`` right after its header."""
    import struct

    data = file.read_bytes()
    at = 8 + 9 + struct.unpack_from("<Q", data, 9)[0]
    file.write_bytes(data[:at] + records + data[at:])


def with_chunk(file, stated_size, payload):
    after_header(file, chunk_record(stated_size, payload))


def unindexed(bag, **summary):
    """The bag's MCAP file rewritten without chunk index (and, unless ``summary`` says what to keep, no summary):
    a file rosbags walks when it opens it."""
    from mcap.writer import IndexType

    written = next(bag.glob("*.mcap"))
    options = {"use_statistics": False, "repeat_schemas": False, "repeat_channels": False, **summary}
    copy_mcap(written.rename(bag.parent / "written.mcap"), written, index_types=IndexType.NONE,
              use_summary_offsets=False, **options)
    return written


@pytest.mark.parametrize("compression", ["none", "file"])
@pytest.mark.parametrize(("stated", "holds", "refusal"), [
    (2**40, 1000, r"chunk at byte 33 says it unpacks to 1099511627776 bytes, more than the 1073741824 a compressed "
                  r"chunk may \(re-chunk the bag"),
    (1000, 10**6, r"zstd chunk at byte 33 says it unpacks to 1000000 bytes, more than the 1000 bytes its index "
                  r"says")],
    ids=["states 1 TiB", "holds more than it states"])
def test_a_chunk_beyond_its_bounds_is_refused_before_rosbags_opens_the_file(tmp_path, compression, stated, holds,
                                                                            refusal):
    """rosbags walks an MCAP file without summary when it opens it, unpacking every chunk whole whatever it states
    or holds: a 526 kB bag holding a chunk of 4 GB of zeros took 393 s and 8.5 GB (reliability.md)."""
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    with_chunk(unindexed(bag), stated, bytes(holds))
    if compression == "file":
        file_compressed(bag)
    for read in (read_recording, lambda path: list(iter_bag_messages(path))):
        with pytest.raises(InputDataError, match=rf"b: damaged bag \(error: {refusal}"):
            read(bag)


BOMB = r"chunk at byte {} says it unpacks to 1099511627776 bytes, more than the 1073741824 a compressed chunk may"


def test_a_chunk_after_a_footer_record_inside_the_data_is_checked_as_rosbags_walks_on_to_it(tmp_path):
    """The check stopped at the first footer record; rosbags walks every record up to the summary (or the file's
    own footer), and unpacked the chunk after it whole."""
    import struct

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    after_header(unindexed(bag), struct.pack("<BQ", 2, 20) + bytes(20) + chunk_record(2**40, bytes(1000)))
    with pytest.raises(InputDataError, match=r"b: damaged bag \(error: " + BOMB.format(33 + 29)):
        read_recording(bag)


def test_a_summary_rosbags_stops_reading_early_has_the_file_checked_as_rosbags_walks_it(tmp_path):
    """rosbags reads a summary up to its first summary offset record: one put first leaves it no schemas and no
    chunk index, and it walks the file; mcap's get_summary read on to the schemas and statistics, and the check
    took it for a file rosbags does not walk."""
    import struct

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    written = unindexed(bag, use_statistics=True, repeat_schemas=True, repeat_channels=True)
    chunk = chunk_record(2**40, bytes(1000))
    data = written.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    assert summary_start > 0 and data[summary_start] == 3  # the summary the writer wrote: schemas first
    summary_offset = struct.pack("<BQBQQ", 0x0E, 17, 3, summary_start + 26 + len(chunk), 0)
    moved = data[:-8 - 20] + struct.pack("<QQI", summary_start + len(chunk), 0, 0) + data[-8:]
    written.write_bytes(moved[:summary_start] + summary_offset + moved[summary_start:])
    after_header(written, chunk)
    with pytest.raises(InputDataError, match=r"b: damaged bag \(error: " + BOMB.format(33)):
        read_recording(bag)


@pytest.mark.parametrize("hidden", ["a summary record", "inside a record mcap parses past its end"])
def test_a_chunk_record_in_the_summary_is_never_unpacked(tmp_path, monkeypatch, hidden):
    """mcap's get_summary unpacks a chunk record it finds in the summary, whole, whatever it says (a 1 GiB chunk of
    zeros there: 320 s, 1.19 GB), also one it lands on inside another record, having parsed a record on past its
    length (a review's). The summary is read here record by record, each from exactly its bytes: the file reads
    by its index."""
    import struct
    import warnings

    import zstandard

    def unpacked_by_mcap(*args, **kwargs):
        raise AssertionError("mcap unpacked a chunk")

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [n, 2, 3, 4]) for n in range(20)])
    written = next(bag.glob("*.mcap"))
    copy_mcap(written.rename(tmp_path / "written.mcap"), written)  # zstd chunks, a chunk index, a summary
    expected = read_recording(bag)
    data = written.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 20)[0]
    chunk = chunk_record(2**16, bytes(2**16))
    if hidden == "a summary record":
        inserted = chunk
    else:  # a metadata index whose name, 9 bytes long, is the head of the next record: mcap lands in its body
        filler = 9
        while max(struct.pack("<Q", len(chunk) + filler)) >= 0x80:  # the name must be UTF-8 for mcap to go on
            filler += 1
        unknown = struct.pack("<BQ", 0x10, len(chunk) + filler) + chunk + struct.pack("<BQ", 0x10, filler - 9) \
            + bytes(filler - 9)
        inserted = struct.pack("<BQ", 0x0D, 20) + struct.pack("<QQI", 0, 0, 9) + unknown
    tail = data[summary_start:-8 - 20] + struct.pack("<QQI", summary_start, 0, 0) + data[-8:]
    written.write_bytes(data[:summary_start] + inserted + tail)
    monkeypatch.setattr(zstandard, "decompress", unpacked_by_mcap)  # what mcap unpacks a chunk with
    with warnings.catch_warnings():
        warnings.simplefilter("error", SequentialReadWarning)  # read by its index
        np.testing.assert_array_equal(read_recording(bag).joints.positions, expected.joints.positions)


def test_a_metadata_yaml_this_reader_cannot_parse_is_refused_not_left_to_rosbags(tmp_path):
    """rosbags parses metadata.yaml with another YAML library: a line that it takes and libyaml does not (a lone
    surrogate) left the storage files unchecked, and rosbags walked the file, unpacking its chunks whole."""
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    with_chunk(unindexed(bag), 2**40, bytes(1000))
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text() + 'note: "\\ud800"\n')
    with pytest.raises(InputDataError, match=r"b: not a readable rosbag2 bag \(metadata\.yaml: \w+Error: "):
        read_recording(bag)


@pytest.mark.parametrize(("damage", "refusal"), [
    ("aliases", r"not a readable rosbag2 bag \(metadata\.yaml: TypeError: storage_identifier is no text\)"),
    ("missing", r"its storage file gone\.mcap \(listed in metadata\.yaml\) is missing")])
def test_a_metadata_yaml_with_nested_aliases_or_a_missing_file_is_refused_before_reading(tmp_path, damage, refusal):
    """Nested YAML aliases as the storage id were spelt out by str(), exponentially (8 levels of a 1.2 kB file:
    31.5 s, 706 MB); a missing storage file was left to rosbags to name."""
    import re

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    metadata = bag / "metadata.yaml"
    if damage == "aliases":
        laughs = "".join(f"  - &l{level} [*l{level - 1}, *l{level - 1}, *l{level - 1}]\n" for level in range(1, 4))
        text = re.sub(r"storage_identifier: .*", "storage_identifier: *l3", metadata.read_text())
        metadata.write_text("laughs:\n  - &l0 [ha, ha]\n" + laughs + text)
    else:
        metadata.write_text(re.sub(r"- b\.mcap", "- gone.mcap", metadata.read_text()))
    with pytest.raises(InputDataError, match=refusal):
        read_recording(bag)


def test_a_record_beyond_the_bound_before_a_chunk_does_not_end_the_check(tmp_path, monkeypatch):
    """The check stopped at a record that said it held more than the bound (as at a cut); rosbags steps over any
    record by its length, and unpacked the chunk after it whole. The bound is lowered here to keep the file small."""
    import struct

    from ncd_ros.data import mcap_scan

    monkeypatch.setattr(mcap_scan, "MAX_CHUNK_BYTES", 2**12)
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    big = struct.pack("<BQ", 5, 2**12 + 64) + bytes(2**12 + 64)  # a message record of zeros (channel 0)
    after_header(unindexed(bag), big + chunk_record(2**40, bytes(1000)))
    with pytest.raises(InputDataError, match=rf"b: damaged bag \(error: chunk at byte {33 + len(big)} says it "
                                             r"unpacks to 1099511627776 bytes, more than the 4096"):
        read_recording(bag)


@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")  # the files without summary
def test_a_walked_chunk_of_zeros_or_a_walk_of_too_many_records_is_refused(tmp_path, monkeypatch):
    """A chunk within the bound passed the check, and rosbags stepped through it: 1 GiB of zeros is 119 million
    empty "records" to it (91 s, a review's), and any number of such chunks could follow. The bound on the
    records of a walk is lowered here to 50."""
    from ncd_ros.data import mcap_scan

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    with_chunk(unindexed(bag), 2**16, bytes(2**16))
    with pytest.raises(InputDataError, match=r"b: damaged bag \(error: chunk at byte 33: a record runs past its end, "
                                             r"or is no MCAP record\)"):
        read_recording(bag)
    many = joint_bag(tmp_path / "many", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(100)])
    unindexed(many)
    assert len(read_recording(many).joints) == 100
    monkeypatch.setattr(mcap_scan, "MAX_WALKED_RECORDS", 50)
    with pytest.raises(InputDataError, match=r"many: damaged bag \(error: more than 50 records \(at byte \d+\) in a "
                                             r"file without a summary .*`ncd recover-bag` writes a copy with one"):
        read_recording(many)


def test_a_walk_unpacking_more_than_its_bound_in_all_is_refused(tmp_path, monkeypatch):
    """Each chunk within the bound, one record each: any number of them passed the check, and rosbags and the
    reader unpacked each whole again (20 chunks of 1 GiB in a 660 kB file: 86 s, 2.26 GB, a review's). The bound
    is lowered here to two of the three chunks."""
    import struct

    from ncd_ros.data import mcap_scan

    monkeypatch.setattr(mcap_scan, "MAX_WALKED_BYTES", 2 * 2**16)
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    one_record = struct.pack("<BQ", 7, 2**16 - 9) + bytes(2**16 - 9)  # a message index record of zeros
    chunk = chunk_record(2**16, one_record)
    after_header(unindexed(bag), chunk * 3)
    with pytest.raises(InputDataError, match=rf"b: damaged bag \(error: chunks unpacking to more than 131072 bytes "
                                             rf"\(at byte {33 + 2 * len(chunk)}\) in a file without a summary"):
        read_recording(bag)


def recompressed(file, pack):
    """``file`` (an MCAP file without index and with uncompressed chunks) with each chunk's records packed by
    ``pack`` instead (zstd)."""
    import struct

    data, out, position = file.read_bytes(), bytearray(), 8
    out += data[:8]
    while position < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, position)
        body = data[position + 9: position + 9 + length]
        if opcode == 6:
            start, end, size, crc, name_length = struct.unpack_from("<QQQII", body)
            records = body[32 + name_length + 8:]
            body = struct.pack("<QQQI", start, end, size, crc) + struct.pack("<I", 4) + b"zstd" \
                + struct.pack("<Q", len(packed := pack(records))) + packed
        out += struct.pack("<BQ", opcode, len(body)) + body
        position += 9 + length
    file.write_bytes(bytes(out + data[-8:]))


@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")
def test_a_chunk_of_two_zstd_frames_reads_as_rosbags_reads_it(tmp_path):
    """rosbags unpacks every frame of a chunk; only the first was, and the bag was refused as damaged."""
    import zstandard

    def two_frames(records):
        half = len(records) // 2
        return zstandard.compress(records[:half]) + zstandard.compress(records[half:])

    states = [joint_state(0.01 * n, JOINT_NAMES, [n, 2, 3, 4]) for n in range(200)]
    bag = joint_bag(tmp_path / "b", states)
    expected = read_recording(bag)
    recompressed(unindexed(bag, compression=CompressionType.NONE), two_frames)
    np.testing.assert_array_equal(read_recording(bag).joints.positions, expected.joints.positions)


@pytest.mark.parametrize(("header", "refusal"), [
    (b"\x02\x00\x00\x00\xff\xfe", r"chunk at byte 33: its header is damaged"),
    (b"\x04\x00\x00\x00zstd", r"chunk at byte 33: its header is damaged"),
    (b"\x04\x00\x00\x00zstd\x0a\x00\x00\x00", r"chunk at byte 33: its header is damaged"),
    (b"\x03\x00\x00\x00bz2" + bytes(8),
     r"chunk at byte 33: unsupported compression 'bz2' \(MCAP's are zstd and lz4\)")],
    ids=["name not UTF-8", "cut after the name", "cut inside the length", "bz2"])
def test_a_chunk_with_a_damaged_header_is_a_damaged_bag(tmp_path, header, refusal):
    """A UnicodeDecodeError, mcap's EndOfFile or a bare struct.error traceback; an unsupported compression named
    no bag."""
    import struct

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    body = struct.pack("<QQQI", 0, 1, 10, 0) + header  # times, size, CRC, then the compression's name and length
    after_header(unindexed(bag), struct.pack("<BQ", 6, len(body)) + body)
    with pytest.raises(InputDataError, match=rf"b: damaged bag \(error: {refusal}\)"):
        read_recording(bag)


def test_a_file_compressed_bag_read_sequentially_is_named_by_its_own_file_once(tmp_path):
    """The warning named the temporary copy (a new one each read) and came at every read."""
    import warnings

    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(20)])
    unindexed(bag)
    file_compressed(bag)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        read_recording(bag)
        read_recording(bag)
    said = [str(warning.message) for warning in caught if warning.category is SequentialReadWarning]
    assert said == [f"{bag / 'b.mcap.zstd'}: no usable MCAP chunk index (none, or chunks that overlap in time): "
                    "reading it sequentially (slow for long recordings)"]


@pytest.mark.parametrize(("cut", "refusal"), [("end", "its zstd data ends inside a frame"),
                                              ("all", "no zstd data")])
def test_a_file_compressed_bag_cut_short_says_so(tmp_path, cut, refusal):
    """The unpacking stopped where the file did without a word, and the copy was read as the bag."""
    bag = joint_bag(tmp_path / "b", [joint_state(0.01 * n, JOINT_NAMES, [1, 2, 3, 4]) for n in range(200)])
    packed = file_compressed(bag)
    packed.write_bytes(packed.read_bytes()[:-100] if cut == "end" else b"")
    with pytest.raises(InputDataError, match=rf"b: not a readable rosbag2 bag \(b\.mcap\.zstd: {refusal}\)"):
        read_recording(bag)


def message_compressed_bag(path, messages, storage):
    """What `ros2 bag record --compression-mode message --compression-format zstd` writes: every message zstd."""
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    from ncd_ros.data.bag_io import BAG_VERSION, STORAGES

    writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        connection = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=TYPESTORE)
        for log_time_ns, message in messages:
            writer.write(connection, log_time_ns, message if isinstance(message, bytes)
                         else TYPESTORE.serialize_cdr(message, JointState.__msgtype__))
    return path


def states_at(stamps):
    return [(seconds_to_ns(t), joint_state(t, JOINT_NAMES, [t, 1 + t, 2 + t, 3 + t])) for t in stamps]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_message_compressed_bag_reads_by_its_index_as_the_plain_bag_does(tmp_path, storage):
    """rosbags read such a bag sequentially, unpacking each message whole (see the next test)."""
    from ncd_ros.data.bag_io import bag_summary

    states = states_at(0.01 * np.arange(300))
    plain = write_bag(tmp_path / "plain", [("/joint_states", state, t) for t, state in states], storage=storage)
    packed = message_compressed_bag(tmp_path / "packed", states, storage)
    expected, got = read_recording(plain), read_recording(packed)
    np.testing.assert_array_equal(got.joints.positions, expected.joints.positions)
    np.testing.assert_array_equal(got.joints.stamps, expected.joints.stamps)
    window = load_recording(packed, start=1.0, duration=0.5)
    np.testing.assert_array_equal(window.joints.stamps, expected.joints.stamps[100:150])
    assert bag_summary(packed)["window_reads"] == bag_summary(plain)["window_reads"] != "sequential (no index)"
    assert list(iter_bag_messages(packed)) == list(iter_bag_messages(plain))


def test_a_split_message_compressed_bag_reads_file_after_file(tmp_path):
    import yaml

    states = states_at(0.01 * np.arange(200))
    bag = message_compressed_bag(tmp_path / "b", states[:120], "sqlite3")
    second = message_compressed_bag(tmp_path / "second", states[120:], "sqlite3")
    (second / "second.db3").rename(bag / "b_1.db3")
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())
    info = metadata["rosbag2_bagfile_information"]
    info["relative_file_paths"].append("b_1.db3")
    info["message_count"] = info["topics_with_message_count"][0]["message_count"] = 200
    info["duration"]["nanoseconds"] = seconds_to_ns(1.99)
    (bag / "metadata.yaml").write_text(yaml.safe_dump(metadata))
    plain = write_bag(tmp_path / "plain", [("/joint_states", state, t) for t, state in states], storage="sqlite3")
    np.testing.assert_array_equal(read_recording(bag).joints.positions, read_recording(plain).joints.positions)
    assert [message[2] for message in iter_bag_messages(bag)] == [t for t, _ in states]


@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")  # the one without index
@pytest.mark.parametrize("storage", ["mcap", "mcap without index", "sqlite3"])
def test_a_message_that_unpacks_beyond_its_bound_is_refused_as_it_is_unpacked(tmp_path, storage, monkeypatch):
    """rosbags unpacked each message whole: a 582 kB sqlite3 bag holding one zstd message of 16 GB of zeros asked
    for the 16 GB (a MemoryError after 22 s at 7.5 GB under an 8 GB limit; the OOM killer's choice without one).
    The bound is lowered here so that the test unpacks megabytes, not the 256 MB it is."""
    from mcap.writer import IndexType

    from ncd_ros.data import bag_stream

    monkeypatch.setattr(bag_stream, "MAX_MESSAGE_BYTES", 2**20)
    bomb = bytes(2**22)  # zeros, which zstd packs 1000-fold
    bag = message_compressed_bag(tmp_path / "b", [*states_at([0.0, 0.01]), (seconds_to_ns(0.02), bomb)],
                                 storage.split()[0])
    if storage == "mcap without index":  # read from its start, as one with chunks that overlap in time is
        indexed = bag / "b.mcap"
        copy_mcap(indexed.rename(tmp_path / "indexed.mcap"), indexed, index_types=IndexType.NONE,
                  use_summary_offsets=False)
    where = (r"messages row 3 of b\.db3" if storage == "sqlite3"
             else r"the message logged at 0\.020000 s on /joint_states( \(chunk at byte \d+\))?")
    for read in (read_recording, lambda path: list(iter_bag_messages(path))):
        with pytest.raises(InputDataError, match=rf"b: damaged bag \(error: {where} says it unpacks to 4194304 bytes, "
                                                 r"more than the 1048576 bytes a message may\)"):
            read(bag)


@pytest.mark.parametrize("damage", ["truncated", "not zstd", "65 frames"])
def test_a_damaged_compressed_message_is_a_damaged_bag(tmp_path, damage):
    """65 frames: each frame after the first cost a copy of the rest of the message (300,000 empty frames, 2.6 MB,
    took 24.6 s); rosbag2 writes one."""
    import sqlite3

    import zstandard

    bag = message_compressed_bag(tmp_path / "b", states_at(0.01 * np.arange(10)), "sqlite3")
    with sqlite3.connect(bag / "b.db3") as connection:
        if damage == "65 frames":
            frames = b"".join(zstandard.ZstdCompressor().compress(b"\x00") for _ in range(65))
            connection.execute("UPDATE messages SET data = ? WHERE id = 5", (frames,))
        else:
            connection.execute("UPDATE messages SET data = " + ("substr(data, 1, length(data) - 4)"
                                                                if damage == "truncated" else "x'0102030405'")
                               + " WHERE id = 5")
    expected = {"truncated": ": its zstd data ends inside a frame",
                "not zstd": ": Unable to decompress Zstandard data: Unknown frame descriptor",
                "65 frames": " holds more than 64 zstd frames"}[damage]
    with pytest.raises(InputDataError, match=r"b: damaged bag \(error: messages row 5 of b\.db3" + expected):
        read_recording(bag)


@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")
def test_an_mcap_without_index_whose_chunks_come_out_of_time_order_reads_in_time_order(tmp_path):
    """Read from its start, the file was sorted only within batches: with its second half written first, every read
    failed ("a sample stamped 0.000000 s is logged after one stamped 2.990000 s")."""
    from mcap.reader import make_reader
    from mcap.writer import IndexType, Writer

    plain = write_bag(tmp_path / "plain", [("/joint_states", state, t) for t, state in states_at(0.01 * np.arange(
        300))])
    with next(plain.glob("*.mcap")).open("rb") as handle:
        records = list(make_reader(handle).iter_messages())
    swapped = tmp_path / "swapped.mcap"
    with swapped.open("wb") as out:
        writer = Writer(out, chunk_size=2048, index_types=IndexType.NONE, use_summary_offsets=False)
        writer.start(profile="ros2", library="test")
        schema = writer.register_schema(records[0][0].name, records[0][0].encoding, records[0][0].data)
        channel = writer.register_channel("/joint_states", "cdr", schema, records[0][1].metadata)
        for _, _, message in records[150:] + records[:150]:
            writer.add_message(channel, message.log_time, message.data, message.publish_time)
        writer.finish()
    np.testing.assert_array_equal(read_recording(swapped).joints.positions, read_recording(plain).joints.positions)
    np.testing.assert_array_equal(load_recording(swapped, start=1.0, duration=1.0).joints.stamps,
                                  read_recording(plain).joints.stamps[100:200])
    assert list(iter_bag_messages(swapped)) == list(iter_bag_messages(plain))


def test_a_replay_refuses_a_bag_whose_messages_exceed_what_it_may_hold(tmp_path, monkeypatch):
    """The replay holds every message: 20 messages of 200 MB from a 164 kB message-compressed bag took 4.6 GB
    (the bound is lowered here to a few kB)."""
    from ncd_ros.data import bag_io

    bag = message_compressed_bag(tmp_path / "b", states_at(0.01 * np.arange(100)), "mcap")
    assert len(list(iter_bag_messages(bag))) == 100
    monkeypatch.setattr(bag_io, "MAX_REPLAY_BYTES", 4096)
    with pytest.raises(InputDataError, match=r"b: its messages on /joint_states hold more than the 3\.8147e-06 GiB "
                                             r"a replay keeps in memory; replay fewer topics \(--topics\)"):
        list(iter_bag_messages(bag, ["/joint_states"]))


def test_missing_topic_lists_the_topics_of_the_bag(tmp_path):
    bag = joint_bag(tmp_path / "b", [joint_state(0.0, JOINT_NAMES, [1, 2, 3, 4])], topic="/robot/joint_states")
    with pytest.raises(InputDataError, match=r"no topic /joint_states.*it has: /robot/joint_states"):
        read_recording(bag)
    with pytest.raises(InputDataError, match="/nothing"):
        list(iter_bag_messages(bag, ["/nothing"]))


def test_inconsistent_velocity_is_rejected(tmp_path):
    states = [joint_state(0.0, JOINT_NAMES, [1, 2, 3, 4], [1, 1, 1, 1]), joint_state(0.01, JOINT_NAMES, [1, 2, 3, 4])]
    with pytest.raises(InputDataError, match="velocity is empty in 1 of 2 messages"):
        read_recording(joint_bag(tmp_path / "a", states))
    wrong_length = [joint_state(0.0, JOINT_NAMES, [1, 2, 3, 4], [1, 1])]
    with pytest.raises(InputDataError, match="2 velocity values for 4 names"):
        read_recording(joint_bag(tmp_path / "b", wrong_length))


def test_velocities_of_nan_for_every_joint_are_no_velocities(tmp_path):
    """ros2_control's joint_state_broadcaster sends NaN velocities for joints without a velocity interface: such a
    bag was refused ("velocity of left_hip is nan ... must be a finite number"), though the node takes it. A NaN
    beside real velocities is still a bad value."""
    nan = float("nan")
    unset = [joint_state(t, JOINT_NAMES, [t, 0, 0, 0], [nan] * 4) for t in (0.0, 0.01, 0.02)]
    recording = read_recording(joint_bag(tmp_path / "a", unset))
    assert recording.joints.velocities is None
    np.testing.assert_allclose(recording.joints.positions[:, 0], [0.0, 0.01, 0.02])
    partial = [joint_state(t, JOINT_NAMES, [t, 0, 0, 0], [nan, 1, 1, 1]) for t in (0.0, 0.01)]
    with pytest.raises(InputDataError, match=r"velocity of left_hip is nan at t=0\.000000 s"):
        read_recording(joint_bag(tmp_path / "b", partial))


def test_sample_time_is_header_stamp_sorted_else_log_time(tmp_path):
    shuffled = [joint_state(t, JOINT_NAMES, [t, 0, 0, 0]) for t in (0.30, 0.10, 0.20)]
    recording = read_recording(joint_bag(tmp_path / "a", shuffled))
    np.testing.assert_allclose(recording.joints.stamps, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(recording.joints.positions[:, 0], [0.1, 0.2, 0.3])
    unstamped = [joint_state(0.0, JOINT_NAMES, [n, 0, 0, 0], stamped=False) for n in range(3)]
    np.testing.assert_allclose(read_recording(joint_bag(tmp_path / "b", unstamped)).joints.stamps, [0, 0.01, 0.02])
    repeated = [joint_state(t, JOINT_NAMES, [0, 0, 0, 0]) for t in (0.1, 0.2, 0.2)]
    with pytest.raises(InputDataError, match=r"two samples stamped 0\.2"):
        read_recording(joint_bag(tmp_path / "c", repeated))


def test_a_non_finite_foot_force_is_refused_as_in_a_csv(tmp_path):
    """A NaN force in a bag only looked like no contact (a CSV's force column refuses it)."""
    stamps = np.arange(100) * 0.01
    joints = JointSeries(stamps, JOINT_NAMES, np.zeros((100, 4)))
    force = np.where((stamps >= 0.2) & (stamps < 0.7), 600.0, 0.0)
    force[40] = np.nan
    bag = write_recording_bag(joints, tmp_path / "b", force={"left": (stamps, force), "right": (stamps, 600 - force)})
    with pytest.raises(InputDataError, match=r"/left_foot/wrench: force nan at t=0\.400000 s is not a finite number"):
        read_recording(bag)


def test_bool_contact_topics_give_truth(tmp_path):
    stamps = np.arange(100) * 0.01
    joints = JointSeries(stamps, JOINT_NAMES, np.zeros((100, 4)))
    contact = {"left": (stamps, (stamps >= 0.2) & (stamps < 0.7)), "right": (stamps, stamps >= 0.5)}
    recording = read_recording(write_recording_bag(joints, tmp_path / "b", contact=contact))
    np.testing.assert_allclose(recording.truth.events["left_heel_strike"], [0.2])
    np.testing.assert_allclose(recording.truth.events["left_toe_off"], [0.7])
    np.testing.assert_allclose(recording.truth.events["right_heel_strike"], [0.5])
    assert recording.truth.events["right_toe_off"].size == 0
    window = recording.window(start=0.3, duration=0.5)
    assert window.joints.stamps[0] == pytest.approx(0.3) and len(window.joints) == 50
    assert window.truth.events["left_heel_strike"].size == 0
    np.testing.assert_allclose(window.truth.events["right_heel_strike"], [0.5])


def test_iter_bag_messages_yields_log_order_raw_cdr(tmp_path):
    messages = [("/joint_states", joint_state(0.0, JOINT_NAMES, [1, 2, 3, 4]), 0),
                ("/flag", Bool(data=True), 5), ("/joint_states", joint_state(0.01, JOINT_NAMES, [5, 6, 7, 8]), 10)]
    bag = write_bag(tmp_path / "b", messages, storage="sqlite3")
    replay = list(iter_bag_messages(bag))
    assert [(topic, stamp) for topic, _, stamp, _ in replay] == [("/joint_states", 0), ("/flag", 5),
                                                                 ("/joint_states", 10)]
    _, msgtype, _, raw = replay[2]
    np.testing.assert_array_equal(TYPESTORE.deserialize_cdr(raw, msgtype).position, [5, 6, 7, 8])
    assert [item[0] for item in iter_bag_messages(bag, ["/flag"])] == ["/flag"]


def test_writing_refuses_an_existing_bag_and_leaves_nothing_on_failure(tmp_path):
    (tmp_path / "taken").mkdir()
    with pytest.raises(NcdError, match="already exists"):
        write_bag(tmp_path / "taken", [])

    def failing_messages():
        yield "/flag", Bool(data=True), 0
        raise InputDataError("source broke")

    with pytest.raises(InputDataError, match="source broke"):
        write_bag(tmp_path / "new", failing_messages())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]


def test_a_file_that_is_no_bag(tmp_path):
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap file")
    with pytest.raises(InputDataError, match=r"junk\.mcap"):
        read_recording(tmp_path / "junk.mcap")


def test_a_stray_stamp_is_the_same_error_on_every_read_of_the_bag(tmp_path):
    """One JointState of a 10 s walk stamped 0 (a second publisher without stamps) among stamps from 1.7e9 s: a
    read of the whole bag, sorted before anything was released, started the recording at 0 (`ncd evaluate
    --start 25` scored from the first sample, training included), while a windowed read started at 1.7e9 s."""
    from ncd_ros.data.bag_io import BagRecordingStream

    times = 1.7e9 + 0.01 * np.arange(1000)
    states = [joint_state(t, JOINT_NAMES, np.full(4, 0.1)) for t in times]
    states[500] = joint_state(0.0005, JOINT_NAMES, np.full(4, 0.1))
    bag = joint_bag(tmp_path / "stray", states)
    reads = (lambda: read_recording(bag), lambda: read_recording(bag, start=2.0, duration=6.0),
             lambda: list(BagRecordingStream(bag)), lambda: list(BagRecordingStream(bag, end=8.0)))
    for read in reads:
        with pytest.raises(InputDataError, match=r"stamped 0\.000500 s is logged after one stamped 1700000004\.99"):
            read()
    states[500] = joint_state(times[500] - 0.905, JOINT_NAMES, np.full(4, 0.1))  # late, within the 1 s allowed
    assert len(read_recording(joint_bag(tmp_path / "late", states)).joints) == 1000


@pytest.mark.parametrize(("name", "hint"), [("walk.csv", "; `ncd import-csv` makes a bag of a CSV recording"),
                                            ("model.npz", "; a model file, which commands take with --model"),
                                            ("notes.txt", "")])
def test_a_file_that_is_no_storage_file_is_named_with_what_to_give_instead(tmp_path, name, hint):
    """rosbags said "Unrecognized storage format '.csv'", which told a user with a CSV nothing of what to do."""
    import re

    path = tmp_path / name
    path.write_text("time,left_hip\n")
    with pytest.raises(InputDataError, match=re.escape(f"{name}: not a rosbag2 bag (a folder with metadata.yaml, or a "
                                                       f"storage file .mcap or .db3){hint}") + "$"):
        list(iter_bag_messages(path))
