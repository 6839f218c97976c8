"""Bag replay without ``ros2 bag`` (not on PyPI): a bag's topics published with their recorded timing.

The bag is read through :func:`ncd_ros.data.bag_io.iter_bag_messages`; every message is deserialized once as it
is loaded, so a damaged one is refused before anything is published, and its raw CDR is published as is. When
looping, every pass after the first is played one log-time span plus one period after the one before, and its
``header.stamp`` values are shifted by the larger of the bag's log-time span and its longest header-stamp span on
a topic, plus one period, so a subscriber sees one continuous stream rather than stamps jumping back (which the
gait-phase node would reject). Whether stamps move is decided per topic: a topic whose stamps are all zero (a
driver that never stamps) stays zero; on any other topic every stamp moves, a zero one included (a bag made from
a recording starting at t = 0 stamps its first message 0). A stamp span far larger than the log-time span (a
stray stamp) is warned about once, not waited for. A loop of a bag whose messages share one log time is refused
(nothing would pace it), and a loop stops before the first pass whose stamps would pass what
``builtin_interfaces/Time`` holds (2038). The whole bag is held in memory: a replay tool for recordings of
minutes, not hours.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import itertools
import math
import re
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.exceptions import NoTypeSupportImportedException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rclpy.type_support import check_is_valid_msg_type

from ncd_ros.data.bag_io import iter_bag_messages
from ncd_ros.errors import InputDataError, brief
from ncd_ros.vocabulary import LAST_STAMP_UTC, MAX_STAMP_S, NS_PER_S

# Reliable like the drivers that recorded such topics (ros2_control's joint_state_broadcaster): it reaches
# both reliable and best-effort subscribers.
REPLAY_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
DISCOVERY_SETTLE_S = 0.5  # after the publisher has matched the subscribers, for them to match it in turn
DELIVERY_TIMEOUT_S = 5.0  # at the end, for reliable subscribers to acknowledge the last messages
MIN_PERIOD_NS = 1_000_000  # the least step a loop puts between one pass and the next (1 ms)
# A topic's stamps spanning more than this times its log-time span, plus STRAY_STAMP_SLACK_NS, is warned about when
# looping: each pass is then stamped that much later than it is played (one stray stamp far ahead, say).
STRAY_STAMP_FACTOR = 2
STRAY_STAMP_SLACK_NS = NS_PER_S
# A ROS 2 message type name: package (lower case, digits, underscores), "msg", type (CamelCase).
MESSAGE_TYPE = re.compile(r"(?P<package>[a-z][a-z0-9_]*)/msg/(?P<name>[A-Z][A-Za-z0-9]*)")


def message_class(msgtype: str) -> type:
    """``sensor_msgs/msg/JointState`` -> the ``sensor_msgs.msg.JointState`` class (rosidl_runtime_py is not
    on PyPI); InputDataError unless it is a message class of an installed ROS 2 package.

    A bag names whatever type it likes: only a ROS 2 message type name is looked up, and only the package's
    ``msg`` module is imported, once importlib finds it (``os/system`` gave a builtin function to create a
    publisher with, ``this/msg/Zen`` imported ``this``, which prints the Zen of Python)."""
    match = MESSAGE_TYPE.fullmatch(msgtype)
    if match is None:
        hint = "a ROS 2 message type is named package/msg/Type; replay the other topics with --topics"
    else:
        cls = _installed_message_class(match["package"], match["name"])
        if cls is not None:
            return cls
        hint = (f"no installed Python module {match['package']}.msg with a message {match['name']}: install that "
                f"package's messages (on PyPI: ros-jazzy-{match['package'].replace('_', '-')}, where it exists), "
                "or replay the other topics with --topics")
    raise InputDataError(f"message type {brief(msgtype, 100)} is not a ROS 2 message type installed here ({hint})")


def _installed_message_class(package: str, name: str) -> type | None:
    """The rosidl message class ``package.msg.name``, or None; nothing is imported unless ``package.msg`` is
    found (a top-level module, such as ``this``, is not a package and has no ``msg`` in it)."""
    spec = importlib.util.find_spec(package)
    if spec is None or spec.submodule_search_locations is None:
        return None
    if importlib.machinery.PathFinder.find_spec(f"{package}.msg", list(spec.submodule_search_locations)) is None:
        return None
    cls = getattr(importlib.import_module(f"{package}.msg"), name, None)
    if not isinstance(cls, type):
        return None
    try:
        check_is_valid_msg_type(cls)  # rclpy's own test: a message class with its type support
    except (AttributeError, NoTypeSupportImportedException, RuntimeError):
        return None
    return cls


def _deserialize(raw: bytes, cls: type) -> Any:
    """rclpy's ``deserialize_message``, with a signal that arrives during it raised as itself: Ctrl-C's
    KeyboardInterrupt (or SIGTERM's ``Terminated``), raised inside rclpy's conversion to Python, came out as
    pybind11's TypeError "Unable to convert function return value" (281 of 300 interrupts of a decoding loop)."""
    try:
        return deserialize_message(raw, cls)
    except TypeError as error:
        cause = error.__cause__
        if isinstance(cause, BaseException) and not isinstance(cause, Exception):
            raise cause from None
        raise


def _log_time(log_time_ns: int) -> str:
    return f"{log_time_ns // NS_PER_S}.{log_time_ns % NS_PER_S:09d} s"


@dataclass(frozen=True)
class BagMessage:
    topic: str
    log_time_ns: int
    raw: bytes
    stamp_ns: int | None  # header.stamp, moved on later passes of a loop; None: no header, or a topic never stamped


class BagPlayer:
    """Publishes the messages of ``bag`` (``topics``, default all) from ``node``, with their recorded timing."""

    def __init__(self, node: Node, bag: str | Path, topics: Iterable[str] | None = None) -> None:
        self.node = node
        self.bag = Path(bag)
        self.messages: list[BagMessage] = []
        self.types: dict[str, type] = {}
        counts: dict[str, int] = {}
        loaded: list[tuple[str, int, bytes, int | None]] = []
        for topic, msgtype, log_time_ns, raw in iter_bag_messages(self.bag, None if topics is None else list(topics)):
            if topic not in self.types:
                try:
                    self.types[topic] = message_class(msgtype)
                except InputDataError as error:
                    raise InputDataError(f"{self.bag}: topic {topic}: {error}") from None
            counts[topic] = counts.get(topic, 0) + 1
            try:
                decoded = _deserialize(raw, self.types[topic])
            except Exception:
                raise InputDataError(
                    f"{self.bag}: message {counts[topic]} on {topic} (logged at {_log_time(log_time_ns)}) does not "
                    f"deserialize as {msgtype} (cut short, damaged or of another type); nothing was published"
                ) from None
            loaded.append((topic, log_time_ns, raw, _stamp_ns(decoded)))
        # A topic's stamps move on later passes unless they are all zero (a driver that never stamps): a zero
        # stamp among others is a time like any other (the first message of a recording that starts at 0).
        stamped = {topic for topic, _, _, stamp_ns in loaded if stamp_ns}
        self.messages = [BagMessage(topic, log_time_ns, raw, stamp_ns if topic in stamped else None)
                         for topic, log_time_ns, raw, stamp_ns in loaded]
        if not self.messages:
            raise InputDataError(f"{self.bag}: no messages to replay")
        self.publishers = {topic: node.create_publisher(cls, topic, REPLAY_QOS) for topic, cls in self.types.items()}
        log_times = np.array([message.log_time_ns for message in self.messages])
        self.log_span_ns = int(log_times[-1] - log_times[0])
        steps = np.diff(np.unique(log_times))
        period_ns = max(MIN_PERIOD_NS, int(np.median(steps)) if steps.size else 0)
        stamps: dict[str, list[int]] = {}
        for message in self.messages:
            if message.stamp_ns is not None:
                stamps.setdefault(message.topic, []).append(message.stamp_ns)
        spans = {topic: max(each) - min(each) for topic, each in stamps.items()}
        self.widest_topic = max(spans, key=spans.__getitem__, default=None)
        self.stamp_span_ns = 0 if self.widest_topic is None else spans[self.widest_topic]
        # Each pass is played one log-time span plus one period after the one before (paced by the log times
        # alone: a stray stamp far ahead made a loop pause as long before the next pass) ...
        self.pass_period_ns = self.log_span_ns + period_ns
        # ... and its stamps moved far enough that every topic's come after all of the pass before.
        self.loop_shift_ns = max(self.log_span_ns, self.stamp_span_ns) + period_ns
        latest = max((max(each) for each in stamps.values()), default=None)
        # how many passes stay within builtin_interfaces/Time (None: no stamp to move, any number)
        self.passes_that_fit = (None if latest is None else
                                max(1, 1 + (MAX_STAMP_S * NS_PER_S - 1 - latest) // self.loop_shift_ns))
        self._warned_stamp_span = False

    def check_passes(self, passes: int | None) -> None:
        """InputDataError if the bag cannot be played ``passes`` times (``None``: until interrupted): a loop of a
        bag whose messages share one log time would have nothing to pace it but the 1 ms between passes (a bag
        of one message, its stamp moved 1 ms a pass, is a 1 kHz stream that never was)."""
        if (passes is None or passes > 1) and self.log_span_ns == 0:
            raise InputDataError(f"{self.bag}: its {len(self.messages)} message(s) are all logged at "
                                 f"{_log_time(self.messages[0].log_time_ns)}, so a loop would have no recorded "
                                 "timing to pace it; replay it without --loop")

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

        ``passes``: how often to play the bag (``None``: until interrupted), fewer when a later pass would stamp
        messages past 2038 (logged as a warning). ``after_publish(topic)`` runs after each message, e.g. to wait for
        a subscriber's answer in a lock-step test.
        """
        if not rate > 0:
            raise InputDataError(f"replay rate must be positive, not {rate}")
        self.check_passes(passes)
        if passes is None or passes > 1:
            self._warn_of_stamp_span()
        origin_ns = self.messages[0].log_time_ns
        started = time.monotonic()
        sent = 0
        for index, message in self._passes(passes):
            if math.isfinite(rate):
                at_ns = message.log_time_ns + index * self.pass_period_ns - origin_ns
                delay = at_ns / 1e9 / rate - (time.monotonic() - started)
                if delay > 0:
                    time.sleep(delay)
            self.publishers[message.topic].publish(self._shifted(message, index * self.loop_shift_ns))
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

    def _warn_of_stamp_span(self) -> None:
        """Once: a topic whose stamps span far more than the bag's log times (a stray stamp far ahead, say), so
        that each later pass is stamped that much later than it is played."""
        if self._warned_stamp_span or self.widest_topic is None:
            return
        if self.stamp_span_ns > STRAY_STAMP_FACTOR * self.log_span_ns + STRAY_STAMP_SLACK_NS:
            self._warned_stamp_span = True
            self.node.get_logger().warning(
                f"{self.bag}: the header stamps of {self.widest_topic} span {self.stamp_span_ns / NS_PER_S:.3f} s, "
                f"far more than the bag's log times ({self.log_span_ns / NS_PER_S:.3f} s; a stray stamp?): each "
                f"later pass is played {self.pass_period_ns / NS_PER_S:.3f} s after the one before but stamped "
                f"{self.loop_shift_ns / NS_PER_S:.3f} s later")

    def _passes(self, passes: int | None) -> Iterator[tuple[int, BagMessage]]:
        """(pass index from 0, message), pass after pass, until ``passes`` (None: no end) or the last pass whose
        stamps ``builtin_interfaces/Time`` holds."""
        for index in itertools.count() if passes is None else range(passes):
            if self.passes_that_fit is not None and index >= self.passes_that_fit:
                self.node.get_logger().warning(
                    f"loop stopped after {index} pass(es) of {self.bag}: pass {index + 1} would stamp messages past "
                    f"the end of builtin_interfaces/Time (sec is int32: {LAST_STAMP_UTC})")
                return
            for message in self.messages:
                yield index, message

    def _shifted(self, message: BagMessage, shift_ns: int) -> object:
        """The raw bytes, unless there is a stamp to move (later passes): then the message decoded and
        restamped (it deserialized when loaded, so it does again)."""
        if shift_ns == 0 or message.stamp_ns is None:
            return message.raw
        decoded = _deserialize(message.raw, self.types[message.topic])
        decoded.header.stamp.sec, decoded.header.stamp.nanosec = divmod(message.stamp_ns + shift_ns, NS_PER_S)
        return decoded


def _stamp_ns(decoded: Any) -> int | None:
    """A message's ``header.stamp`` in ns (0 included), None if it has none. Whether it moves on later passes of
    a loop is the topic's: a topic whose stamps are all zero (a driver that never stamps) keeps them zero rather
    than having stamps invented that then repeat pass after pass."""
    stamp = getattr(getattr(decoded, "header", None), "stamp", None)
    if not isinstance(stamp, Time):
        return None
    return stamp.sec * NS_PER_S + stamp.nanosec


def replay(bag: str | Path, topics: Iterable[str] | None, *, wait_s: float, rate: float,
           loop: bool) -> tuple[int, list[str]]:
    """``ncd replay``: play ``bag`` from a node of its own; returns the messages sent and the topics played.

    Without rclpy's signal handlers: Ctrl-C is the KeyboardInterrupt every ``ncd`` command stops on (rclpy's own
    handler shut the context down under the publishers, and the next publish raised a traceback)."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node("bag_player")
        player = BagPlayer(node, bag, topics)
        passes = None if loop else 1
        player.check_passes(passes)  # before waiting for subscribers
        if not player.wait_for_subscribers(wait_s):
            node.get_logger().warning(f"no subscriber after {wait_s:g} s on {', '.join(player.unsubscribed())}; "
                                      "playing anyway")
        sent = player.play(rate, passes=passes)
        if not player.wait_for_delivery():
            node.get_logger().warning(f"a reliable subscriber did not acknowledge the last messages within "
                                      f"{DELIVERY_TIMEOUT_S:g} s")
        return sent, sorted(player.publishers)
    finally:
        rclpy.try_shutdown()
