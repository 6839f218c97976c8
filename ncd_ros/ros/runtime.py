"""What every node executable shares: its executor, start-up that fails in one line, the spin loop until a
signal (with the start-up garbage out of the collector's way), and the percentiles its diagnostics report."""

from __future__ import annotations

import gc
import math
import sys
from collections.abc import Callable, Reversible
from itertools import islice
from typing import TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from ncd_ros.errors import NcdError

EXECUTORS = {"events": EventsExecutor, "single": SingleThreadedExecutor}
NodeType = TypeVar("NodeType", bound=Node)


def create_executor(kind: str = "events", context: Context | None = None) -> Executor:
    """``events``: rclpy's EventsExecutor, the default (a fraction of the CPU of the other at 500 Hz, see
    the README); ``single``: the SingleThreadedExecutor, the fallback should the experimental one fail."""
    return EXECUTORS[kind](context=context)


def create_node_or_exit(name: str, factory: Callable[[], NodeType]) -> NodeType:
    """The node ``factory`` builds on the initialised default context; a bad model or file is one line on
    stderr and exit status 2, not a traceback."""
    try:
        return factory()
    except (NcdError, OSError) as error:
        print(f"{name}: error: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)


def freeze_startup_objects() -> None:
    """Collect once, then move every object that survived start-up (modules, the model, rclpy) out of the
    garbage collector's reach (``gc.freeze``).

    A full collection walks every tracked object: about 50,000 after the gait-phase node's start-up, 15-23 ms
    with the executor blocked and samples waiting, the largest latency spike of the node's own. Frozen
    objects are skipped, so the collections that still run see only what came after, in microseconds.
    """
    gc.collect()
    gc.freeze()


def spin(node: Node, executor_kind: str = "events") -> None:
    """Run ``node`` on the default context until SIGINT/SIGTERM, then shut down cleanly."""
    freeze_startup_objects()
    executor = create_executor(executor_kind)
    executor.add_node(node)
    try:
        # Not executor.spin(): rclpy 7.1.6's EventsExecutor.spin() does not return when a signal shuts the
        # context down, spin_once() raises ExternalShutdownException then.
        while rclpy.ok():
            try:
                executor.spin_once(timeout_sec=0.5)
            except Exception:
                # A signal shuts the context down between any two calls of a running callback, whose next
                # publish then fails ("publisher's context is invalid"): that is the shutdown, not a fault.
                if rclpy.ok():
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
