"""No parameter call or input stream can stop, hang or grow the gait-phase node; every node stops cleanly.

In-process (ros_harness): each crafted or unreadable model file set through the parameter service is refused
and the node answers the next 100 good samples exactly as before; the input layout cache stays bounded; the
spin loop hands the heap a burst left free back to the system once the burst is over; hostile names reach the
logs escaped and bounded, and joint_names the CLI refuses are refused; the SLIP controller ignores states no
hopper can be in. As real processes (the installed executables): the gait node's RSS returns to its start after a
flood; SIGINT and SIGTERM while input flows end every node with exit 0 and no traceback, and a SLIP simulator
given an impossible rate refuses to start in one line.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from ros_harness import (  # noqa: F401 (the fixtures start_node, ros_test_context)
    DOMAIN_ID,
    TIMEOUT_S,
    LogProbe,
    NodeHarness,
    joint_state,
    ros_context,
    ros_test_context_fixture,
    start_node_fixture,
)
from sensor_msgs.msg import JointState
from test_model_safety import crafted, npy_bytes, zip_model

from ncd_ros.errors import InputDataError
from ncd_ros.gait.estimator import UNKNOWN_MODE, StreamingEstimator
from ncd_ros.ros.gait_phase_node import MAX_LAYOUT_NAMES, MAX_LAYOUTS, GaitPhaseNode, _Pipeline, build_pipeline
from ncd_ros.ros.messages import INPUT_QOS, stamp_seconds
from ncd_ros.ros.runtime import FreedHeapReturner, unless_shut_down

NO_STALE_MS = 60000
GOOD_SAMPLES = 100
MB = 2**20
BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def good(dev_recordings):
    """100 good samples of the post recording (not trained on)."""
    joints = dev_recordings[1].window(20, 2).joints
    return joints.stamps[:GOOD_SAMPLES], list(joints.joint_names), joints.positions[:GOOD_SAMPLES]


def refused_files(dev_model_path: Path, folder: Path) -> dict[str, Path]:
    """Every kind of file that once crashed or hung the node when set as model_path (and a few more)."""
    files = {}
    nested = b"[" * 100_000 + b"]" * 100_000
    files["nested header"] = zip_model(folder / "nested.npz", {
        "header.npy": npy_bytes(np.frombuffer(nested, np.uint8)), "checksum.npy": npy_bytes(np.zeros(64, np.uint8))})

    with zipfile.ZipFile(dev_model_path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    files["string member"] = zip_model(folder / "text.npz", {**members, "extra.npy": npy_bytes(np.array(["a"]))})
    files["structured member"] = zip_model(folder / "structured.npz", {
        **members, "extra.npy": npy_bytes(np.zeros(2, dtype=[("a", "<f8"), ("b", "<i4")]))})
    files["header not .npy"] = zip_model(folder / "raw_header.npz", {
        "header": members["header.npy"], **{k: v for k, v in members.items() if k != "header.npy"}})

    def taps(header):
        header["velocity_taps"] = 10**9
    files["velocity taps 10**9"] = crafted(dev_model_path, folder / "taps.npz", header_change=taps)

    def cubic(header):
        header["joint_names"] = [f"j{i}" for i in range(64)]
        header["channels"] = [{"name": "all", "joint_indices": list(range(64)), "basis": "constant+cubic",
                               "n_modes": 2, "n_features": 357_761}]
        header["transitions"] = []
    files["cubic lift on 128 coordinates"] = crafted(dev_model_path, folder / "cubic.npz", header_change=cubic)
    files["directory"] = folder
    files["missing"] = folder / "missing.npz"
    return files


def test_every_refused_model_file_leaves_the_node_answering_every_good_sample(
        start_node, dev_model_path, dev_model, good, tmp_path):
    stamps, names, positions = good
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    files = refused_files(dev_model_path, tmp_path)
    offset = 0.0
    estimator = StreamingEstimator(dev_model)  # fed what the node is fed: the node's estimator is still the first
    for case, path in files.items():
        [result] = harness.set_parameters(model_path=str(path))
        assert not result.successful, case
        assert str(path) in result.reason, (case, result.reason)
        assert harness.node.get_parameter("model_path").value == str(dev_model_path)
        offset += 10.0  # each round after a gap: a warm-up again
        modes = [harness.send(joint_state(s + offset, names, row)) for s, row in zip(stamps, positions, strict=True)]
        expected = [estimator.update(s + offset, row).mode for s, row in zip(stamps, positions, strict=True)]
        assert len(modes) == GOOD_SAMPLES and modes == expected, case
        assert harness.node._pipeline.estimator.offset_drift == estimator.offset_drift, case


def test_a_fifo_as_model_path_is_refused_without_blocking_the_node(start_node, dev_model_path, good, tmp_path):
    """The load blocked in open() on the executor thread: afterwards 0 of 100 good samples were answered."""
    stamps, names, positions = good
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    fifo = tmp_path / "model.fifo"
    os.mkfifo(fifo)
    done, writer_needed = threading.Event(), threading.Event()

    def free_a_blocked_reader() -> None:  # without the fix this writer frees the node (and the test fails)
        if done.wait(TIMEOUT_S):
            return
        writer_needed.set()
        while not done.is_set():
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:  # ENXIO: nobody reading yet
                time.sleep(0.01)
    threading.Thread(target=free_a_blocked_reader, daemon=True).start()
    [result] = harness.set_parameters(model_path=str(fifo))
    done.set()
    assert not writer_needed.is_set(), "the node blocked in open() on a FIFO"
    assert not result.successful and "FIFO" in result.reason
    modes = [harness.send(joint_state(s, names, row)) for s, row in zip(stamps, positions, strict=True)]
    assert len(modes) == GOOD_SAMPLES


def test_model_path_alone_is_accepted_when_joint_names_already_names_the_new_models_joints(
        start_node, dev_model_path, dev_model, good, tmp_path):
    stamps, _, positions = good
    renamed = [f"{name}_2" for name in dev_model.joint_names]
    other_path = tmp_path / "renamed.npz"
    replace(dev_model, joint_names=tuple(renamed)).save(other_path)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    [remap] = harness.set_parameters(joint_names=renamed)  # the publisher renames its joints first
    assert remap.successful, remap.reason

    [result] = harness.set_parameters(model_path=str(other_path))

    assert result.successful, result.reason
    modes = [harness.send(joint_state(s, renamed, row)) for s, row in zip(stamps, positions, strict=True)]
    assert modes == [StreamingEstimator(dev_model).run(stamps, positions).modes[i] for i in range(len(stamps))]


def test_a_model_with_other_joints_still_needs_joint_names(start_node, dev_model_path, dev_model, tmp_path):
    other_path = tmp_path / "renamed.npz"
    replace(dev_model, joint_names=tuple(f"{n}_2" for n in dev_model.joint_names)).save(other_path)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    [result] = harness.set_parameters(model_path=str(other_path))
    assert not result.successful and "set joint_names together with model_path" in result.reason


def test_the_input_layout_cache_stays_bounded_under_ever_new_name_tuples(dev_model_path, dev_model):
    """20,000 distinct name tuples grew the cache (and RSS) by 120 MB, never returned."""
    pipeline: _Pipeline = build_pipeline(
        {"model_path": str(dev_model_path), "joint_names": list(dev_model.joint_names), "min_dwell_ms": -1.0,
         "max_gap_ms": -1.0, "forecast_history": 8}, dev_model)
    names = list(dev_model.joint_names)
    for i in range(5000):
        message = JointState(name=[*names, f"extra{i}"], position=[0.0] * (len(names) + 1))
        positions, _ = pipeline.select(message)
        assert positions == [0.0] * len(names)
        assert len(pipeline.layouts) <= MAX_LAYOUTS


def test_a_message_of_more_names_than_a_robot_has_joints_is_read_but_not_remembered(dev_model_path, dev_model):
    """Sixteen messages of 100,000 new names each were remembered whole: RSS +114 MB, kept under normal input."""
    pipeline: _Pipeline = build_pipeline(
        {"model_path": str(dev_model_path), "joint_names": list(dev_model.joint_names), "min_dwell_ms": -1.0,
         "max_gap_ms": -1.0, "forecast_history": 8}, dev_model)
    names = list(dev_model.joint_names)
    for size in (MAX_LAYOUT_NAMES, MAX_LAYOUT_NAMES + 1):
        extra = [f"extra{i}" for i in range(size - len(names))]
        message = JointState(name=[*extra, *names], position=[9.0] * len(extra) + [0.5] * len(names))
        positions, _ = pipeline.select(message)
        assert positions == [0.5] * len(names)
    assert [len(layout) for layout in pipeline.layouts] == [MAX_LAYOUT_NAMES]


# A JointState's names as a hostile publisher sends them: a forged log line with an escape sequence, names of
# megabytes, and more names than any robot has joints.
FORGED = ["left_hip\x1b[2J\x1b[31m", "left_knee\n[ERROR] [1798209000.000000000] [gait.gait_phase_node]: FORGED LINE",
          "right_hip", "right_knee"]
HUGE = ["n" * 2_000_000 + str(i) for i in range(5)]
MANY = [f"joint_{i:06d}" for i in range(200_000)]
MAX_LOG_LINE = 2000  # characters: ten names of 60 and the sentence around them


def assert_escaped_and_bounded(line: str) -> None:
    assert "\n" not in line and "\x1b" not in line, line
    assert len(line) <= MAX_LOG_LINE, len(line)


# with one of the model's joints, so that the message is a refused sample, not another publisher's (ignored)
@pytest.mark.parametrize(("names", "shown"), [(FORGED, "'left_knee\\n[ERROR] [1798209"),
                                              ([*HUGE, "left_hip"], "nnn...nnn"),
                                              ([*MANY, "left_hip"], "'joint_000009' and 199991 more")],
                         ids=["forged line", "5 names of 2 MB", "200,000 names"])
def test_the_gait_node_logs_a_messages_names_escaped_and_bounded(start_node, dev_model_path, names, shown):
    """The names of a refused sample reached the log raw and whole: a newline forged a log line of the node's own,
    five names of 2,000,000 characters made one line of 10 MB."""
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    logs = LogProbe(harness.context)
    harness.executor.add_node(logs)
    assert harness.send(joint_state(1.0, names, [0.1] * len(names))) == UNKNOWN_MODE
    assert harness.spin_until(lambda: logs.of("gait.gait_phase_node", "rejected (missing_joint)"))
    [line] = logs.of("gait.gait_phase_node", "rejected (missing_joint)")
    assert_escaped_and_bounded(line)
    assert shown in line
    logs.destroy_node()


def test_the_slip_nodes_log_a_messages_names_escaped_and_bounded(slip_model_path):
    """A state or a control of 200,000 names was one /rosout line of 11.4 MB, names with a newline or an escape
    sequence reached it raw."""
    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode
    from ncd_ros.ros.slip_sim_node import SlipSimNode

    with ros_context() as context:
        simulator = SlipSimNode(context=context)
        controller = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
            "model_path", value=str(slip_model_path))])
        logs = LogProbe(context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(logs)
        message = JointState(name=[*FORGED, *MANY], position=[0.0] * 5, effort=[0.0] * 2)
        message.header.stamp = stamp(0.0)
        simulator.on_control(message)
        controller.on_state(message)
        deadline = time.monotonic() + TIMEOUT_S
        while not (logs.of("slip_sim_node", "ignoring") and logs.of("slip_mpc_node", "ignoring")) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        lines = logs.of("slip_sim_node", "ignoring") + logs.of("slip_mpc_node", "ignoring")
        executor.shutdown()
        for node in (logs, controller, simulator):
            node.destroy_node()
    assert len(lines) == 2
    for line in lines:
        assert_escaped_and_bounded(line)
        assert "'left_knee\\n[ERROR] [1798209" in line and "'joint_000005' and 199994 more" in line
    assert (simulator.ignored_controls.count, controller.ignored_states.count) == (1, 1)


def test_joint_names_the_cli_refuses_are_refused_by_name(start_node, ros_test_context, dev_model_path, dev_model,
                                                         good):
    """An empty, blank, control-character or invisible name was accepted as joint_names: every later sample was
    rejected as missing_joint. A refusal quoted the whole request: five names of 2,000,000 characters, a reason of
    10 MB."""
    stamps, names, positions = good
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    for bad in ("", " ", "\x1b[2J", "\u200b"):
        [result] = harness.set_parameters(joint_names=[bad, *dev_model.joint_names[1:]])
        assert not result.successful, repr(bad)
        assert result.reason.startswith("joint_names: ") and repr(bad) in result.reason, result.reason
    [result] = harness.set_parameters(joint_names=HUGE)
    assert not result.successful and "joint_names" in result.reason and len(result.reason) <= MAX_LOG_LINE
    assert harness.node.get_parameter("joint_names").value == list(dev_model.joint_names)
    modes = [harness.send(joint_state(s, names, row)) for s, row in zip(stamps, positions, strict=True)]
    assert modes == list(StreamingEstimator(dev_model).run(stamps, positions).modes)
    with pytest.raises(InputDataError, match=r"^joint_names: joint names '' hold"):  # and at start-up
        GaitPhaseNode(context=ros_test_context, parameter_overrides=[
            rclpy.parameter.Parameter("model_path", value=str(dev_model_path)),
            rclpy.parameter.Parameter("joint_names", value=["", *dev_model.joint_names[1:]])])


class FakeHeap:
    """RSS as the returner reads it, a malloc_trim that hands back what was freed (``freed``), and a clock
    ticking by the returner's period."""

    def __init__(self, rss_mb: float, trim: bool = True) -> None:
        self.rss = int(rss_mb * MB)
        self.freed = 0
        self.trims = 0
        self.now = 0.0
        self.returner = FreedHeapReturner(threshold_mb=4.0, period_s=0.25, settle_s=1.0, max_wait_s=8.0,
                                          trim=self.trim if trim else None, resident=lambda: self.rss)

    def trim(self, _pad: int) -> int:
        self.trims += 1
        self.rss -= self.freed
        self.freed = 0
        return 1

    def tick(self, grow_mb: float = 0.0) -> tuple[int, int, float] | None:
        self.rss += int(grow_mb * MB)
        self.now += 0.25
        return self.returner.check(self.now)


