"""Bag replay without ``ros2 bag`` (not on PyPI): a bag's topics published with their recorded timing.

The bag is read through :func:`ncd_ros.data.bag_io.iter_bag_messages` and its raw CDR is published as is. When
looping, every pass after the first is shifted in time (log time and ``header.stamp``) by one bag length
plus one sample period, so a subscriber sees one continuous, strictly increasing stream rather than stamps
jumping back (which the gait-phase node would reject). The whole bag is held in memory: a replay tool for
recordings of minutes, not hours.
"""

from __future__ import annotations

import importlib
import itertools
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions

from ncd_ros.data.bag_io import iter_bag_messages
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import NS_PER_S

# Reliable like the drivers that recorded such topics (ros2_control's joint_state_broadcaster): it reaches
# both reliable and best-effort subscribers.
REPLAY_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
DISCOVERY_SETTLE_S = 0.5  # after the publisher has matched the subscribers, for them to match it in turn
DELIVERY_TIMEOUT_S = 5.0  # at the end, for reliable subscribers to acknowledge the last messages


def message_class(msgtype: str) -> type:
    """``sensor_msgs/msg/JointState`` -> the ``sensor_msgs.msg.JointState`` class (rosidl_runtime_py is not
    on PyPI); InputDataError if no installed message package provides it."""
    package, _, name = msgtype.rpartition("/")
    try:
        return getattr(importlib.import_module(package.replace("/", ".")), name)
    except (ImportError, AttributeError, ValueError):
        raise InputDataError(f"message type {msgtype} is not installed (no Python module "
                             f"{package.replace('/', '.')} with {name})") from None


@dataclass(frozen=True)
class BagMessage:
    topic: str
    log_time_ns: int
    raw: bytes


