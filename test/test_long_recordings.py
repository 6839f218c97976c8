"""Long recordings: a window read through the bag's index, a whole bag in chunks, and streaming writers all give
exactly what a whole-bag read in memory gives; a bag that cannot be read by its index still reads, and says so."""

from __future__ import annotations

import sqlite3
import warnings

import numpy as np
import pytest
from conftest import copy_mcap

from ncd_ros.data.bag_io import BagRecordingStream, import_walking_csv, read_recording
from ncd_ros.data.bag_stream import SequentialReadWarning
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.evaluation import evaluate, evaluate_chunks


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def dev_bag(request, walking_dir, tmp_path_factory):
    return import_walking_csv(walking_dir / "moore2015_s15_post.csv",
                              tmp_path_factory.mktemp("long") / f"post_{request.param}", storage=request.param)


def assert_same_recording(read, expected):
    np.testing.assert_array_equal(read.joints.stamps, expected.joints.stamps)
    np.testing.assert_array_equal(read.joints.positions, expected.joints.positions)
    assert read.truth.events.keys() == expected.truth.events.keys()
    for name, times in expected.truth.events.items():
        np.testing.assert_array_equal(read.truth.events[name], times, err_msg=name)


@pytest.mark.parametrize("start, duration", [(0.0, 20.0), (37.3, 20.0), (50.0, None), (5.0, 0.5)])
def test_a_window_read_equals_the_window_of_a_whole_read(dev_bag, start, duration):
    whole = read_recording(dev_bag)
    window = read_recording(dev_bag, start=start, duration=duration)
    expected = whole.window(start, duration)
    assert len(window.joints) == len(expected.joints) > 10
    assert_same_recording(window, expected)


@pytest.mark.parametrize("start, end, cold_start", [(0.0, None, False), (30.0, 90.0, False), (30.0, 90.0, True)])
def test_evaluating_in_chunks_gives_the_whole_read_events_and_report(dev_model, dev_bag, start, end, cold_start):
    options = {"start": start, "end": end, "cold_start": cold_start, "model_path": "m"}
    whole = evaluate(dev_model, read_recording(dev_bag), **options)
    stream = BagRecordingStream(dev_bag, end=end)
    chunked = evaluate_chunks(dev_model, stream, **options)
    assert sum(1 for _ in BagRecordingStream(dev_bag)) > 1  # really in several chunks
    assert chunked.events == whole.output.events and len(chunked.events) > 50
    assert chunked.report == whole.report


@pytest.mark.parametrize("end", [None, 40.01])
def test_too_short_a_window_names_what_was_read_not_the_recording_length(dev_model, dev_bag, end):
    """A reader given an end stops a little past it: the message said "of a 42.0 s recording" of a longer one."""
    start = 40.0 if end else read_recording(dev_bag).joints.duration - 0.01
    expected = r"in \[40 s, 40.01 s\) of the 4\d\.\d s read" if end else r"in \[\S+ s, the end\) of a \S+ s recording"
    read = read_recording(dev_bag, duration=None if end is None else end + 2.0)
    with pytest.raises(InputDataError, match=f"\\d samples {expected}: too few to evaluate"):
        evaluate(dev_model, read, start=start, end=end)
    with pytest.raises(InputDataError, match=f"\\d samples {expected}: too few to evaluate"):
        evaluate_chunks(dev_model, BagRecordingStream(dev_bag, end=end), start=start, end=end)


