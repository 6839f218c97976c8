"""What every node executable shares: its command line (``--help`` listing the ROS parameters), its executor,
start-up that fails in one line, the spin loop until a signal (with the start-up garbage out of the collector's
way, and the heap a burst of input left free handed back to the system), and the percentiles its diagnostics
report."""

from __future__ import annotations

import argparse
import ctypes
import gc
import math
import os
import signal
import sys
import textwrap
import time
from collections import deque
from collections.abc import Callable, Mapping, Reversible, Sequence
from itertools import islice
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.context import Context
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ncd_ros.errors import NcdError, one_line

EXECUTORS = {"events": EventsExecutor, "single": SingleThreadedExecutor}
NodeType = TypeVar("NodeType", bound=Node)
PARAMETER_TYPE_NAMES = {
    ParameterType.PARAMETER_BOOL: "bool", ParameterType.PARAMETER_INTEGER: "integer",
    ParameterType.PARAMETER_DOUBLE: "double", ParameterType.PARAMETER_STRING: "string",
    ParameterType.PARAMETER_STRING_ARRAY: "string array", ParameterType.PARAMETER_DOUBLE_ARRAY: "double array",
}


class DefaultText(str):
    """A default the node takes from elsewhere (the model, say), described in words in ``--help``."""


def _yaml_value(value: Any) -> str:
    """A default as a params file would write it."""
    if isinstance(value, DefaultText):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_yaml_value(item) for item in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value) if isinstance(value, float) else str(value)  # 100.0, not 100: a double in YAML


def parameters_help(descriptors: Mapping[str, ParameterDescriptor], defaults: Mapping[str, Any]) -> str:
    """The ROS parameters as the node declares them: name, type (and range), default, description."""
    lines = ["ROS parameters (--ros-args -p NAME:=VALUE, or --ros-args --params-file FILE):"]
    for name, descriptor in descriptors.items():
        kind = PARAMETER_TYPE_NAMES.get(descriptor.type, "any")
        for bounds in (*descriptor.floating_point_range, *descriptor.integer_range):
            kind += f" in [{bounds.from_value:g}, {bounds.to_value:g}]"
        flags = ", read-only" if descriptor.read_only else ""
        lines.append(f"  {name} ({kind}{flags}; default: {_yaml_value(defaults[name])})")
        lines += textwrap.wrap(descriptor.description, 100, initial_indent=" " * 6, subsequent_indent=" " * 6)
    return "\n".join(lines)