def test_a_node_at_its_steady_rate_is_never_trimmed():
    heap = FakeHeap(70.0)
    results = [heap.tick(3.0 / 4000) for _ in range(4000)]  # 1000 s, creeping up 3 MB (buffers filling)
    assert results == [None] * 4000 and heap.trims == 0


def test_the_heap_a_burst_left_free_is_returned_once_the_burst_is_over():
    heap = FakeHeap(70.0)
    settled = [heap.tick() for _ in range(8)]
    flood = [heap.tick(0.75) for _ in range(40)]  # a 10 s flood: the events queue grows 3 MB/s
    heap.freed = heap.rss - int(70.5 * MB)  # the node has caught up: the queue is free, but still resident
    results = [heap.tick() for _ in range(40)]
    trims = [result for result in results if result is not None]
    assert settled + flood == [None] * 48, "trimmed before or during the burst"
    assert len(trims) == 1 and results.index(trims[0]) <= 4  # within the settling second
    before, after, _ = trims[0]
    assert before - after == 30 * MB - MB // 2 and heap.rss == after


def test_memory_in_use_is_retried_with_doubling_waits_and_returned_once_freed():
    heap = FakeHeap(70.0)
    for _ in range(8):
        heap.tick()
    heap.rss += 20 * MB  # a larger model, say: nothing of it is free
    times = [heap.now for _ in range(240) if heap.tick() is not None]
    gaps = np.diff(times).tolist()
    assert len(times) >= 5 and gaps[:3] == [1.0, 2.0, 4.0] and max(gaps) == 8.0
    heap.freed = 20 * MB  # the model replaced again: freed, still resident
    later = [heap.tick() for _ in range(40)]
    assert any(result is not None for result in later) and heap.rss == 70 * MB


