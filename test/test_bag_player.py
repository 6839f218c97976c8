"""Bag replay (``BagPlayer``, ``ncd replay``): every message of every topic, in order, with its content and
stamps; later passes of a loop shifted so stamps keep increasing; paced by the recorded timing; a message that
does not deserialize and a type that is no installed ROS 2 message refused before anything is published."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, assert_one_line_exit_2, ncd_here
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from ros_harness import DOMAIN_ID, TIMEOUT_S, ros_context
from sensor_msgs.msg import JointState

from ncd_ros.data.bag_io import (
    BAG_VERSION,
    STORAGES,
    TYPESTORE,
    WRENCH_TOPICS,
    RawMessage,
    write_bag,
    write_recording_bag,
)
from ncd_ros.data.recording import JointSeries
from ncd_ros.errors import InputDataError
from ncd_ros.ros.bag_player import BagPlayer, message_class
from ncd_ros.ros.bench import resampled_positions
from ncd_ros.ros.messages import stamp_seconds
from ncd_ros.ros.runtime import create_executor
from ncd_ros.vocabulary import JOINT_NAMES, MAX_STAMP_S, NS_PER_S

CONTACT_TOPICS = ("/left_foot/contact", "/right_foot/contact")
RECEIVE_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture(scope="module")
def short_bag(dev_recordings, tmp_path_factory) -> tuple[Path, object]:
    """Two seconds of the post recording with its contact truth: JointState and two Bool topics."""
    recording = dev_recordings[1].window(10, 2)
    path = tmp_path_factory.mktemp("bags") / "short"
    write_recording_bag(recording.joints, path, contact=recording.truth.contact)
    return path, recording


def _replay(bag: Path, passes: int, rate: float = math.inf, sent: int | None = None
            ) -> tuple[dict[str, list], BagPlayer, float]:
    """Play ``bag`` into a subscriber on every topic, waiting for each message; returns what it got. ``sent``:
    the messages the player is to send (default every message ``passes`` times)."""
    received: dict[str, list] = {"/joint_states": [], **{topic: [] for topic in CONTACT_TOPICS}}
    with ros_context() as context:
        node = Node("replay_test", context=context)
        player = BagPlayer(node, bag)
        for topic, cls in player.types.items():
            node.create_subscription(cls, topic, received.setdefault(topic, []).append, RECEIVE_QOS)
        executor = create_executor("events", context)
        executor.add_node(node)
        assert player.wait_for_subscribers(TIMEOUT_S)
        count = [0]

        def delivered(_topic: str) -> None:
            count[0] += 1
            deadline = time.monotonic() + TIMEOUT_S
            while sum(map(len, received.values())) < count[0] and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)

        started = time.monotonic()
        expected = passes * len(player.messages) if sent is None else sent
        assert player.play(rate, passes=passes, after_publish=delivered) == expected
        elapsed = time.monotonic() - started
        executor.shutdown()
        node.destroy_node()
    return received, player, elapsed


def test_every_message_of_every_topic_arrives_in_order_with_its_content(short_bag):
    bag, recording = short_bag
    received, _, _ = _replay(bag, passes=1)

    joints = received["/joint_states"]
    np.testing.assert_allclose([stamp_seconds(m.header.stamp) for m in joints], recording.joints.stamps, atol=1e-9)
    assert all(list(m.name) == list(recording.joints.joint_names) for m in joints)
    np.testing.assert_allclose([list(m.position) for m in joints], recording.joints.positions)
    for side, topic in zip(("left", "right"), CONTACT_TOPICS, strict=True):
        assert [m.data for m in received[topic]] == recording.truth.contact[side][1].tolist()


def test_a_loop_shifts_later_passes_so_stamps_keep_increasing(short_bag):
    bag, recording = short_bag
    received, player, _ = _replay(bag, passes=2)

    stamps = np.array([stamp_seconds(m.header.stamp) for m in received["/joint_states"]])
    n = len(recording.joints.stamps)
    assert len(stamps) == 2 * n
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(stamps[n:] - stamps[:n], player.loop_shift_ns / 1e9, atol=1e-9)
    # the shift is one bag length plus one sample period: the seam looks like any other sample step
    np.testing.assert_allclose(stamps[n] - stamps[n - 1], np.median(np.diff(recording.joints.stamps)), atol=1e-6)


def test_replay_follows_the_recorded_timing_scaled_by_the_rate(short_bag):
    bag, recording = short_bag
    rate = 4.0
    _, _, elapsed = _replay(bag, passes=1, rate=rate)
    assert elapsed >= recording.joints.duration / rate  # sleeps never end early; no upper bound asserted


def test_message_classes_come_from_the_type_string():
    assert message_class("sensor_msgs/msg/JointState") is JointState
    with pytest.raises(InputDataError, match="no_such_msgs/msg/Thing"):
        message_class("no_such_msgs/msg/Thing")


def _joint_bag(path: Path, log_times_ns, stamps_ns, topic: str = "/joint_states", raw_at: dict | None = None) -> Path:
    """A bag of one JointState per log time (ns), stamped ``stamps_ns`` (ns; 0: unstamped), written by rosbags;
    ``raw_at``: {index: CDR bytes written in that message's place instead}."""
    Time, Header = TYPESTORE.types["builtin_interfaces/msg/Time"], TYPESTORE.types["std_msgs/msg/Header"]
    State = TYPESTORE.types["sensor_msgs/msg/JointState"]
    messages = []
    for index, (log_time_ns, stamp_ns) in enumerate(zip(log_times_ns, stamps_ns, strict=True)):
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        state = State(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""), name=list(JOINT_NAMES),
                      position=np.full(4, 0.1 * index), velocity=np.zeros(0), effort=np.zeros(0))
        if raw_at and index in raw_at:
            state = RawMessage(State.__msgtype__, raw_at[index])
        messages.append((topic, state, int(log_time_ns)))
    return write_bag(path, messages)


