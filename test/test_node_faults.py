"""Fault injection against the running gait-phase node, in-process (ros_harness): the publisher dies and comes
back, bursts and stalls, stamps jump back and forward, the rate changes between 100 Hz and 1 kHz, the model is
swapped mid-stride, a subscriber is slow.

What each test asserts: every answer is a mode of the model or 255; the node answers exactly what the
estimator would for the samples it got (``mirror``); and once the fault is over the node is back on the modes
of an estimator that never saw the fault within one stride (the median heel-strike interval of the data).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import rclpy
from conftest import REPO
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from ros_harness import (  # noqa: F401 (the fixtures start_node, ros_test_context)
    TIMEOUT_S,
    diagnostic_values,
    joint_state,
    ros_test_context_fixture,
    start_node_fixture,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8

from ncd_ros.data.resample import resample_table
from ncd_ros.data.walking_csv import read_walking_table
from ncd_ros.gait.estimator import UNKNOWN_MODE, InvalidSample, StreamingEstimator
from ncd_ros.gait.model import GaitModel
from ncd_ros.ros.gait_phase_node import DEFAULT_NAMESPACE
from ncd_ros.ros.messages import INPUT_QOS, MODE_QOS, stamp_seconds, time_message
from ncd_ros.vocabulary import NS_PER_S

NO_STALE = 60000  # ms: tests that are not about staleness keep the stale timer out of the way


@pytest.fixture(scope="module")
def walk(dev_recordings):
    """Eight seconds of the post recording (not trained on): stamps, names, positions, stride in samples."""
    recording = dev_recordings[1]
    joints = recording.window(20, 8).joints
    stride_s = float(np.median(np.diff(recording.truth.events["left_heel_strike"])))
    stride = round(stride_s / np.median(np.diff(joints.stamps)))
    return joints.stamps, list(joints.joint_names), joints.positions, stride


def mirror(model: GaitModel, stamps, positions) -> list[int]:
    """What the node must answer for these samples: the estimator's mode, 255 for a rejected sample; the stamps
    as the message carries them (whole nanoseconds), since a gap of exactly ``max_gap_s`` may fall either way."""
    estimator = StreamingEstimator(model)
    modes = []
    for stamp, row in zip((stamp_seconds(time_message(s)) for s in stamps), positions, strict=True):
        try:
            modes.append(estimator.update(stamp, row).mode)
        except InvalidSample:
            modes.append(UNKNOWN_MODE)
    return modes


def samples_to_recover(modes, undisturbed, fault_end: int) -> int:
    """Samples after ``fault_end`` until the node's modes equal the undisturbed estimator's for good, but for a
    switch one sample early or late (the estimator restarts its joint-offset tracker at the training offsets,
    which then re-converges over seconds: near a mode boundary that moves a switch by a sample)."""
    modes, undisturbed = np.asarray(modes[fault_end:]), np.asarray(undisturbed[fault_end:])
    switches = np.flatnonzero(undisturbed[1:] != undisturbed[:-1]) + 1
    differs = np.flatnonzero(modes != undisturbed)
    jitter = np.isin(differs, switches) | np.isin(differs + 1, switches)
    lasting = differs[~jitter]
    return 0 if lasting.size == 0 else int(lasting[-1]) + 1


def assert_valid(modes, model: GaitModel) -> None:
    assert all(mode == UNKNOWN_MODE or 0 <= mode < model.n_modes for mode in modes)


def send_all(harness, stamps, names, positions) -> list[int]:
    return [harness.send(joint_state(s, names, row)) for s, row in zip(stamps, positions, strict=True)]


def test_publisher_dies_and_comes_back(start_node, dev_model_path, dev_model, walk):
    stamps, names, positions, stride = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=100)
    cut = len(stamps) // 3
    modes = send_all(harness, stamps[:cut], names, positions[:cut])

    harness.probe.destroy_publisher(harness.probe.joint_states)
    answers = len(harness.probe.modes)
    assert harness.spin_until(lambda: len(harness.probe.modes) > answers)  # no publisher: stale
    assert harness.probe.modes[answers:] == [UNKNOWN_MODE]
    harness.probe.joint_states = harness.probe.create_publisher(JointState, "/joint_states", 10)
    assert harness.spin_until(lambda: harness.probe.joint_states.get_subscription_count() > 0)
    resumed = stamps.copy()
    resumed[cut:] += 1.0  # the publisher was away for a second: its stamps went on
    modes += send_all(harness, resumed[cut:], names, positions[cut:])

    assert modes == mirror(dev_model, resumed, positions)
    recovered = samples_to_recover(modes, mirror(dev_model, stamps, positions), cut)
    print(f"publisher restart: back on the undisturbed modes after {recovered} samples (stride {stride})")
    assert recovered <= stride


def test_bursts_within_the_queue_and_stalls_change_nothing(start_node, dev_model_path, dev_model, walk):
    stamps, names, positions, _ = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    # Within both queues: the node's input and the probe's `mode` subscription (keep-last 10): in one executor
    # the node answers a whole burst before the probe reads, so a longer burst overflows the probe, not the node.
    burst = min(INPUT_QOS.depth, MODE_QOS.depth)
    for start in range(0, len(stamps), burst):
        expected = len(harness.probe.modes) + len(stamps[start:start + burst])
        for stamp, row in zip(stamps[start:start + burst], positions[start:start + burst], strict=True):
            harness.probe.joint_states.publish(joint_state(stamp, names, row))
        assert harness.spin_until(lambda expected=expected: len(harness.probe.modes) >= expected)
        if start // burst % 20 == 19:
            time.sleep(0.05)  # a stall: nothing arrives for 50 ms, then the stream goes on
    assert harness.probe.modes == mirror(dev_model, stamps, positions)


def test_a_burst_beyond_the_queue_loses_samples_but_the_node_recovers_within_a_stride(
        start_node, dev_model_path, dev_model, walk):
    stamps, names, positions, stride = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    first, last = len(stamps) // 4, len(stamps) // 4 + 20 * INPUT_QOS.depth
    modes = send_all(harness, stamps[:first], names, positions[:first])
    for stamp, row in zip(stamps[first:last], positions[first:last], strict=True):
        harness.probe.joint_states.publish(joint_state(stamp, names, row))
    harness.spin_until(lambda: False, timeout_s=1.0)  # take whatever survived the burst
    burst_answers = harness.probe.modes[len(modes):]
    modes_after = send_all(harness, stamps[last:], names, positions[last:])

    assert 1 <= len(burst_answers) <= last - first
    assert_valid(burst_answers + modes_after, dev_model)
    undisturbed = mirror(dev_model, stamps, positions)
    recovered = samples_to_recover(modes + [UNKNOWN_MODE] * (last - first) + modes_after, undisturbed, last)
    print(f"burst of {last - first}: {len(burst_answers)} modes reached the probe (its mode queue keeps the last "
          f"{MODE_QOS.depth}), back after {recovered} samples")
    assert recovered <= stride


@pytest.mark.parametrize("jump_s", [2.0, -2.0, -30.0])
def test_stamps_jumping_forward_or_back_recover_within_a_stride(
        start_node, dev_model_path, dev_model, walk, jump_s):
    """Forward: a gap, the estimator restarts. Back: a clock reset; one stray stamp back is only rejected."""
    stamps, names, positions, stride = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    jumped = stamps.copy()
    at = len(stamps) // 3
    jumped[at:] += jump_s
    stray = at // 2
    jumped[stray] -= 5.0  # and one stray stamp far back before that
    modes = send_all(harness, jumped, names, positions)

    assert modes[stray] == UNKNOWN_MODE
    assert modes == mirror(dev_model, jumped, positions)
    undisturbed = mirror(dev_model, stamps, positions)
    assert modes[:at] == [UNKNOWN_MODE if i == stray else m for i, m in enumerate(undisturbed[:at])]
    recovered = samples_to_recover(modes, undisturbed, at)
    print(f"stamps jumping {jump_s:+g} s: back on the undisturbed modes after {recovered} samples")
    assert recovered <= stride


def test_one_stray_stamp_far_ahead_costs_only_a_warm_up(start_node, dev_model_path, dev_model, walk):
    """The samples after it were rejected for max_gap_s (255 on every one), then the estimator restarted."""
    stamps, names, positions, stride = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    jumped = stamps.copy()
    stray = len(stamps) // 3
    jumped[stray] += 1000.0
    modes = send_all(harness, jumped, names, positions)

    assert modes == mirror(dev_model, jumped, positions)
    back = stray + dev_model.velocity_taps  # the stray sample, then a warm-up of the velocity window
    assert UNKNOWN_MODE not in modes[back:] and modes[stray:back] == [UNKNOWN_MODE] * (back - stray)
    recovered = samples_to_recover(modes, mirror(dev_model, stamps, positions), stray)
    print(f"one stray stamp +1000 s: back on the undisturbed modes after {recovered} samples")
    assert recovered <= stride


def test_stamps_up_to_the_end_of_builtin_time_publish_no_time_beyond_it(start_node, dev_model_path, dev_model, walk):
    """Forecasts past 2**31 s (2038 in system time) were published wrapped around to -2**31 s, and with rclpy's
    field checks on (ROS_PYTHON_CHECK_FIELDS) the assertion escaped the callback and ended the node."""
    stamps, names, positions, _ = walk
    late = stamps - stamps[-1] + (2**31 - 0.3)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    modes = send_all(harness, late, names, positions)
    harness.spin_until(lambda: False, timeout_s=0.2)  # the last events and forecasts on their way

    assert modes == mirror(dev_model, late, positions)
    published = [(stamp_seconds(m.time_ref), stamp_seconds(m.header.stamp))
                 for m in harness.probe.events + harness.probe.forecasts]
    assert len(harness.probe.events) > 10 and harness.probe.forecasts
    assert all(abs(time_ref - stamp) < 10.0 for time_ref, stamp in published)


def test_messages_without_a_stamp_are_timed_at_receipt(start_node, dev_model_path, dev_model, walk):
    """A driver that leaves header.stamp at 0: every sample after the first was rejected as not increasing (mode
    255 for good), although `ncd evaluate` times such a bag by its log time and scores it. The first is time 0
    (a stream may start there: test_gait_phase_node's replay of a recording from t = 0); the second in a row
    shows the stamps are not set."""
    stamps, names, positions, _ = walk
    # receipt times carry the test machine's stalls: a gap limit of 1 s keeps one from restarting the estimator
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE, diagnostics_period_s=0.2,
                         max_gap_ms=1000.0)
    period = float(np.median(np.diff(stamps)))
    count = round(3.0 / period)
    started = time.monotonic()
    modes = []
    for k, row in enumerate(positions[:count]):  # at the recording's rate, so that the receipt times are a clock
        time.sleep(max(0.0, started + k * period - time.monotonic()))
        modes.append(harness.send(joint_state(0.0, names, row)))
    assert harness.spin_until(lambda: any(diagnostic_values(status).get("stamped_at_receipt") == str(count - 1)
                                          for status in harness.probe.diagnostics))

    answered = sum(mode != UNKNOWN_MODE for mode in modes)
    print(f"without stamps: {answered} of {count} samples with a mode, {len(harness.probe.events)} events")
    assert answered >= 0.9 * count
    assert harness.probe.events and all(stamp_seconds(event.header.stamp) > 0 for event in harness.probe.events)

    # A rejected sample that carries a stamp, and a stamped JointState with some of the model's joints between the
    # samples, say nothing of whether this driver stamps: its next sample was time 0 (rejected as not
    # increasing), and with the other messages every one after it.
    assert harness.send(joint_state(123.0, names, [np.nan] * len(names))) == UNKNOWN_MODE
    started, later = time.monotonic(), []
    for k, row in enumerate(positions[count:count + 50]):
        time.sleep(max(0.0, started + k * period - time.monotonic()))
        later.append(harness.send(joint_state(0.0, names, row)))
        assert harness.send(joint_state(1000.0 + k * period, names[:1], row[:1])) == UNKNOWN_MODE  # missing_joint
    answering = next((k for k, mode in enumerate(later) if mode != UNKNOWN_MODE), len(later))  # a gap: a warm-up
    assert answering <= dev_model.velocity_taps and UNKNOWN_MODE not in later[answering:], later


def test_rate_changing_between_100_hz_and_1_khz(start_node, dev_model_path, dev_model, walking_dir, walk):
    """The stamps say 100 Hz, then 1 kHz (the same walk resampled), then 100 Hz again."""
    stamps, names, positions, stride = walk
    fast = resample_table(read_walking_table(walking_dir / "moore2015_s15_post.csv"), 1000.0).joints
    begin, end = stamps[len(stamps) // 3], stamps[len(stamps) // 2]
    inside = (fast.stamps >= begin) & (fast.stamps < end)
    before, after = stamps < begin, stamps >= end
    mixed_stamps = np.concatenate([stamps[before], fast.stamps[inside], stamps[after]])
    mixed_positions = np.concatenate([positions[before], fast.positions[inside], positions[after]])
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    modes = send_all(harness, mixed_stamps, names, mixed_positions)

    assert modes == mirror(dev_model, mixed_stamps, mixed_positions)
    undisturbed = mirror(dev_model, stamps, positions)
    # at 1 kHz: the mode of the last 100 Hz sample at or before each stamp, as the reference
    slow_index = np.searchsorted(stamps, fast.stamps[inside] + 1e-9) - 1
    fast_modes = np.asarray(modes[before.sum():before.sum() + inside.sum()])
    agreement = float(np.mean(fast_modes == np.asarray(undisturbed)[slow_index]))
    print(f"1 kHz stretch: {agreement:.1%} of samples in the 100 Hz reference's mode")
    assert np.all(fast_modes != UNKNOWN_MODE)
    back = samples_to_recover(modes[-after.sum():], undisturbed[-after.sum():], 0)
    print(f"back at 100 Hz: on the undisturbed modes after {back} samples")
    assert back <= stride


@pytest.fixture(scope="module")
def other_model_path(dev_recordings, tmp_path_factory):
    """A second real model (trained on the post recording) to swap in."""
    from ncd_ros.gait.training import GaitNCD

    path = tmp_path_factory.mktemp("models") / "post_5_25.npz"
    GaitNCD().fit(dev_recordings[1].window(5, 20)).model_.save(path)
    return path


def test_a_model_swap_mid_stride_starts_the_new_model_cleanly(
        start_node, dev_model_path, other_model_path, dev_recordings, walk):
    stamps, names, positions, stride = walk
    truth = dev_recordings[1].truth.events
    heel = truth["left_heel_strike"][truth["left_heel_strike"] > stamps[len(stamps) // 3]][0]
    toe = truth["left_toe_off"][truth["left_toe_off"] > heel][0]
    swap = int(np.searchsorted(stamps, (heel + toe) / 2))  # in the middle of the left stance
    other = GaitModel.load(other_model_path)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    send_all(harness, stamps[:swap], names, positions[:swap])
    events_before = len(harness.probe.events)

    [result] = harness.set_parameters(model_path=str(other_model_path))
    modes = send_all(harness, stamps[swap:], names, positions[swap:])

    assert result.successful, result.reason
    fresh = StreamingEstimator(other).run(stamps[swap:], positions[swap:])
    assert modes == fresh.modes.tolist()  # the new model from a clean start, nothing of the old one
    assert harness.spin_until(lambda: len(harness.probe.events) >= events_before + len(fresh.events))
    assert len(harness.probe.events) == events_before + len(fresh.events)
    recovered = samples_to_recover(modes, mirror(other, stamps, positions)[swap:], 0)
    print(f"model swap mid-stride: on the new model's running modes after {recovered} samples")
    assert recovered <= stride


class SlowSubscriber(Node):
    """A ``mode`` subscriber that takes 20 ms per message (20 times the 1 ms it gets at 1 kHz), in its own thread."""

    def __init__(self, context):
        super().__init__("slow_subscriber", context=context)
        self.received = 0
        self.create_subscription(UInt8, f"{DEFAULT_NAMESPACE}/mode", self._on_mode, MODE_QOS)
        self.executor_ = SingleThreadedExecutor(context=context)
        self.executor_.add_node(self)
        self._running = True
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_mode(self, _msg: UInt8) -> None:
        time.sleep(0.02)
        self.received += 1

    def _spin(self) -> None:
        while self._running and rclpy.ok(context=self.context):
            self.executor_.spin_once(timeout_sec=0.05)

    def stop(self) -> None:
        self._running = False
        self._thread.join(timeout=TIMEOUT_S)
        self.executor_.shutdown()
        self.destroy_node()


def test_a_slow_subscriber_does_not_slow_the_node_or_change_its_answers(
        start_node, ros_test_context, dev_model_path, dev_model, walk):
    stamps, names, positions, _ = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    slow = SlowSubscriber(ros_test_context)
    try:
        assert harness.spin_until(lambda: harness.node.count_subscribers(f"{DEFAULT_NAMESPACE}/mode") >= 2)
        modes = send_all(harness, stamps, names, positions)
    finally:
        slow.stop()
    assert modes == mirror(dev_model, stamps, positions)
    print(f"slow subscriber: the node answered all {len(modes)} samples; the slow one took {slow.received}")
    assert slow.received < len(modes)  # it really was behind while the node went on


# --- the node's message handler, fuzzed --------------------------------------------------------------------
FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def joint_state_messages(draw, names: list[str], rows: np.ndarray) -> JointState:
    """A JointState anything may be wrong with: names (missing, extra, repeated), array lengths, values, stamp."""
    message_names = draw(st.one_of(st.permutations(names).map(list),
                                   st.lists(st.sampled_from([*names, "ankle", ""]), max_size=6)))
    size = max(0, len(message_names) + draw(st.sampled_from([0, 0, 0, -1, 1])))
    row = rows[draw(st.integers(0, len(rows) - 1))]
    real = [float(row[names.index(n)]) if n in names else 0.0 for n in message_names] + [0.0] * size
    positions = draw(st.one_of(st.just(real[:size]), st.lists(FLOATS, min_size=size, max_size=size)))
    velocities = draw(st.one_of(st.just([]), st.lists(FLOATS, min_size=size, max_size=size),
                                st.lists(FLOATS, max_size=3)))
    msg = JointState(name=message_names, position=positions, velocity=velocities,
                     effort=draw(st.lists(FLOATS, max_size=3)))
    # sec up to 2**30 leaves room (int32) for the clean streams after; (0, 0) twice in a row is no stamp, timed at
    # receipt (test_messages_without_a_stamp_are_timed_at_receipt)
    msg.header.stamp.sec, msg.header.stamp.nanosec = draw(st.tuples(
        st.integers(-2**31, 2**30), st.integers(0, 2**32 - 1)).filter(lambda stamp: stamp != (0, 0)))
    return msg


def test_fuzzed_joint_states_each_get_one_valid_answer_and_the_node_goes_on(start_node, dev_model_path,
                                                                            dev_model, walk):
    """One running node for every example: it answers each message with one mode of the model or 255, exactly
    as an estimator fed the same messages answers them, and after each example a clean stream (after a gap) too
    (the gap restarts the filters; the offsets tracked from the accepted messages carry over)."""
    stamps, names, positions, _ = walk
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE)
    twin = StreamingEstimator(dev_model)
    latest = [0.0]

    def twin_answer(msg: JointState) -> int:
        try:
            if msg.header.stamp.nanosec >= NS_PER_S:  # the node refuses it before its estimator
                return UNKNOWN_MODE
            return twin.update(stamp_seconds(msg.header.stamp), *harness.node._pipeline.select(msg)).mode
        except InvalidSample:
            return UNKNOWN_MODE
        except Exception:  # the node restarts its estimator on a fault too
            twin.reset()
            return UNKNOWN_MODE

    @settings(max_examples=120, deadline=None, derandomize=True, database=None)
    @given(messages=st.lists(joint_state_messages(names, positions), min_size=1, max_size=4))
    def each_answered(messages):
        for msg in messages:
            if not set(msg.name) & set(names):  # another publisher's JointState: counted, not answered
                expected = harness.node._ignored + 1
                harness.probe.joint_states.publish(msg)
                assert harness.spin_until(lambda expected=expected: harness.node._ignored == expected)
                continue
            mode = harness.send(msg)
            assert mode == UNKNOWN_MODE or 0 <= mode < dev_model.n_modes
            assert mode == twin_answer(msg)
            latest[0] = max(latest[0], stamp_seconds(msg.header.stamp))
        clean = stamps[:8] - stamps[0] + latest[0] + 1.0
        answers = send_all(harness, clean, names, positions[:8])
        assert answers == [twin_answer(joint_state(s, names, row)) for s, row in zip(clean, positions[:8],
                                                                                    strict=True)]
        assert UNKNOWN_MODE not in answers[dev_model.velocity_taps - 1:]  # a mode once the velocity window is full
        latest[0] = clean[-1]

    each_answered()


@pytest.mark.soak
def test_a_one_minute_soak_at_500_hz_loses_nothing_and_keeps_memory_flat(dev_model_path, walking_dir, tmp_path):
    """``scripts/soak_node.py`` briefly (``pytest -m soak``); the README figures come from its 30-minute run."""
    report = tmp_path / "soak.json"
    subprocess.run([sys.executable, "scripts/soak_node.py", "--minutes", "1", "--phase-seconds", "30",
                    "--model", str(dev_model_path), "--recording", str(walking_dir / "moore2015_s15_pre.csv"),
                    "--json", str(report)], cwd=REPO, check=False, timeout=600)
    summary = json.loads(report.read_text())["summary"]
    print(json.dumps(summary, indent=2))
    assert summary["sent"] == 2 * 30 * 500 and summary["lost"] == 0
    assert summary["rejected"] == 0 and summary["dropped"] == 0 and summary["events"] > 0
    assert summary["rss_growth_mb"] <= 5.0