def test_without_malloc_trim_the_returner_does_nothing():
    heap = FakeHeap(70.0, trim=False)
    assert [heap.tick(10.0 if tick < 4 else 0.0) for tick in range(20)] == [None] * 20


# --- real processes -----------------------------------------------------------------------------------------
def node_environment() -> dict[str, str]:
    return {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN_ID), "PYTHONUNBUFFERED": "1",
            "AMENT_PREFIX_PATH": str(BIN.parent)}


def start(executable: str, *ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / executable), "--ros-args", *ros_args], env=node_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop(process: subprocess.Popen, signum: int) -> tuple[int, str]:
    process.send_signal(signum)
    try:
        _, stderr = process.communicate(timeout=TIMEOUT_S * 2)
    except subprocess.TimeoutExpired:
        process.kill()
        _, stderr = process.communicate()
        return -999, stderr
    return process.returncode, stderr


@pytest.fixture(scope="module")
def slip_model_path(tmp_path_factory) -> Path:
    from ncd_ros.slip.expert import simulate_raibert
    from ncd_ros.slip.learn import train

    return train(simulate_raibert(30.0, seed=0)).save(tmp_path_factory.mktemp("slip") / "slip.npz")


def rss_bytes(pid: int) -> int:
    return int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def subscribed_publisher(context) -> tuple[Node, Publisher]:
    """A probe node and its JointState publisher, once the node under test has subscribed to it."""
    probe = rclpy.create_node("flood", context=context)
    publisher = probe.create_publisher(JointState, "/joint_states", INPUT_QOS)
    deadline = time.monotonic() + TIMEOUT_S * 3
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert publisher.get_subscription_count() > 0, "the node never subscribed"
    return probe, publisher