def _stamps_ns(received: dict[str, list]) -> np.ndarray:
    return np.array([m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in received["/joint_states"]])


MS = 1_000_000


def test_a_loop_of_a_bag_logged_faster_than_it_is_stamped_keeps_its_stamps_increasing(tmp_path):
    """A bag recorded from a ``--rate 2`` replay: log times 5 ms apart, stamps 10 ms. The shift was the log-time
    span plus a period, half the stamps' span: one step back at every seam."""
    n = 20
    bag = _joint_bag(tmp_path / "fast", 10**9 + 5 * MS * np.arange(n), 10**9 + 10 * MS * np.arange(n))
    received, player, _ = _replay(bag, passes=3)

    stamps = _stamps_ns(received)
    assert len(stamps) == 3 * n and np.all(np.diff(stamps) > 0)
    assert player.loop_shift_ns == (n - 1) * 10 * MS + 5 * MS  # the stamps' span plus one (log-time) period


def test_a_loop_of_a_bag_that_starts_at_time_0_shifts_its_zero_stamps_too(short_bag, tmp_path):
    """A bag made from a recording that starts at t = 0 (the bundled synth_walk, a CSV through ``ncd import-csv``)
    stamps the first message of every topic 0. That stamp was taken for an unstamped driver's and stayed 0 on pass
    2, a step back at every seam (the node rejected it: stamp_not_increasing)."""
    _, recording = short_bag
    stamps = recording.joints.stamps - recording.joints.stamps[0]
    joints = JointSeries(stamps, recording.joints.joint_names, recording.joints.positions)
    force = {side: (stamps, np.full(stamps.size, 500.0)) for side in ("left", "right")}
    contact = {side: (stamps, np.ones(stamps.size, dtype=bool)) for side in ("left", "right")}
    bag = write_recording_bag(joints, tmp_path / "from_0", force=force, contact=contact)
    received, player, _ = _replay(bag, passes=2)

    stamped = ["/joint_states", *WRENCH_TOPICS]
    for topic in stamped:
        got = np.array([m.header.stamp.sec * NS_PER_S + m.header.stamp.nanosec for m in received[topic]])
        assert len(got) == 2 * stamps.size and got[0] == 0
        assert np.all(np.diff(got) > 0), f"{topic}: a step back at the seam"
        np.testing.assert_array_equal(got[stamps.size:] - got[:stamps.size], player.loop_shift_ns)


