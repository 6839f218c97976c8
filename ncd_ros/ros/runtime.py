"""What every node executable shares: its command line (``--help`` listing the ROS parameters), its executor,
start-up that fails in one line, the spin loop until a signal (with the start-up garbage out of the collector's
way), and the percentiles its diagnostics report."""

from __future__ import annotations

import argparse
import gc
import math
import sys
import textwrap
import time
from collections.abc import Callable, Mapping, Reversible, Sequence
from itertools import islice
from typing import Any, TypeVar

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from ncd_ros.errors import NcdError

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
    return parser.parse_args(remove_ros_args(list(sys.argv if argv is None else argv))[1:])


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
    """The node ``factory`` builds on the initialised default context; a bad model or file is one line on
    stderr and exit status 2, not a traceback; Ctrl-C while it is being built ends it quietly."""
    try:
        return factory()
    except (NcdError, OSError) as error:
        print(f"{name}: error: {error}", file=sys.stderr)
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


def _shutting_down(grace_s: float = 1.0) -> bool:
    """Whether the default context is shut down, or is within ``grace_s`` (rclpy shuts it down from its own
    thread after a signal, so an error raised by the signal itself can arrive a moment before that)."""
    deadline = time.monotonic() + grace_s
    while rclpy.ok() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not rclpy.ok()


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