def test_the_gait_nodes_rss_returns_to_its_start_after_a_flood(dev_model_path, good):
    """A flood far above the node's rate left the EventsExecutor's freed queue resident: +25-50 MB for good."""
    stamps, names, positions = good
    node = start("gait_phase_node", "-p", f"model_path:={dev_model_path}", "-p", f"stale_timeout_ms:={NO_STALE_MS}")
    with ros_context() as context:
        probe, publisher = subscribed_publisher(context)
        messages = [joint_state(float(stamps[i]), names, positions[i]) for i in range(len(stamps))]
        for message in messages:  # warm-up at a pace the node keeps
            publisher.publish(message)
            time.sleep(0.002)
        time.sleep(1.0)
        start_rss = peak = rss_bytes(node.pid)
        for sent in range(150_000):
            publisher.publish(messages[sent % len(messages)])
            if sent % 5000 == 0:
                peak = max(peak, rss_bytes(node.pid))
        peak = max(peak, rss_bytes(node.pid))
        deadline = time.monotonic() + TIMEOUT_S
        while rss_bytes(node.pid) > start_rss + 8 * MB and time.monotonic() < deadline:
            time.sleep(0.1)
        end_rss = rss_bytes(node.pid)
        code, stderr = stop(node, signal.SIGTERM)
        probe.destroy_node()
    assert code == 0, stderr
    if peak < start_rss + 12 * MB:
        pytest.skip(f"the flood did not outrun the node here (RSS +{(peak - start_rss) / MB:.1f} MB at most)")
    assert end_rss <= start_rss + 8 * MB, (
        f"RSS {start_rss / MB:.1f} MB at the start, {peak / MB:.1f} in the flood, {end_rss / MB:.1f} after it")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_gait_node_stops_with_exit_0_on_a_signal_while_input_floods_in(signum, dev_model_path, good):
    stamps, names, positions = good
    node = start("gait_phase_node", "-p", f"model_path:={dev_model_path}", "-p", f"stale_timeout_ms:={NO_STALE_MS}")
    with ros_context() as context:
        probe, publisher = subscribed_publisher(context)
        sent, stop_at = 0, None
        while stop_at is None or time.monotonic() < stop_at:
            index = sent % len(stamps)
            publisher.publish(joint_state(float(stamps[index]) + 10.0 * (sent // len(stamps)), names,
                                          positions[index]))
            sent += 1
            if sent == 3000:  # the node is busy answering: signal it mid-stream, and keep sending for 1 s
                node.send_signal(signum)
                stop_at = time.monotonic() + 1.0
        code, stderr = stop(node, signum)
        probe.destroy_node()
    assert code == 0, stderr
    # Ctrl-C's KeyboardInterrupt raised inside a callback was printed by the EventsExecutor as FATAL with a stack
    assert "Traceback" not in stderr and "FATAL" not in stderr, stderr


def test_a_timer_that_fires_as_a_signal_shuts_the_context_down_is_no_fault(dev_model_path, good):
    """The stale check and the diagnostics log and publish; fired just after the signal shut the context down
    (the replay stopped at the same Ctrl-C, so the input went stale), each raised `publisher's context is
    invalid`, which the EventsExecutor printed as FATAL with a traceback (once in about 30 stops)."""
    stamps, names, positions = good
    with ros_context() as context:
        harness = NodeHarness(context, {"model_path": str(dev_model_path), "stale_timeout_ms": 100})
        for stamp, row in zip(stamps[:20], positions[:20], strict=True):
            harness.send(joint_state(float(stamp), names, row))
        time.sleep(0.2)  # stale by now: the check logs and publishes 255
        with pytest.raises(ZeroDivisionError):  # while the context is up, a fault of the callback raises
            unless_shut_down(harness.node, lambda: 1 / 0)()
        callbacks = [timer.callback for timer in harness.node.timers]
        context.shutdown()
        assert len(callbacks) == 2
        for callback in callbacks:
            callback()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_slip_nodes_stop_with_exit_0_on_a_signal_while_they_hop(signum, slip_model_path):
    simulator = start("slip_sim_node", "-p", "rate_hz:=200.0")
    controller = start("slip_mpc_node", "-p", f"model_path:={slip_model_path}")
    time.sleep(4.0)  # discovery, then controls answering states at 200 Hz
    assert simulator.poll() is None and controller.poll() is None
    mpc_code, mpc_stderr = stop(controller, signum)
    sim_code, sim_stderr = stop(simulator, signum)
    assert (mpc_code, sim_code) == (0, 0), mpc_stderr + sim_stderr
    assert "Traceback" not in mpc_stderr + sim_stderr


@pytest.mark.parametrize(("executable", "arguments", "named"), [
    ("slip_sim_node", ["-p", "rate_hz:=0.0"], "rate_hz"), ("slip_sim_node", ["-p", "rate_hz:=1e9"], "rate_hz"),
    ("slip_sim_node", ["-p", "rate_hz:=1e-12"], "rate_hz"),  # inside (0, 10000], yet no timer of that period
    ("slip_sim_node", ["-p", "rate_hz:=-5.0"], "rate_hz"),
    ("slip_sim_node", ["-p", "rate_hz:=100"], "rate_hz"),  # an integer for a double
    ("slip_sim_node", ["-p", "initial_height:=0.1"], "initial_height"),  # below the fall height: fallen at start
    ("gait_phase_node", ["-p", "stale_timeout_ms:=0"], "stale_timeout_ms"),  # outside the declared range
    ("gait_phase_node", ["-p", "input_topic:=bad//t"], "topic"),
    ("gait_phase_node", ["--params-file", "/nonexistent/params.yaml"], "params file"),
    ("gait_phase_node", ["-p", "qos_overrides./joint_states.subscription.depth:=-1"], "qos_overrides"),
    ("gait_phase_node", ["-p", "qos_overrides./joint_states.subscription.depth:=99999999999"], "qos_overrides"),
    ("gait_phase_node", ["-p", "qos_overrides./joint_states.subscription.reliability:=bogus"], "qos_overrides"),
])
def test_a_node_refuses_a_start_up_parameter_it_cannot_use_in_one_line(executable, arguments, named, dev_model_path):
    """A wrong type, a value out of the declared range, an invalid topic name, a missing params file or a QoS
    override rclpy cannot apply were rclpy tracebacks (exit 1)."""
    model = ["-p", f"model_path:={dev_model_path}"] if executable == "gait_phase_node" else []
    result = subprocess.run([str(BIN / executable), "--ros-args", *model, *arguments], env=node_environment(),
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert named in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_the_slip_nodes_refuse_parameter_changes_they_would_ignore(slip_model_path):
    """Read at start only: a change at run time was accepted (successful=True) and had no effect."""
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode
    from ncd_ros.ros.slip_sim_node import SlipSimNode

    with ros_context() as context:
        simulator = SlipSimNode(context=context)
        controller = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
            "model_path", value=str(slip_model_path))])
        [rate] = simulator.set_parameters([rclpy.parameter.Parameter("rate_hz", value=50.0)])
        [speed] = controller.set_parameters([rclpy.parameter.Parameter("target_speed", value=0.8)])
        assert not rate.successful and not speed.successful
        assert simulator.simulator.dt == 0.01 and controller.get_parameter("target_speed").value == 0.4
        simulator.destroy_node()
        controller.destroy_node()