class _Warnings:
    """A logger that keeps its warnings."""

    def __init__(self) -> None:
        self.warnings: list[str] = []

    def warning(self, text: str) -> None:
        self.warnings.append(text)


def test_a_loop_is_paced_by_log_times_and_warns_once_of_a_stray_stamp(tmp_path, monkeypatch):
    """One header stamp 1000 s ahead in a 0.2 s bag: the stamp shift took that span in, and so did the pacing,
    which waited ~1000 s before pass 2, silently. Now each pass is played a log-time span plus a period after the
    one before; its stamps still move past all of the pass before, and the loop says why they jump."""
    n = 20
    log_times = 10**9 + 10 * MS * np.arange(n)
    stamps = log_times.copy()
    stamps[7] += 1000 * NS_PER_S
    bag = _joint_bag(tmp_path / "stray", log_times, stamps)
    with ros_context() as context:
        node = Node("replay_test", context=context)
        logger = _Warnings()
        monkeypatch.setattr(node, "get_logger", lambda: logger)
        player = BagPlayer(node, bag)
        assert player.pass_period_ns == (n - 1) * 10 * MS + 10 * MS
        assert player.loop_shift_ns == 1000 * NS_PER_S + 7 * 10 * MS + 10 * MS  # the stamps' span plus a period
        started = time.monotonic()
        assert player.play(1.0, passes=3) == 3 * n
        elapsed = time.monotonic() - started
        node.destroy_node()
    assert elapsed < 5.0  # three passes of 0.2 s: the pacing of the stamps waited ~1000 s before pass 2
    assert elapsed >= 2 * player.pass_period_ns / NS_PER_S
    assert len(logger.warnings) == 1
    assert "/joint_states" in logger.warnings[0] and "span 1000.070 s" in logger.warnings[0]


def test_a_loop_leaves_zero_stamps_zero(tmp_path):
    """A driver that never stamps: the node times such samples at receipt. Later passes gave them stamps of one
    shift, two shifts, ..., the same stamp for a whole pass."""
    bag = _joint_bag(tmp_path / "unstamped", 10**9 + 10 * MS * np.arange(10), np.zeros(10))
    received, _, _ = _replay(bag, passes=2)

    assert _stamps_ns(received).tolist() == [0] * 20


@pytest.mark.parametrize("count", [1, 50])
def test_a_loop_of_a_bag_that_spans_no_log_time_is_refused(tmp_path, count):
    """One message, or 50 logged at one time: the shift was zero (or a period of nothing), so a loop published
    the same stamps over and over as fast as it could."""
    bag = _joint_bag(tmp_path / "instant", np.full(count, 10**9), 10**9 + 10 * MS * np.arange(count))
    with ros_context() as context:
        node = Node("replay_test", context=context)
        player = BagPlayer(node, bag)
        for passes in (2, 3):  # (passes=None, the CLI's --loop: the next test)
            with pytest.raises(InputDataError, match=re.escape(
                    f"{bag}: its {count} message(s) are all logged at 1.000000000 s, so a loop would have no "
                    "recorded timing to pace it; replay it without --loop")):
                player.play(math.inf, passes=passes)
        assert player.play(math.inf, passes=1) == count  # once is fine
        node.destroy_node()


def test_ncd_replay_refuses_such_a_loop_before_waiting_for_subscribers(tmp_path):
    bag = _joint_bag(tmp_path / "instant", [10**9], [10**9])
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "replay", str(bag), "--loop", "--wait", "60"],
                            cwd=REPO, env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}, capture_output=True,
                            text=True, timeout=50)
    assert_one_line_exit_2(result, str(bag), "a loop would have no recorded timing to pace it")


