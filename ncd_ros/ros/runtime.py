"""What every node executable shares: its executor, start-up that fails in one line, the spin loop until a
signal, and the percentiles its diagnostics report."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Reversible
from itertools import islice
from typing import TypeVar

import numpy as np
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


def spin(node: Node, executor_kind: str = "events") -> None:
    """Run ``node`` on the default context until SIGINT/SIGTERM, then shut down cleanly."""
    executor = create_executor(executor_kind)
    executor.add_node(node)
    try:
        # Not executor.spin(): rclpy 7.1.6's EventsExecutor.spin() does not return when a signal shuts the
        # context down, spin_once() raises ExternalShutdownException then.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def recent_percentiles_us(durations_ns: Reversible[int], count: int) -> tuple[float, float]:
    """p50 and p99 (us) of the last ``count`` durations (NaN when there are none)."""
    recent = list(islice(reversed(durations_ns), max(0, count)))
    if not recent:
        return math.nan, math.nan
    p50, p99 = np.percentile(recent, [50, 99]) / 1000.0
    return float(p50), float(p99)