def test_the_slip_controller_answers_only_newer_states_and_reads_them_by_name(slip_model_path):
    """Older stamps were answered too, a state named in another order was read by position, and one of 1e300
    (finite) was answered."""
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode
    from ncd_ros.slip.dynamics import STATE_NAMES

    state = [0.0, 0.4, 1.6, 0.0, 0.0]

    def replies_to(messages: list[tuple[float, list[str], list[float]]]) -> list[JointState]:
        with ros_context() as context:
            node = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
                "model_path", value=str(slip_model_path))])
            replies: list[JointState] = []
            node.control_publisher.publish = replies.append
            for at, names, position in messages:
                node.on_state(JointState(header=Header(stamp=stamp(at)), name=names, position=position))
            node.destroy_node()
        return replies

    replies = replies_to([(0.05, [], state), (0.01, [], state),  # older than the one answered: ignored
                          (0.06, list(reversed(STATE_NAMES)), state[::-1]),  # named, in another order
                          (0.07, ["a", "b", "c", "d", "e"], state),  # not the state's names
                          (0.08, [], [0.0, 0.4, 1e300, 0.0, 0.0])])  # no hopper is there
    assert [stamp_seconds(reply.header.stamp) for reply in replies] == pytest.approx([0.05, 0.06])
    in_order = replies_to([(0.05, [], state), (0.06, list(STATE_NAMES), state)])
    assert [reply.effort for reply in replies] == [reply.effort for reply in in_order]


