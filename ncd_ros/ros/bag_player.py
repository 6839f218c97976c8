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
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from ncd_ros.data.bag_io import iter_bag_messages
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import NS_PER_S

# Reliable like the drivers that recorded such topics (ros2_control's joint_state_broadcaster): it reaches
# both reliable and best-effort subscribers.
REPLAY_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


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

    def wait_for_subscribers(self, timeout_s: float) -> bool:
        """Wait (up to ``timeout_s``) until every topic has a subscriber, so the first messages are not lost."""
        deadline = time.monotonic() + timeout_s
        while not self._all_matched() and time.monotonic() < deadline:
            time.sleep(0.01)
        return self._all_matched()

    def _all_matched(self) -> bool:
        return all(publisher.get_subscription_count() > 0 for publisher in self.publishers.values())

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
    """``ncd replay``: play ``bag`` from a node of its own; returns the messages sent and the topics played."""
    rclpy.init()
    try:
        node = Node("bag_player")
        player = BagPlayer(node, bag, topics)
        if not player.wait_for_subscribers(wait_s):
            node.get_logger().warning(f"not every topic has a subscriber after {wait_s:g} s; playing anyway")
        sent = player.play(rate, passes=None if loop else 1)
        return sent, sorted(player.publishers)
    finally:
        rclpy.try_shutdown()
