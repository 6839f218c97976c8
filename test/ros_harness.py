"""Launch-free ROS test harness: the real gait-phase node and a probe in this process, on their own context.

Every test gets a fresh ``rclpy`` context (a context initialises once) on a domain id of its own test
process, with discovery kept inside this machine and Fast DDS on UDP only (no shared-memory files left
behind), so tests of parallel processes or other developers never hear each other. Tests wait for
conditions with a timeout and assert counts and completion, never rates.
"""

from __future__ import annotations

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Log
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, TimeReference
from std_msgs.msg import Float32, UInt8

from ncd_ros.ros.gait_phase_node import DEFAULT_NAMESPACE, GaitPhaseNode
from ncd_ros.ros.messages import EVENTS_QOS, FORECASTS_QOS, MODE_QOS, PHASE_QOS, stamp_seconds, time_message
from ncd_ros.ros.runtime import create_executor
from ncd_ros.vocabulary import SIDES

# ROS domain ids 1..100 (valid for every RMW), one per test process, so pytest-xdist workers stay apart.
DOMAIN_ID = 1 + os.getpid() % 100
TIMEOUT_S = 10.0  # generous: the CI machine is small and shared; a test waits this long only when failing


@contextmanager
def ros_context() -> Iterator[Context]:
    """A fresh, initialised rclpy context on this process's domain id, shut down afterwards."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture(name="ros_test_context")
def ros_test_context_fixture() -> Iterator[Context]:
    """pytest fixture ``ros_test_context``: :func:`ros_context` for one test."""
    with ros_context() as context:
        yield context


def joint_state(stamp: float, names: Sequence[str], positions: Sequence[float],
                velocities: Sequence[float] = ()) -> JointState:
    msg = JointState(name=list(names), position=[float(p) for p in positions],
                     velocity=[float(v) for v in velocities])
    msg.header.stamp = time_message(stamp)
    return msg


class Probe(Node):
    """Plays the controller: publishes JointState and records everything the gait-phase node publishes."""

    def __init__(self, context: Context, namespace: str = DEFAULT_NAMESPACE, input_topic: str = "/joint_states"):
        super().__init__("probe", context=context)
        self.modes: list[int] = []
        self.events: list[TimeReference] = []
        self.forecasts: list[TimeReference] = []
        self.diagnostics: list[DiagnosticStatus] = []
        self.phases: dict[str, list[float]] = {side: [] for side in SIDES}
        self.joint_states = self.create_publisher(JointState, input_topic, 10)
        self.create_subscription(UInt8, f"{namespace}/mode", lambda m: self.modes.append(m.data), MODE_QOS)
        self.create_subscription(TimeReference, f"{namespace}/events", self.events.append, EVENTS_QOS)
        self.create_subscription(TimeReference, f"{namespace}/forecasts", self.forecasts.append, FORECASTS_QOS)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        for side, received in self.phases.items():
            self.create_subscription(Float32, f"{namespace}/{side}/phase", lambda m, r=received: r.append(m.data),
                                     PHASE_QOS)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.diagnostics.extend(status for status in msg.status if status.name.startswith("gait_phase_node"))

    def event_list(self) -> list[tuple[str, float, float]]:
        """``(source, time_ref, header.stamp)`` of every event received, in order."""
        return [(e.source, stamp_seconds(e.time_ref), stamp_seconds(e.header.stamp)) for e in self.events]


class LogProbe(Node):
    """Reads ``/rosout`` as a log viewer does: every line the nodes of this context log, on rcl's rosout QoS (kept
    for late joiners), so a line logged before discovery completes still arrives."""

    def __init__(self, context: Context):
        super().__init__("log_probe", context=context)
        self.lines: list[Log] = []
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(Log, "/rosout", self.lines.append, qos)

    def of(self, logger: str, containing: str = "") -> list[str]:
        """The lines of ``logger`` (``gait.gait_phase_node``, ``slip_mpc_node``) that contain ``containing``."""
        return [line.msg for line in self.lines if line.name == logger and containing in line.msg]


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    return {value.key: value.value for value in status.values}


class NodeHarness:
    """The gait-phase node, a probe and the node's own executor kind, all on one context."""

    def __init__(self, context: Context, parameters: Mapping[str, Any]):
        self.context = context
        self.node = GaitPhaseNode(context=context,
                                  parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()])
        self.probe = Probe(context)
        self.executor = create_executor("events", context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        assert self.spin_until(lambda: self.probe.joint_states.get_subscription_count() > 0
                               and self.node.count_subscribers(f"{DEFAULT_NAMESPACE}/mode") > 0), "no discovery"

    def spin_until(self, condition: Callable[[], bool], timeout_s: float = TIMEOUT_S) -> bool:
        """Spin until ``condition()`` holds or the timeout passes; returns ``condition()``."""
        deadline = time.monotonic() + timeout_s
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        return condition()

    def send(self, msg: JointState) -> int:
        """Publish one JointState and return the mode the node answers with (it answers every sample)."""
        expected = len(self.probe.modes) + 1
        self.probe.joint_states.publish(msg)
        assert self.spin_until(lambda: len(self.probe.modes) >= expected), "the node did not answer"
        return self.probe.modes[expected - 1]

    def set_parameters(self, **values: Any) -> list:
        """Set parameters the way a remote client does (the node's callbacks decide)."""
        return self.node.set_parameters([Parameter(name, value=value) for name, value in values.items()])

    def close(self) -> None:
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()


@pytest.fixture(name="start_node")
def start_node_fixture(ros_test_context: Context) -> Iterator[Callable[..., NodeHarness]]:
    """pytest fixture ``start_node``, a factory: ``start_node(model_path=..., stale_timeout_ms=...)`` -> a
    running :class:`NodeHarness`; import it together with ``ros_test_context_fixture``."""
    started: list[NodeHarness] = []

    def start(**parameters: Any) -> NodeHarness:
        harness = NodeHarness(ros_test_context, parameters)
        started.append(harness)
        return harness

    yield start
    for harness in started:
        harness.close()