def test_a_loop_stops_before_a_pass_whose_stamps_would_pass_2038(tmp_path):
    """builtin_interfaces/Time's sec is int32: shifted past 2**31 s, stamps wrapped round to 1901 (with
    ROS_PYTHON_CHECK_FIELDS=1, an AssertionError). Here five passes fit, the sixth would not."""
    n = 50
    stamps = 2**31 * NS_PER_S - 2_500 * MS + 10 * MS * np.arange(n)
    bag = _joint_bag(tmp_path / "late", 10**9 + 10 * MS * np.arange(n), stamps)
    received, player, _ = _replay(bag, passes=8, sent=5 * n)

    got = _stamps_ns(received)
    assert player.loop_shift_ns == 500 * MS
    assert len(got) == 5 * n and np.all(np.diff(got) > 0) and got[-1] < MAX_STAMP_S * NS_PER_S


def test_ncd_replay_loop_ends_by_itself_before_stamps_pass_2038_and_says_so(tmp_path):
    bag = _joint_bag(tmp_path / "late", 10**9 + 10 * MS * np.arange(30), 2**31 * NS_PER_S - 500 * MS +
                     10 * MS * np.arange(30), topic=f"/replay_{os.getpid()}/late")
    replay = _ncd_replay(bag, "--loop", "--rate", "inf", "--wait", "0")
    try:
        stdout, stderr = replay.communicate(timeout=50)
    finally:
        replay.kill()  # a loop that does not end
    assert replay.returncode == 0, stderr
    assert stdout.startswith(f"ncd replay: 30 messages from {bag}")
    assert (f"loop stopped after 1 pass(es) of {bag}: pass 2 would stamp messages past the end of "
            "builtin_interfaces/Time (sec is int32: 2038-01-19 03:14:07 UTC)") in stderr


def test_a_message_that_does_not_deserialize_is_refused_before_anything_is_published(tmp_path):
    """A message cut short was published raw on the first pass; on a loop, restamping it ended in rclpy's
    RMWError traceback."""
    whole = serialize_message(JointState(name=list(JOINT_NAMES), position=[0.1] * 4))
    bag = _joint_bag(tmp_path / "damaged", 10**9 + 10 * MS * np.arange(10), 10**9 + 10 * MS * np.arange(10),
                     raw_at={5: whole[:30]})
    refusal = (f"{bag}: message 6 on /joint_states (logged at 1.050000000 s) does not deserialize as "
               "sensor_msgs/msg/JointState (cut short, damaged or of another type); nothing was published")
    with ros_context() as context:
        node = Node("replay_test", context=context)
        with pytest.raises(InputDataError, match=re.escape(refusal)):
            BagPlayer(node, bag)
        assert node.count_publishers("/joint_states") == 0
        node.destroy_node()
    result = ncd_here("replay", bag, "--wait", "0")
    assert_one_line_exit_2(result, refusal)
    assert result.stdout == ""


def test_ctrl_c_while_a_loop_restamps_a_message_is_ctrl_c(short_bag, monkeypatch):
    """A Python signal handler's KeyboardInterrupt, raised while rclpy builds the decoded message, came out of
    ``deserialize_message`` as pybind11's TypeError "Unable to convert function return value" (a traceback)."""
    def interrupted(self, **kwargs):
        raise KeyboardInterrupt

    with ros_context() as context:
        node = Node("replay_test", context=context)
        player = BagPlayer(node, short_bag[0], topics=["/joint_states"])
        monkeypatch.setattr(JointState, "__init__", interrupted)  # as Ctrl-C's handler raises it in there
        with pytest.raises(KeyboardInterrupt):
            player.play(math.inf, passes=2)
        node.destroy_node()