def test_the_slip_controller_takes_a_state_far_back_as_a_new_time_base(slip_model_path):
    """A restarted simulator (time back to 0) or one stray stamp far ahead once left the controller ignoring
    every state after it: the loop stopped for good, silently."""
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode

    state = [0.0, 0.4, 1.6, 0.0, 0.0]
    with ros_context() as context:
        node = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
            "model_path", value=str(slip_model_path))])
        replies: list[JointState] = []
        node.control_publisher.publish = replies.append
        for at in (5.0, 4.99, 2**31 - 1.0, 5.01, 5.02, 0.0):  # late, stray far ahead, back on time, restarted
            node.on_state(JointState(header=Header(stamp=stamp(at)), position=state))
        invalid = Header(stamp=stamp(0.5))
        invalid.stamp.nanosec = 4_000_000_000  # not a time: it would read as 4 s ahead
        node.on_state(JointState(header=invalid, position=state))
        node.on_state(JointState(header=Header(stamp=stamp(0.01)), position=state))
        node.destroy_node()
    assert [stamp_seconds(reply.header.stamp) for reply in replies] == pytest.approx(
        [5.0, 2**31 - 1.0, 5.01, 5.02, 0.0, 0.01])


def test_the_slip_simulator_ignores_a_control_stamped_after_its_time(slip_model_path):
    """A control stamped far ahead (or with nanosec >= 1e9) once became the standing control: in lockstep the
    hopper never moved again, free running it hopped on with that control and fell."""
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_sim_node import SlipSimNode

    def control(at: float, nanosec: int | None = None) -> JointState:
        header = Header(stamp=stamp(at))
        if nanosec is not None:
            header.stamp.nanosec = nanosec
        return JointState(header=header, name=["u_s", "u_t"], effort=[1.0, 0.0])

    with ros_context() as context:
        node = SlipSimNode(context=context, parameter_overrides=[rclpy.parameter.Parameter("lockstep", value=True)])
        node.publish_state = lambda: None
        node.on_control(control(0.0))
        for stray in (control(2**31 - 1.0), control(0.0, nanosec=4_000_000_000), control(0.02)):
            node.on_control(stray)
        node.on_control(control(0.01))
        simulated, ignored = node.simulator.time, node.ignored_controls.count
        node.destroy_node()
    assert simulated == pytest.approx(0.02) and ignored == 3