def parse_node_arguments(name: str, doc: str, descriptors: Mapping[str, ParameterDescriptor],
                         defaults: Mapping[str, Any], argv: Sequence[str] | None,
                         add_options: Callable[[argparse.ArgumentParser], None] | None = None) -> argparse.Namespace:
    """The node executable's own options (the ROS arguments removed); ``--help`` prints them, the module
    docstring's first paragraph and the ROS parameters, and exits before anything starts."""
    parser = argparse.ArgumentParser(prog=name, description=" ".join(doc.split("\n\n")[0].replace("``", "").split()),
                                     epilog=parameters_help(descriptors, defaults),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    if add_options is not None:
        add_options(parser)
    try:
        own = remove_ros_args(list(sys.argv if argv is None else argv))
    except RuntimeError as error:  # rclpy's RCLInvalidROSArgsError: a params file missing or not YAML, say
        print(f"{name}: error: {one_line(error)}", file=sys.stderr)
        sys.exit(2)
    return parser.parse_args(own[1:])


def declare_parameters(node: Node, descriptors: Mapping[str, ParameterDescriptor],
                       defaults: Mapping[str, Any]) -> dict[str, Any]:
    """Declare every parameter with its default and descriptor; their values (overrides applied)."""
    return {name: node.declare_parameter(name, defaults[name], descriptor).value
            for name, descriptor in descriptors.items()}


def create_executor(kind: str = "events", context: Context | None = None) -> Executor:
    """``events``: rclpy's EventsExecutor, the default (a fraction of the CPU of the other at 500 Hz, see
    the README); ``single``: the SingleThreadedExecutor, the fallback should the experimental one fail."""
    return EXECUTORS[kind](context=context)


def create_node_or_exit(name: str, factory: Callable[[], NodeType]) -> NodeType:
    """The node ``factory`` builds on the initialised default context; a bad model or file, a parameter of the
    wrong type or out of its range, or an invalid topic name is one line on stderr and exit status 2, not a
    traceback; Ctrl-C while it is being built ends it quietly."""
    try:
        return factory()
    except (NcdError, OSError, ParameterException, NameValidationException) as error:
        print(f"{name}: error: {one_line(error)}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    except Exception:
        if not rclpy.ok():  # Ctrl-C while starting: the signal handler shut the context down under the constructor
            sys.exit(0)
        raise


def freeze_startup_objects() -> None:
    """Collect once, then move every object that survived start-up (modules, the model, rclpy) out of the
    garbage collector's reach (``gc.freeze``).

    A full collection walks every tracked object: about 50,000 after the gait-phase node's start-up, 15-23 ms
    with the executor blocked and samples waiting, the largest latency spike of the node's own. Frozen
    objects are skipped, so the collections that still run see only what came after, in microseconds.
    """
    gc.collect()
    gc.freeze()


def _malloc_trim() -> Callable[[int], int] | None:
    """glibc's ``malloc_trim``, or None where the C library has none (musl, macOS)."""
    try:
        function = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None
    function.argtypes, function.restype = [ctypes.c_size_t], ctypes.c_int
    return function


MALLOC_TRIM = _malloc_trim()


def resident_bytes() -> int:
    """This process's resident set size (``/proc/self/statm``; 0 where there is no /proc)."""
    try:
        with open("/proc/self/statm", "rb") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


class FreedHeapReturner:
    """Hands the heap a burst of input left free back to the system (glibc ``malloc_trim(0)``), once the burst is over.

    Under a flood far above the expected rate rclpy's EventsExecutor queues one event per arrival (its queue is
    unbounded and ignores the subscription's depth); once the node has caught up the queue's memory is free, but
    glibc keeps it (small blocks spread over the arena of the middleware thread that queued them): RSS stayed 25-50
    MB above its start after a 10 s flood. :meth:`check`, called every ``period_s``, reads RSS (one read of /proc)
    and trims only when RSS stands more than ``threshold_mb`` above its floor (the lowest seen) and has not risen by
    a quarter of that over the last ``settle_s`` (the burst is over): a few times after a burst (as the queue
    drains), never on a node at its steady rate. A trim that returns less than half the excess (the memory is in
    use: a larger model, a flood still queued) moves the trigger up to the RSS it left, and back down to the floor
    after a wait that doubles with each such trim (1 s to ``max_wait_s``), so memory freed later is still returned.
    """

    def __init__(self, threshold_mb: float = 4.0, period_s: float = 0.25, settle_s: float = 1.0,
                 max_wait_s: float = 64.0, trim: Callable[[int], int] | None = MALLOC_TRIM,
                 resident: Callable[[], int] = resident_bytes) -> None:
        self.threshold_bytes = int(threshold_mb * 2**20)
        self.period_s = period_s
        self.max_wait_s = max_wait_s
        self._trim = trim
        self._resident = resident
        self._window = max(1, round(settle_s / period_s)) + 1
        self._recent: deque[int] = deque(maxlen=self._window)
        self._floor = 0  # 0: no reading yet
        self._trigger = 0
        self._retry_at = -math.inf
        self._wait_s = 0.5

    def check(self, now: float) -> tuple[int, int, float] | None:
        """Trim if due (``now``: time.monotonic()): (RSS before, RSS after, seconds the trim took), else None."""
        rss = self._resident()
        self._recent.append(rss)
        if self._trim is None or not rss:
            return None
        if not self._floor or rss < self._floor:
            self._floor = self._trigger = rss
        floor = self._floor
        if now >= self._retry_at:
            self._trigger = floor
        rising = rss > self._recent[0] + self.threshold_bytes // 4
        if rising or len(self._recent) < self._window or rss <= self._trigger + self.threshold_bytes:
            return None
        started = time.perf_counter()
        self._trim(0)
        seconds = time.perf_counter() - started
        after = self._resident()
        self._recent.append(after)
        self._floor = min(floor, after)
        if rss - after < (rss - floor) // 2:  # mostly in use: wait longer before trying at this level
            self._wait_s = min(2 * self._wait_s, self.max_wait_s)
            self._trigger, self._retry_at = after, now + self._wait_s
        else:
            self._wait_s, self._trigger = 0.5, self._floor
        return rss, after, seconds


def _shutting_down(grace_s: float = 1.0) -> bool:
    """Whether the default context is shut down, or is within ``grace_s`` (rclpy shuts it down from its own
    thread after a signal, so an error raised by the signal itself can arrive a moment before that)."""
    deadline = time.monotonic() + grace_s
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not rclpy.ok()


def init_node_process(args: list[str] | None) -> None:
    """``rclpy.init`` for a node's process, Ctrl-C left to rclpy's own handler, which shuts the context down and
    so ends the spin. rclpy's handler then calls Python's, whose KeyboardInterrupt was raised inside whatever
    callback ran: the EventsExecutor printed it as FATAL with a stack, in 17 of 20 Ctrl-C of a node under a
    flood of input. Python's handler is a no-op here, as SIGTERM's is (rclpy handles both)."""
    signal.signal(signal.SIGINT, lambda _signum, _frame: None)
    rclpy.init(args=args)


def unless_shut_down(node: Node, callback: Callable[..., None]) -> Callable[..., None]:
    """``callback`` for a timer or a subscription, an error it raises once a signal has shut the context down (its
    log line or publish on the invalid context) passed over: that is the shutdown, not a fault, and the
    EventsExecutor, which catches it inside the executor, printed it as FATAL with a stack on Ctrl-C."""
    def run(*args: Any) -> None:
        try:
            callback(*args)
        except Exception:
            if node.context.ok():
                raise

    return run


def spin(node: Node, executor_kind: str = "events") -> None:
    """Run ``node`` on the default context until SIGINT/SIGTERM, then shut down cleanly; between callbacks,
    hand the heap a burst of input left free back to the system (:class:`FreedHeapReturner`)."""
    freeze_startup_objects()
    try:
        executor = create_executor(executor_kind)
        executor.add_node(node)
    except Exception:
        if not _shutting_down():  # a signal right after start-up shut the context down under the executor
            raise
        node.destroy_node()
        return
    returner = FreedHeapReturner()
    next_check = time.monotonic() + returner.period_s
    try:
        # Not executor.spin(): rclpy 7.1.6's EventsExecutor.spin() does not return when a signal shuts the
        # context down, spin_once() raises ExternalShutdownException then.
        while rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.5)
                now = time.monotonic()
                if now >= next_check:
                    next_check = now + returner.period_s
                    trimmed = returner.check(now)
                    if trimmed is not None:
                        node.get_logger().info(
                            f"returned freed heap to the system: RSS {trimmed[0] / 2**20:.1f} -> "
                            f"{trimmed[1] / 2**20:.1f} MB ({trimmed[2] * 1000:.1f} ms)")
            except Exception:
                # A signal shuts the context down between any two calls of a running callback, whose next
                # publish then fails ("publisher's context is invalid"), or interrupts a conversion inside the
                # executor (a RuntimeError from pybind11) just before rclpy's signal thread shuts the context
                # down: that is the shutdown, not a fault.
                if not _shutting_down():
                    raise
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def recent_percentiles_us(durations_ns: Reversible[int], count: int) -> tuple[float, float]:
    """p50 and p99 (us) of the last ``count`` durations (NaN when there are none), interpolated like
    ``numpy.percentile``'s default; in plain Python, since it runs on the executor thread between samples and
    numpy's percentile costs about 100 us a call there (23 ms the first time).
    """
    recent = sorted(islice(reversed(durations_ns), max(0, count)))
    if not recent:
        return math.nan, math.nan
    return _percentile(recent, 50) / 1000.0, _percentile(recent, 99) / 1000.0


def _percentile(ordered: list[int], q: float) -> float:
    position = (len(ordered) - 1) * q / 100.0
    low = math.floor(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)