def test_only_installed_ros2_message_classes_are_message_classes(tmp_path, monkeypatch):
    """A bag names its types: ``os/system`` gave the builtin function os.system to create a publisher with (an
    AttributeError traceback), ``this/msg/Zen`` imported ``this`` (the Zen of Python on stdout) before the
    refusal, and a class that is no rosidl message was taken."""
    (tmp_path / "plain_msgs" / "msg").mkdir(parents=True)
    (tmp_path / "plain_msgs" / "__init__.py").write_text("")
    (tmp_path / "plain_msgs" / "msg" / "__init__.py").write_text("class Thing:\n    pass\n")
    monkeypatch.syspath_prepend(tmp_path)
    monkeypatch.delitem(sys.modules, "this", raising=False)
    for msgtype, hint in (("os/system", "a ROS 2 message type is named package/msg/Type"),
                          ("this/msg/Zen", "no installed Python module this.msg with a message Zen"),
                          ("plain_msgs/msg/Thing", "no installed Python module plain_msgs.msg with a message Thing"),
                          ("sensor_msgs/msg/joint_state", "a ROS 2 message type is named package/msg/Type"),
                          ("sensor_msgs/srv/JointState", "a ROS 2 message type is named package/msg/Type")):
        with pytest.raises(InputDataError, match=re.escape(f"message type '{msgtype}' is not a ROS 2 message type "
                                                           f"installed here ({hint}")):
            message_class(msgtype)
    assert "this" not in sys.modules


@pytest.mark.parametrize("msgtype", ["os/system", "this/msg/Zen"])
def test_ncd_replay_of_a_bag_of_such_a_type_is_one_line_naming_bag_and_topic(tmp_path, msgtype, monkeypatch):
    from rosbags.rosbag2 import Writer

    monkeypatch.delitem(sys.modules, "this", raising=False)
    bag = tmp_path / "typed"
    with Writer(bag, version=BAG_VERSION, storage_plugin=STORAGES["mcap"]) as writer:
        connection = writer.add_connection("/x", msgtype, msgdef="int32 data", rihs01="RIHS01_" + "0" * 64)
        writer.write(connection, 10**9, b"\x00\x01\x00\x00\x05\x00\x00\x00")
    result = ncd_here("replay", bag, "--wait", "0")
    assert_one_line_exit_2(result, f"{bag}: topic /x: message type", "is not a ROS 2 message type installed here")
    assert result.stdout == "" and "this" not in sys.modules


def test_ncd_replay_of_a_missing_bag_is_one_line_and_status_2(tmp_path):
    missing = tmp_path / "no_bag"
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "replay", str(missing)],
                            cwd=REPO, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and str(missing) in result.stderr


@pytest.mark.parametrize("rate", ["1e-300", "2e3", "nan"])
def test_ncd_replay_refuses_a_rate_out_of_range_at_parse_time(rate, short_bag, capsys):
    """1e-300 made the first sleep overflow (OverflowError); the range is 0.001 to 1000, or inf."""
    from ncd_ros.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["replay", str(short_bag[0]), "--wait", "0", "--rate", rate])
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "argument --rate: must be" in error and rate in error


def test_bench_refuses_a_recording_too_short_to_replay(dev_model, tmp_path):
    """A one-sample recording gave scipy's "x must contain at least 2 elements" after the node had started."""
    recording = tmp_path / "one_row.csv"
    recording.write_text("time,left_hip,left_knee,right_hip,right_knee\n0.0,0.49,0.22,0.01,0.22\n")
    with pytest.raises(InputDataError, match=re.escape(f"{recording}: 1 sample(s) of joint positions; bench-node "
                                                        "replays a recording of at least 2")):
        resampled_positions(recording, dev_model.joint_names, 500.0, 1.0)
    recording.write_text("time,left_hip,left_knee,right_hip,right_knee\n0.0,0.49,0.22,0.01,0.22\n"
                         "0.01,0.48,0.18,0.01,0.23\n")
    assert resampled_positions(recording, dev_model.joint_names, 500.0, 1.0).shape == (500, 4)


def _unique_topic_bag(recording, folder: Path) -> tuple[Path, list[str]]:
    """The recording on topics of this test process only (other processes on this machine may share the domain)."""
    topics = [f"/replay_{os.getpid()}/joint_states", *(f"/replay_{os.getpid()}{t}" for t in CONTACT_TOPICS)]
    bag = write_recording_bag(recording.joints, folder / "bag", contact=recording.truth.contact,
                              joint_topic=topics[0], contact_topics=topics[1:])
    return bag, topics