def test_the_slip_simulator_says_once_that_the_hopper_fell():
    """Fallen, it published the state lying on the ground at its rate, which looked like a running simulation, and
    said nothing (free-running on a busy machine it falls within seconds)."""
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_sim_node import SlipSimNode

    with ros_context() as context:
        node = SlipSimNode(context=context, parameter_overrides=[rclpy.parameter.Parameter("lockstep", value=True)])
        node.publish_state = lambda: None
        warnings: list[str] = []
        node.get_logger().warning = warnings.append
        for _ in range(200):  # a constant hip torque tips it over within the first hop (0.64 s)
            node.on_control(JointState(header=Header(stamp=stamp(node.simulator.time)), name=["u_s", "u_t"],
                                       effort=[0.0, 1.0]))
        fallen = node.simulator.fallen
        node.destroy_node()
    assert fallen and len(warnings) == 1 and "the hopper fell at t=" in warnings[0], warnings


def test_a_slip_controller_fault_costs_one_control_and_the_node_answers_on(slip_model_path):
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode

    def fails(observation: np.ndarray) -> np.ndarray:
        raise np.linalg.LinAlgError("singular matrix")

    with ros_context() as context:
        node = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
            "model_path", value=str(slip_model_path))])
        replies: list[JointState] = []
        node.control_publisher.publish = replies.append
        working = node.controller
        for k, controller in enumerate([fails, lambda observation: np.array([np.nan, 0.0]), working]):
            node.controller = controller
            node.on_state(JointState(header=Header(stamp=stamp(0.01 * k)), position=[0.0, 0.4, 1.6, 0.0, 0.0]))
        node.destroy_node()
    assert len(replies) == 1 and stamp_seconds(replies[0].header.stamp) == pytest.approx(0.02)