def test_an_mcap_without_index_reads_the_same_and_says_so_once(dev_bag, tmp_path):
    if dev_bag.joinpath(f"{dev_bag.name}.mcap").exists() is False:
        pytest.skip("MCAP only")
    from mcap.writer import IndexType

    source = dev_bag / f"{dev_bag.name}.mcap"
    bare = tmp_path / "unindexed.mcap"
    copy_mcap(source, bare, index_types=IndexType.NONE, use_chunking=False, use_summary_offsets=False,
              repeat_channels=False, repeat_schemas=False, use_statistics=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        first = read_recording(bare, start=10, duration=20)
        read_recording(bare, start=30, duration=20)
    said = [w for w in caught if issubclass(w.category, SequentialReadWarning)]
    assert len(said) == 1 and "sequentially" in str(said[0].message)
    assert_same_recording(first, read_recording(dev_bag).window(10, 20))


@pytest.mark.parametrize("column, value, sqlite_type", [("data", "'text'", "text"), ("data", "7", "integer"),
                                                         ("timestamp", "'five'", "text"), ("timestamp", "1.5", "real")])
def test_a_sqlite3_bag_with_another_sqlite_type_is_a_clear_error(walking_dir, tmp_path, column, value, sqlite_type):
    bag = import_walking_csv(walking_dir / "moore2015_s15_pre.csv", tmp_path / "pre", storage="sqlite3")
    with sqlite3.connect(bag / "pre.db3") as connection:
        connection.execute(f"UPDATE messages SET {column} = {value} WHERE id = 40")
    with pytest.raises(InputDataError, match=rf"damaged bag \(messages row 40 .*{column if column == 'data' else ''}"
                                             rf".*{sqlite_type}"):
        read_recording(bag)


def test_the_walk_synthesised_in_chunks_is_the_walk_synthesised_whole():
    from ncd_ros.data.synth import iter_synthetic_walk, walker_params

    whole = next(iter_synthetic_walk(50, 200, 4, walker_params("impaired"), chunk_samples=10**6))
    parts = list(iter_synthetic_walk(50, 200, 4, walker_params("impaired"), chunk_samples=777))
    assert len(parts) > 10
    np.testing.assert_array_equal(np.concatenate([p.joints.positions for p in parts]), whole.joints.positions)
    np.testing.assert_array_equal(np.concatenate([p.joints.stamps for p in parts]), whole.joints.stamps)
    for side in ("left", "right"):
        np.testing.assert_array_equal(np.concatenate([p.force[side][1] for p in parts]), whole.force[side][1])
        np.testing.assert_array_equal(np.concatenate([p.contact[side] for p in parts]), whole.contact[side])


def test_a_bag_written_in_chunks_is_the_bag_written_whole(tmp_path):
    from ncd_ros.data.bag_io import write_recording_bag, write_recording_chunks
    from ncd_ros.data.synth import iter_synthetic_walk, synthesize_walk

    walk = synthesize_walk(30, 100, 2)
    whole = write_recording_bag(walk.joints, tmp_path / "whole", force=walk.force)
    chunks = ((part.joints, part.force, None) for part in iter_synthetic_walk(30, 100, 2, chunk_samples=500))
    chunked = write_recording_chunks(chunks, tmp_path / "chunked")
    assert_same_recording(read_recording(chunked), read_recording(whole))


def test_bag_info_lists_topics_counts_and_how_windows_seek(dev_bag, capsys):
    import json

    from ncd_ros.cli import main

    assert main(["bag-info", str(dev_bag), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    recording = read_recording(dev_bag)
    counts = {topic["topic"]: topic["messages"] for topic in summary["topics"]}
    assert counts == {"/joint_states": len(recording.joints), "/left_foot/wrench": len(recording.joints),
                      "/right_foot/wrench": len(recording.joints)}
    assert summary["window_reads"] in ("MCAP chunk index", "sqlite3 timestamp index")
    assert summary["duration_s"] == pytest.approx(recording.joints.duration, abs=1e-6)


def test_template_serialisation_writes_the_bytes_rosbags_writes(dev_recordings, tmp_path):
    """The writers copy one serialised message per block and write each sample's values into it: every message
    must be byte for byte what rosbags serialises from the message object."""
    from ncd_ros.data.bag_io import TYPESTORE, iter_bag_messages, write_recording_bag
    from ncd_ros.data.recording import JointSeries

    recording = dev_recordings[0].window(0, 30)
    joints = recording.joints
    joints = JointSeries(joints.stamps + 1.7e9, joints.joint_names, joints.positions,
                         np.gradient(joints.positions, axis=0))  # epoch stamps, velocities given
    force = {side: (joints.stamps, np.linspace(-5.0, 900.0, len(joints))) for side in ("left", "right")}
    contact = {side: (joints.stamps, np.arange(len(joints)) % 7 < 3) for side in ("left",)}
    bag = write_recording_bag(joints, tmp_path / "b", force=force, contact=contact, storage="sqlite3")
    count = 0
    for _, msgtype, _, raw in iter_bag_messages(bag):
        assert raw == TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(raw, msgtype), msgtype)
        count += 1
    assert count == 4 * len(joints)
    read = read_recording(bag, contact_topics=("/none", "/none2"))
    np.testing.assert_array_equal(read.joints.velocities, joints.velocities)
    np.testing.assert_allclose(read.joints.stamps, joints.stamps, rtol=0, atol=1e-6)  # stamps are whole ns


def _wrong_truth_type_bag(path):
    """Joint states and a /left_foot/wrench topic of type std_msgs/Bool instead of WrenchStamped."""
    from ncd_ros.data.bag_io import TYPESTORE, JointState, make_header, write_bag
    from ncd_ros.vocabulary import JOINT_NAMES, seconds_to_ns

    boolean = TYPESTORE.types["std_msgs/msg/Bool"]

    def messages():
        for row in range(300):
            stamp = 1.0 + row / 100
            yield "/joint_states", JointState(header=make_header(stamp), name=list(JOINT_NAMES),
                                              position=np.full(4, 0.1 * np.sin(stamp)), velocity=np.zeros(0),
                                              effort=np.zeros(0)), seconds_to_ns(stamp)
            yield "/left_foot/wrench", boolean(data=row % 50 < 25), seconds_to_ns(stamp)

    return write_bag(path, messages())


def test_both_bag_readers_refuse_what_the_other_refuses(tmp_path):
    """The streaming reader (``ncd evaluate`` on a bag) skipped two checks the whole read made: a truth topic of
    the wrong type was a ``damaged bag (SerdeError ...)``, and a joint named twice fed one joint into two model
    columns with exit 0 (all left heel strikes missed). Both readers now start with the same checks."""
    bag = _wrong_truth_type_bag(tmp_path / "wrong_type")
    for read in (lambda: read_recording(bag), lambda: list(BagRecordingStream(bag, end=2.0))):
        with pytest.raises(InputDataError, match=r"/left_foot/wrench has type std_msgs/msg/Bool, expected geometry"):
            read()
    twice = ("left_hip", "left_hip", "right_hip", "right_knee")
    for read in (lambda: read_recording(bag, joint_names=twice),
                 lambda: list(BagRecordingStream(bag, joint_names=twice))):
        with pytest.raises(InputDataError, match=r"joint names 'left_hip' given twice"):
            read()
