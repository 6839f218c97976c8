"""What the nodes share at the message level: ROS stamps <-> seconds, how a bad message is ignored, the gait-phase
node's name and the QoS of its topics (which the benchmark relay copies, so the two are measured on the same
terms)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from ncd_ros.data.recording import MAX_JOINT_VALUE
from ncd_ros.vocabulary import MAX_STAMP_S, stamp_parts, stamp_to_seconds

NODE_NAME = "gait_phase_node"
LATENCY_BUFFER = 8192  # per-sample durations kept for the diagnostics percentiles (> 1 s at 4 kHz)

# Sensor-data QoS (best effort: it matches reliable and best-effort publishers), but 100 samples deep
# instead of 5: 5 is 10 ms at 500 Hz, shorter than the executor stalls of a loaded 2-core machine, and a
# sample lost is a sample missing from the velocity estimate. 100 samples (200 ms at 500 Hz) outlast the
# estimator's default max gap, so anything older would restart the estimator anyway.
INPUT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=qos_profile_sensor_data.durability)
MODE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
EVENTS_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
FORECASTS_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
PHASE_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # <side>/phase: one per sample, like mode


def time_message(seconds: float) -> Time:
    """The ``builtin_interfaces/Time`` at ``seconds``; ValueError beyond what its int32 ``sec`` holds (rclpy
    would wrap it around to 1901, or assert with its field checks on)."""
    if not fits_time_message(seconds):
        raise ValueError(f"t={seconds} s is outside builtin_interfaces/Time's [-2**31, 2**31) s")
    sec, nanosec = stamp_parts(float(seconds))
    return Time(sec=sec, nanosec=nanosec)


def fits_time_message(seconds: float) -> bool:
    """Whether ``time_message`` can carry ``seconds``: a node checks before publishing rather than catch."""
    return math.isfinite(seconds) and -MAX_STAMP_S <= stamp_parts(float(seconds))[0] < MAX_STAMP_S


def stamp_seconds(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return stamp_to_seconds(stamp.sec, stamp.nanosec)


def named_values(names: Sequence[str], values: Sequence[float], expected: Sequence[str]) -> np.ndarray | None:
    """``values`` in the order of ``expected``: by their ``names`` when the message names them (in any order),
    by position when it does not; None unless they are exactly those, finite and within MAX_JOINT_VALUE."""
    array = np.asarray(values, dtype=float)
    if array.shape != (len(expected),):
        return None
    if len(names):
        if sorted(names) != sorted(expected):
            return None
        array = array[[list(names).index(name) for name in expected]]
    if not (np.isfinite(array).all() and (np.abs(array) <= MAX_JOINT_VALUE).all()):
        return None
    return array


class IgnoredMessages:
    """A node's count of the messages it ignores, each logged with the count so far, throttled to a line a second:
    a flood of bad messages costs a count and a few log lines, never the node.

    rclpy's logger takes the line built (no lazy formatting), so it is built for every ignored message, throttled
    or not: what it quotes of the message must be bounded (:func:`ncd_ros.errors.names_shown`, a few values)."""

    def __init__(self, logger: RcutilsLogger) -> None:
        self._logger = logger
        self.count = 0

    def ignore(self, what: str) -> None:
        self.count += 1
        self._logger.warning(f"ignoring {what} ({self.count} ignored so far)", throttle_duration_sec=1.0)
