"""``ncd bench-node``: the gait-phase node as it runs on the robot, under a real JointState stream.

Three processes, so none of them steals the node's interpreter: the node under test (the real executable,
``python -m ncd_ros.ros.gait_phase_node``), a publisher (spawned with multiprocessing) that sends a real
recording, resampled to the rate, on a fixed schedule, and the probe in this process that timestamps every
``mode`` message. Pairing: the node answers every received sample with exactly one ``mode`` (``mode`` is
reliable and the stale timer is pushed out of the way), and DDS keeps one writer's order, so when the probe
got as many modes as were sent, the k-th mode answers the k-th sample and latency = receive - publish on
``CLOCK_MONOTONIC``, which all processes share. A phase with loss reports the loss and no latency.

In-callback times come from the node's own diagnostics (per-period p50/p99): ``compute`` from the message to
the mode (translation and estimator), ``callback`` the whole callback including publishing; CPU share and
memory from ``/proc/<pid>``. ``baseline`` (``--baseline``) puts ``RelayNode`` in the node's place, which answers
each sample with a constant mode: the same figures with no estimator, the floor this machine's middleware sets.
``python -m ncd_ros.ros.bench`` runs that relay.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import queue
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8

from ncd_ros.data.bag_io import load_joint_recording
from ncd_ros.data.resample import positions_at
from ncd_ros.data.units import rate_mismatch
from ncd_ros.errors import InputDataError
from ncd_ros.gait.model import GaitModel
from ncd_ros.ros.messages import INPUT_QOS, LATENCY_BUFFER, MODE_QOS, NODE_NAME, time_message
from ncd_ros.ros.runtime import EXECUTORS, create_executor, init_node_process, recent_percentiles_us, spin
from ncd_ros.vocabulary import JOINT_TOPIC

PUBLISH_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # like joint_state_broadcaster
# The probe's queue is deep, so a probe slowed down by the load it measures does not lose modes itself (the
# node's reliable writer is acknowledged as soon as a sample is in this queue).
PROBE_QOS = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
RAMP_RATES_HZ = (1000, 2000, 3000, 4000, 6000, 8000)
# Every sample of a phase is resampled and timed up front: beyond these, a typo (--rate 1e9) asked for tens of GB.
MAX_RATE_HZ = 100_000.0
MAX_PHASE_SAMPLES = 4_000_000  # over two hours at 500 Hz; about 130 MB of positions
WARMUP_S = 2.0
SETTLE_S = 1.5  # after a phase: remaining modes drain and one more diagnostics period passes
READY_TIMEOUT_S = 30.0
RELAY_NAME = "bench_relay"


def resampled_positions(recording_path: str | Path, joint_names: Sequence[str], rate_hz: float,
                        seconds: float) -> np.ndarray:
    """``seconds`` of the recording's joints ``joint_names`` (in that order) at ``rate_hz`` (the resampler's
    spline, looped), read and checked as ``ncd evaluate`` reads a recording. Only that much of a bag is read (plus
    a second, so a recording longer than ``seconds`` never loops)."""
    joints = load_joint_recording(recording_path, joint_names, duration=seconds + 1.0).joints
    if len(joints) < 2:  # the spline, and a loop, need a span of time
        raise InputDataError(f"{recording_path}: {len(joints)} sample(s) of joint positions; bench-node replays "
                             "a recording of at least 2")
    times = (np.arange(int(np.ceil(seconds * rate_hz))) / rate_hz) % joints.duration
    return positions_at(joints, joints.stamps[0] + times)


def _publisher_process(domain_id: int, topic: str, names: list[str], commands, results) -> None:
    """Runs in its own process: waits for the node, then sends each requested phase on schedule.

    It starts with SIGINT ignored (see :func:`_children_ignore_ctrl_c`) and keeps it so: the bench process
    stops it (:meth:`NodeBench.close`).
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("bench_publisher", context=context)
    publisher = node.create_publisher(JointState, topic, PUBLISH_QOS)
    deadline = time.monotonic() + READY_TIMEOUT_S
    while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    results.put(publisher.get_subscription_count() > 0)
    msg = JointState(name=names)
    while (command := commands.get()) is not None:
        rate_hz, positions = command
        sent_ns = np.zeros(len(positions), dtype=np.int64)
        start = time.monotonic() + 0.05
        for index, row in enumerate(positions.tolist()):
            target = start + index / rate_hz
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            msg.header.stamp = time_message(target)
            msg.position = row
            sent_ns[index] = time.monotonic_ns()
            publisher.publish(msg)
        results.put(sent_ns)
    node.destroy_node()
    rclpy.try_shutdown(context=context)