class BagPlayer:
    """Publishes the messages of ``bag`` (``topics``, default all) from ``node``, with their recorded timing."""

    def __init__(self, node: Node, bag: str | Path, topics: Iterable[str] | None = None) -> None:
        self.node = node
        self.bag = Path(bag)
        self.messages: list[BagMessage] = []
        self.types: dict[str, type] = {}
        for topic, msgtype, log_time_ns, raw in iter_bag_messages(self.bag, None if topics is None else list(topics)):
            if topic not in self.types:
                self.types[topic] = message_class(msgtype)
            self.messages.append(BagMessage(topic, log_time_ns, raw))
        if not self.messages:
            raise InputDataError(f"{self.bag}: no messages to replay")
        self.publishers = {topic: node.create_publisher(cls, topic, REPLAY_QOS) for topic, cls in self.types.items()}
        log_times = np.array([message.log_time_ns for message in self.messages])
        steps = np.diff(np.unique(log_times))
        self.loop_shift_ns = int(log_times[-1] - log_times[0] + (np.median(steps) if steps.size else 0))

    def wait_for_subscribers(self, timeout_s: float, settle_s: float = DISCOVERY_SETTLE_S) -> bool:
        """Wait (up to ``timeout_s``) until every topic has a subscriber, then ``settle_s`` more, so the first
        messages are not lost; whether every topic has one (:meth:`unsubscribed` names those that have none).

        A publisher counts a subscriber as soon as it has discovered it, but the subscriber only accepts
        messages once it has discovered the publisher in turn (a best-effort subscriber drops the others):
        without the settling time the first replay through a node lost its first samples.
        """
        deadline = time.monotonic() + timeout_s
        while self.unsubscribed() and time.monotonic() < deadline:
            time.sleep(0.01)
        self._settle(settle_s)
        return not self.unsubscribed()

    def unsubscribed(self) -> list[str]:
        """The topics that no subscriber has been matched to (yet)."""
        return sorted(topic for topic, publisher in self.publishers.items() if publisher.get_subscription_count() == 0)

    def play(self, rate: float = 1.0, passes: int | None = 1,
             after_publish: Callable[[str], None] | None = None) -> int:
        """Publish at ``rate`` x real time (``math.inf``: no pacing); returns the number of messages sent.

        ``passes``: how often to play the bag (``None``: until interrupted). ``after_publish(topic)`` runs
        after each message, e.g. to wait for a subscriber's answer in a lock-step test.
        """
        if not rate > 0:
            raise InputDataError(f"replay rate must be positive, not {rate}")
        origin_ns = self.messages[0].log_time_ns
        started = time.monotonic()
        sent = 0
        for shift_ns, message in self._passes(passes):
            if math.isfinite(rate):
                delay = (message.log_time_ns + shift_ns - origin_ns) / 1e9 / rate - (time.monotonic() - started)
                if delay > 0:
                    time.sleep(delay)
            self.publishers[message.topic].publish(self._shifted(message, shift_ns))
            sent += 1
            if after_publish is not None:
                after_publish(message.topic)
        return sent

    def wait_for_delivery(self, timeout_s: float = DELIVERY_TIMEOUT_S, settle_s: float = DISCOVERY_SETTLE_S) -> bool:
        """Before the publishers leave: wait (up to ``timeout_s``) until every reliable subscriber has
        acknowledged every message, then ``settle_s`` more for best-effort ones, which cannot acknowledge;
        whether all acknowledged.

        Messages a subscriber has not taken yet when their publisher leaves can be lost: a replay that exited
        right after its last publish lost the tail of the bag to a best-effort subscriber in 3 of 25 runs at
        ``--rate inf`` (up to all of it); at real time, one run in CI missed one sample of 200.
        """
        timeout = Duration(nanoseconds=int(timeout_s * NS_PER_S))
        each_acknowledged = [publisher.wait_for_all_acked(timeout) for publisher in self.publishers.values()]
        self._settle(settle_s)
        return all(each_acknowledged)

    def _settle(self, settle_s: float) -> None:
        """Sleep ``settle_s`` for the subscribers to catch up, unless there is none to wait for."""
        if len(self.unsubscribed()) < len(self.publishers):
            time.sleep(settle_s)

    def _passes(self, passes: int | None) -> Iterator[tuple[int, BagMessage]]:
        for index in itertools.count() if passes is None else range(passes):
            for message in self.messages:
                yield index * self.loop_shift_ns, message

    def _shifted(self, message: BagMessage, shift_ns: int) -> object:
        """The raw bytes on the first pass; later passes decode the message to move its header stamp."""
        if shift_ns == 0:
            return message.raw
        decoded = deserialize_message(message.raw, self.types[message.topic])
        header = getattr(decoded, "header", None)
        if header is not None:
            total = header.stamp.sec * NS_PER_S + header.stamp.nanosec + shift_ns
            header.stamp.sec, header.stamp.nanosec = divmod(total, NS_PER_S)
        return decoded


def replay(bag: str | Path, topics: Iterable[str] | None, *, wait_s: float, rate: float,
           loop: bool) -> tuple[int, list[str]]:
    """``ncd replay``: play ``bag`` from a node of its own; returns the messages sent and the topics played.

    Without rclpy's signal handlers: Ctrl-C is the KeyboardInterrupt every ``ncd`` command stops on (rclpy's own
    handler shut the context down under the publishers, and the next publish raised a traceback)."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("bag_player")
        player = BagPlayer(node, bag, topics)
        if not player.wait_for_subscribers(wait_s):
            node.get_logger().warning(f"no subscriber after {wait_s:g} s on {', '.join(player.unsubscribed())}; "
                                      "playing anyway")
        sent = player.play(rate, passes=None if loop else 1)
        if not player.wait_for_delivery():
            node.get_logger().warning(f"a reliable subscriber did not acknowledge the last messages within "
                                      f"{DELIVERY_TIMEOUT_S:g} s")
        return sent, sorted(player.publishers)
    finally:
        rclpy.try_shutdown()