def test_the_slip_controller_ignores_a_state_no_hopper_can_be_in(slip_model_path):
    """One state at -1e6 m/s (within the +-1e6 a reader takes) was answered: the MPC's speed integral wound up to
    about 1e4, and the hopper ran at 0.75 m/s instead of 0.4 for hours. Such states are now ignored and counted
    before the controller sees them: its integral and warm-start plan stay those of a run without them."""
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode

    good = [0.0, 0.4, 1.6, 0.0, 0.0]
    impossible = [[0.0, -1e6, 1.0, 0.0, 0.0], [0.0, 0.4, 1e6, 0.0, 0.0], [0.0, 0.4, -0.5, 0.0, 0.0],
                  [0.0, 0.4, 1.6, 70.0, 0.0]]  # too fast, too high, below the ground, rising too fast

    def run(states: list[list[float]]) -> tuple[list[JointState], SlipMpcNode]:
        with ros_context() as context:
            node = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
                "model_path", value=str(slip_model_path))])
            replies: list[JointState] = []
            node.control_publisher.publish = replies.append
            for k, position in enumerate(states):
                node.on_state(JointState(header=Header(stamp=stamp(0.01 * (k + 1))), position=position))
            node.destroy_node()
        return replies, node

    replies, node = run([good, *impossible, good])
    clean_replies, clean = run([good, good])
    assert [stamp_seconds(reply.header.stamp) for reply in replies] == pytest.approx([0.01, 0.06])
    assert [reply.effort for reply in replies] == [reply.effort for reply in clean_replies]
    assert node.controller.speed_error_integral == clean.controller.speed_error_integral
    assert np.array_equal(node.controller.plan, clean.controller.plan)
    assert node.ignored_states.count == len(impossible)


def test_the_slip_controller_skips_non_finite_states_and_keeps_answering(slip_model_path):
    from std_msgs.msg import Header

    from ncd_ros.ros.messages import time_message as stamp
    from ncd_ros.ros.slip_mpc_node import SlipMpcNode

    with ros_context() as context:
        node = SlipMpcNode(context=context, parameter_overrides=[rclpy.parameter.Parameter(
            "model_path", value=str(slip_model_path))])
        replies = []
        node.control_publisher.publish = replies.append
        for k, position in enumerate([[0.0, 0.4, np.nan, 0.0, 0.0], [0.0, 0.4, 1.6, 0.0], [0.0, 0.4, 1.6, 0.0, 0.0]]):
            node.on_state(JointState(header=Header(stamp=stamp(0.01 * k)), position=position))
        node.destroy_node()
    assert len(replies) == 1 and np.isfinite(replies[0].effort).all()