@contextmanager
def _children_ignore_ctrl_c() -> Iterator[None]:
    """Processes started inside never see Ctrl-C: the bench process handles it (one line, status 130) and stops
    them itself.

    Ctrl-C reaches every process of the terminal's group. Children started here inherit SIGINT blocked (a signal
    mask survives ``exec``), so it never reaches them: not the publisher, which printed a KeyboardInterrupt
    traceback, nor the node, which printed one when interrupted during its imports, or, once its rclpy handler
    was up, exited on it before the bench noticed the Ctrl-C (the bench then reported the node's exit as an
    error). Only this thread blocks it, and only meanwhile: a Ctrl-C then is caught by another thread of this
    process or stays pending until the unblock, never lost (ignoring it here instead lost it for the whole start
    of a child).
    """
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class RelayNode(Node):
    """The floor under the gait-phase node's figures (``ncd bench-node --baseline``): the node's input and
    ``mode`` QoS and executor with no estimator behind them (mode 0 for every sample), and the diagnostics
    keys the bench reads. Whatever it costs, the middleware and the interpreter cost on this machine."""

    def __init__(self) -> None:
        super().__init__(RELAY_NAME)
        topic = self.declare_parameter("input_topic", JOINT_TOPIC).value
        self._mode_publisher = self.create_publisher(UInt8, "mode", MODE_QOS)
        self._diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._mode = UInt8()
        self._received = 0
        self._window_start = (time.monotonic(), 0)
        self._callback_ns: deque[int] = deque(maxlen=LATENCY_BUFFER)
        self.create_subscription(JointState, topic, self._on_joint_state, INPUT_QOS)
        self.create_timer(1.0, self._publish_diagnostics)

    def _on_joint_state(self, _msg: JointState) -> None:
        started = time.perf_counter_ns()
        self._received += 1
        self._mode_publisher.publish(self._mode)
        self._callback_ns.append(time.perf_counter_ns() - started)

    def _publish_diagnostics(self) -> None:
        now, (started, received_before) = time.monotonic(), self._window_start
        self._window_start = (now, self._received)
        p50, p99 = recent_percentiles_us(self._callback_ns, self._received - received_before)
        values = {"received": self._received, "input_rate_hz": (self._received - received_before) / (now - started),
                  "compute_p50_us": math.nan, "compute_p99_us": math.nan,
                  "callback_p50_us": p50, "callback_p99_us": p99}
        self._diagnostics_publisher.publish(DiagnosticArray(status=[DiagnosticStatus(
            name=f"{RELAY_NAME}: transport floor", values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])]))


def relay_main(args: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog=RELAY_NAME, description=(RelayNode.__doc__ or "").split("\n")[0])
    parser.add_argument("--executor", choices=tuple(EXECUTORS), default="events")
    options = parser.parse_args(remove_ros_args(sys.argv if args is None else args)[1:])
    init_node_process(args)
    spin(RelayNode(), options.executor)