def _ncd_replay(bag: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "ncd_ros.cli", "replay", str(bag), *args], cwd=REPO,
                            env={**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID)}, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_replay_leaves_ctrl_c_to_python_with_its_context_up(short_bag, tmp_path, monkeypatch):
    """In process, the same: a SIGINT as the player starts to publish is Python's KeyboardInterrupt, and the
    context is still up when it arrives (rclpy's handler had shut it down first)."""
    import signal

    import rclpy

    from ncd_ros.ros import bag_player

    seen = []

    def interrupted(self, *args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(TIMEOUT_S)  # the handler runs by here
        except KeyboardInterrupt:
            seen.append(rclpy.ok())
            raise

    monkeypatch.setattr(bag_player.BagPlayer, "play", interrupted)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(DOMAIN_ID))
    bag, _ = _unique_topic_bag(short_bag[1], tmp_path)
    with pytest.raises(KeyboardInterrupt):
        bag_player.replay(bag, None, wait_s=0.0, rate=math.inf, loop=False)
    assert seen == [True]
    assert not rclpy.ok()  # and shut down on the way out


@pytest.mark.parametrize(("rate", "depth"), [("1", 100), ("inf", 1000)])
def test_ncd_replay_waits_for_discovery_and_delivery_so_a_subscriber_that_comes_later_loses_no_sample(
        short_bag, tmp_path, rate, depth):
    """A best-effort subscriber in another process that starts after the replay, like a node started second,
    gets every sample: the replay waits for it, then for it to have discovered the publisher in turn, and at
    the end for it to take the last samples before the publisher leaves (at ``--rate inf`` the whole bag is
    published within milliseconds, so the subscriber's queue holds all of it)."""
    bag, topics = _unique_topic_bag(short_bag[1], tmp_path)
    replay = _ncd_replay(bag, "--wait", "20", "--rate", rate, "--topics", topics[0])
    time.sleep(1.0)
    received: list[JointState] = []
    with ros_context() as context:
        node = Node("replay_listener", context=context)
        node.create_subscription(JointState, topics[0], received.append,
                                 QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT))
        executor = create_executor("events", context)
        executor.add_node(node)
        deadline = time.monotonic() + 60
        while replay.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 1.0
        while len(received) < len(short_bag[1].joints) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        _, stderr = replay.communicate(timeout=10)
        executor.shutdown()
        node.destroy_node()
    assert replay.returncode == 0, stderr
    assert len(received) == len(short_bag[1].joints)


def test_ncd_replay_names_the_topics_that_have_no_subscriber(short_bag, tmp_path):
    bag, topics = _unique_topic_bag(short_bag[1], tmp_path)
    replay = _ncd_replay(bag, "--wait", "0.2", "--rate", "inf")
    _, stderr = replay.communicate(timeout=60)
    assert replay.returncode == 0, stderr
    assert f"no subscriber after 0.2 s on {', '.join(sorted(topics))}" in stderr


@pytest.mark.parametrize("phase", ["waiting for subscribers", "playing"])
def test_ncd_replay_stops_on_ctrl_c_with_one_line_and_status_130(short_bag, tmp_path, phase):
    """rclpy's own SIGINT handler shut the context down under the player: the next publish, subscriber count or
    shutdown raised RCLError (a traceback, exit 1) instead of the KeyboardInterrupt every other command gets."""
    import signal

    bag, _ = _unique_topic_bag(short_bag[1], tmp_path)
    replay = _ncd_replay(bag, "--wait", "60" if phase == "waiting for subscribers" else "0", "--loop")
    time.sleep(3.0)  # started, and waiting or some way into the loop
    assert replay.poll() is None, replay.communicate()[1]
    replay.send_signal(signal.SIGINT)
    _, stderr = replay.communicate(timeout=30)
    assert (replay.returncode, stderr.strip().splitlines()[-1:]) == (130, ["ncd replay: interrupted"]), stderr
    assert "Traceback" not in stderr, stderr