@dataclass
class _Probe:
    """Receive times of ``mode`` and the diagnostics values of node ``source``, filled by a background executor."""

    source: str
    mode_ns: list[int] = field(default_factory=list)
    diagnostics: list[tuple[int, dict[str, str]]] = field(default_factory=list)

    def on_mode(self, _msg: UInt8) -> None:
        self.mode_ns.append(time.monotonic_ns())

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(self.source):
                self.diagnostics.append((time.monotonic_ns(), {v.key: v.value for v in status.values}))


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _percentiles_us(values_ns: np.ndarray) -> dict[str, float]:
    p50, p99 = np.percentile(values_ns, [50, 99]) / 1000.0
    return {"p50": round(float(p50), 1), "p99": round(float(p99), 1), "max": round(float(values_ns.max()) / 1000, 1)}


def _period_summary(diagnostics: list[dict[str, str]], kind: str) -> dict[str, float] | None:
    """The node's per-period ``{kind}_p50_us`` / ``{kind}_p99_us``: medians over the periods, and the worst p99."""
    periods = [(float(values[f"{kind}_p50_us"]), float(values[f"{kind}_p99_us"])) for values in diagnostics]
    periods = [period for period in periods if not np.isnan(period[0])]
    if not periods:
        return None
    p50s, p99s = zip(*periods, strict=True)
    return {"p50": round(float(np.median(p50s)), 1), "p99": round(float(np.median(p99s)), 1),
            "p99_worst_period": round(max(p99s), 1)}


class NodeBench:
    """One node process, one publisher process and the probe; :meth:`phase` measures one rate."""

    def __init__(self, model_path: str, recording_path: str, executor: str = "events", baseline: bool = False,
                 recording_joints: Sequence[str] | None = None,
                 progress: Callable[[str], None] | None = None) -> None:
        self.model = GaitModel.load(model_path)
        self.model_path = model_path
        self.recording_path = recording_path
        # the recording's names of the model's joints; sent under the model's own names
        self.recording_joints = self.model.data_joint_names(recording_joints)
        # refused here, before any process starts: a recording the phases could not send
        resampled_positions(recording_path, self.recording_joints, 100.0, WARMUP_S)
        self.domain_id = int(os.environ.get("ROS_DOMAIN_ID", 101 + os.getpid() % 100))
        namespace = f"/bench_{os.getpid()}"
        self.topic = f"{namespace}/joint_states"
        env = {**os.environ, "ROS_DOMAIN_ID": str(self.domain_id)}
        package_root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, env.get("PYTHONPATH")]))
        module, source = (("ncd_ros.ros.bench", RELAY_NAME) if baseline
                          else ("ncd_ros.ros.gait_phase_node", NODE_NAME))
        if progress is not None:
            progress(f"starting the {source} process and the publisher")
        self.publisher: multiprocessing.process.BaseProcess | None = None
        self.context: Context | None = None
        self.executor: Executor | None = None
        self.probe_node: Node | None = None
        # Ctrl-C sets a flag that the bench's waits check, so it stops the bench wherever the signal lands (in a
        # probe callback that rclpy's executor runs, in another thread): a lost one let the bench run to its end.
        self.interrupted = False
        self._previous_sigint = signal.signal(signal.SIGINT, self._on_ctrl_c)
        with _children_ignore_ctrl_c():
            self.node_process = subprocess.Popen(
                [sys.executable, "-m", module, "--executor", executor, "--ros-args",
                 "-r", f"__ns:={namespace}", "-p", f"model_path:={model_path}", "-p", f"input_topic:={self.topic}",
                 "-p", "stale_timeout_ms:=60000", "--log-level", "warn"], env=env)
        try:  # from here on, whatever stops the start-up (Ctrl-C included) stops the node process too
            self._start_probe_and_publisher(namespace, source)
        except BaseException:
            self.close()
            raise

    def _on_ctrl_c(self, _signum: int, _frame: object) -> None:
        self.interrupted = True

    def _start_probe_and_publisher(self, namespace: str, source: str) -> None:
        self.context = Context()
        # no rclpy signal handler: Ctrl-C is this bench's (_on_ctrl_c), and it shuts the probe down in close()
        rclpy.init(context=self.context, domain_id=self.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.probe = _Probe(source)
        self.probe_node = probe_node = Node("bench_probe", context=self.context)
        probe_node.create_subscription(UInt8, f"{namespace}/mode", self.probe.on_mode, PROBE_QOS)
        probe_node.create_subscription(DiagnosticArray, "/diagnostics", self.probe.on_diagnostics, 10)
        self.executor = create_executor("events", self.context)
        self.executor.add_node(probe_node)
        spawn = multiprocessing.get_context("spawn")
        self.commands, self.results = spawn.Queue(), spawn.Queue()
        self.publisher = spawn.Process(target=_publisher_process, daemon=True, args=(
            self.domain_id, self.topic, list(self.model.joint_names), self.commands, self.results))
        with _children_ignore_ctrl_c():
            self.publisher.start()
        ready = self._spin_until_result(READY_TIMEOUT_S + 5)
        if not ready or not self._spin_until(lambda: bool(self.probe.diagnostics), READY_TIMEOUT_S):
            raise InputDataError(f"the {source} node did not come up (model {self.model_path})")

    def _spin_until(self, condition: Callable[[], bool], timeout_s: float) -> bool:
        """Run the probe (in this thread) until ``condition()`` or the timeout; the node must stay alive."""
        executor = self.executor
        assert executor is not None, "the probe runs once started"
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            if self.interrupted:
                raise KeyboardInterrupt
            if self.node_process.poll() is not None:
                raise InputDataError(f"the gait-phase node exited with status {self.node_process.returncode}")
            executor.spin_once(timeout_sec=0.01)
        return condition()

    def _spin_until_result(self, timeout_s: float):
        """The publisher's next result, running the probe meanwhile; None on timeout."""
        results: list = []

        def arrived() -> bool:
            if results:
                return True
            try:
                results.append(self.results.get_nowait())
            except queue.Empty:
                return False
            return True

        return results[0] if self._spin_until(arrived, timeout_s) else None

    def phase(self, rate_hz: float, seconds: float) -> dict:
        """Send ``seconds`` at ``rate_hz``; sent/received counts, latency, callback compute, CPU, memory."""
        positions = resampled_positions(self.recording_path, self.recording_joints, rate_hz, seconds)
        pid = self.node_process.pid
        modes_before = len(self.probe.mode_ns)
        received_before = int(self.probe.diagnostics[-1][1]["received"])
        cpu_before, rss_before, wall_before = _cpu_seconds(pid), _rss_kb(pid), time.monotonic()
        self.commands.put((rate_hz, positions))
        sent_ns = self._spin_until_result(seconds * 10 + READY_TIMEOUT_S)
        if sent_ns is None:
            raise InputDataError(f"the publisher did not finish {seconds:g} s at {rate_hz:g} Hz")
        cpu_after, wall_after = _cpu_seconds(pid), time.monotonic()
        self._spin_until(lambda: False, SETTLE_S)
        mode_ns = np.array(self.probe.mode_ns[modes_before:], dtype=np.int64)
        phase_diagnostics = [values for stamp, values in self.probe.diagnostics
                             if sent_ns[0] < stamp <= sent_ns[-1] + SETTLE_S * 1e9]
        node_received = int(self.probe.diagnostics[-1][1]["received"]) - received_before
        active = [values for values in phase_diagnostics if float(values["input_rate_hz"]) > 0]
        report = {
            "rate_hz": rate_hz,
            "seconds": seconds,
            "sent": len(sent_ns),
            "publish_rate_hz": round((len(sent_ns) - 1) / max((sent_ns[-1] - sent_ns[0]) / 1e9, 1e-9), 1),
            "node_received": node_received,
            "received": len(mode_ns),
            "lost": len(sent_ns) - len(mode_ns),
            "latency_us": _percentiles_us(mode_ns - sent_ns) if len(mode_ns) == len(sent_ns) else None,
            "compute_us": _period_summary(active, "compute"),
            "callback_us": _period_summary(active, "callback"),
            "node_cpu_percent": round(100 * (cpu_after - cpu_before) / (wall_after - wall_before), 1),
            "node_rss_kb": {"start": rss_before, "end": _rss_kb(pid)},
        }
        return report

    def close(self) -> None:
        """Stop the publisher, the node and the probe; also of a bench interrupted while it started."""
        if self.publisher is not None and self.publisher.is_alive():
            self.commands.put(None)
            self.publisher.join(timeout=5)
            if self.publisher.is_alive():  # interrupted in the middle of a phase: stop sending now
                self.publisher.terminate()
                self.publisher.join(timeout=5)
        self.node_process.terminate()  # SIGTERM: rclpy's signal handler shuts the node down cleanly
        try:
            self.node_process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.node_process.kill()
            self.node_process.wait()
        if self.executor is not None:
            self.executor.shutdown()
        if self.probe_node is not None:
            self.probe_node.destroy_node()
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
        signal.signal(signal.SIGINT, self._previous_sigint)


def run_bench(model_path: str, recording_path: str, rate_hz: float, seconds: float, *, ramp: bool,
              ramp_seconds: float, executor: str, baseline: bool = False,
              progress: Callable[[str], None] | None = None, recording_joints: Sequence[str] | None = None) -> dict:
    """The ``ncd bench-node`` report: the main phase at ``rate_hz`` and, with ``ramp``, the highest rate
    (from ``RAMP_RATES_HZ``) held with no lost sample; with ``baseline``, of the ``RelayNode`` instead.
    ``recording_joints``: the recording's names of the model's joints (default the model's). ``progress`` gets
    one line as each phase starts (and ends)."""
    if not rate_hz <= MAX_RATE_HZ:
        raise InputDataError(f"--rate {rate_hz:g} Hz: at most {MAX_RATE_HZ:g} Hz")
    phases = {"--seconds": rate_hz * seconds, "--ramp-seconds": max(RAMP_RATES_HZ) * ramp_seconds if ramp else 0}
    for option, samples in phases.items():
        if samples > MAX_PHASE_SAMPLES:
            raise InputDataError(f"{option}: {samples:.3g} samples in one phase, more than {MAX_PHASE_SAMPLES:,}; "
                                 "measure a shorter phase")
    say = progress or (lambda _line: None)
    bench = NodeBench(model_path, recording_path, executor, baseline, recording_joints, say)
    if not baseline and (mismatch := rate_mismatch(bench.model.sample_rate_hz, rate_hz)):
        say(f"warning: --rate {rate_hz:g} Hz: {mismatch} (the cost is measured all the same; the modes are not "
            "the model's)")
    try:
        say(f"warm-up: {WARMUP_S:g} s at {rate_hz:g} Hz")
        bench.phase(rate_hz, WARMUP_S)
        say(f"measuring: {seconds:g} s at {rate_hz:g} Hz")
        main = bench.phase(rate_hz, seconds)
        say(f"  lost {main['lost']} of {main['sent']}")
        ramp_reports = []
        highest = rate_hz if main["lost"] == 0 else None
        for rate in (r for r in RAMP_RATES_HZ if ramp and r > rate_hz):
            say(f"ramp: {ramp_seconds:g} s at {rate:g} Hz")
            ramp_reports.append(bench.phase(rate, ramp_seconds))
            say(f"  lost {ramp_reports[-1]['lost']} of {ramp_reports[-1]['sent']}")
            if ramp_reports[-1]["lost"]:
                break
            highest = rate
    finally:
        bench.close()
    return {"model": str(model_path), "recording": str(recording_path), "executor": executor,
            "node": RELAY_NAME if baseline else NODE_NAME, **main,
            "ramp": ramp_reports, "max_rate_no_loss_hz": highest}


if __name__ == "__main__":
    relay_main()
