"""The words every layer shares, defined once: joint and event names, the emitted event, the scoring tolerance
and the conversion between seconds and ROS stamps.

The lowest layer of the package: pure Python, imported by the data readers, the gait model, the scorer, the
nodes and the CLI alike, so none of them has to import another's module for a name.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

JOINT_NAMES = ("left_hip", "left_knee", "right_hip", "right_knee")
SIDES = ("left", "right")
EVENT_KINDS = ("heel_strike", "toe_off")
EVENT_NAMES = tuple(f"{side}_{kind}" for side in SIDES for kind in EVENT_KINDS)


def joint_side(name: str) -> str | None:
    """The leg a joint's name puts it on: a word ``left`` / ``l`` or ``right`` / ``r`` in it, in any case
    (``left_hip``, ``l_hip_flexion``, ``hip_R``, ``right-knee``); None when it names neither leg, or both. A robot's
    own joint names then give per-leg channels as the default names do."""
    words = {word.lower() for word in re.split(r"[^A-Za-z0-9]+", name)}
    sides = [side for side in SIDES if side in words or side[0] in words]
    return sides[0] if len(sides) == 1 else None


JOINT_TOPIC = "/joint_states"
OFFSET_DRIFT_WARN_DEG = 15.0
"""A tracked joint-offset drift this large (the estimator compensates it) is worth a look at the sensor: the node's
diagnostics WARN and ``ncd evaluate`` warns beyond it (a flipped sign drifts by twice the joint's mean angle)."""
# The choices the `ncd` parser lists, here so that `ncd --help` starts without numpy, scipy or scikit-learn;
# the tables behind them (data.bag_io.STORAGES, data.synth.WALKER_PRESETS, evaluation.benchmark.METHODS,
# slip.control.CONTROLLERS, ros.runtime.EXECUTORS) stay beside their code, and a test checks that their keys are
# these names.
BAG_STORAGES = ("mcap", "sqlite3")
BAG_FILE_SUFFIXES = (".mcap", ".db3")  # a bag given as its storage file (rosbags reads no other)
WALKER_PRESET_NAMES = ("normal", "slow", "asymmetric", "impaired")
BENCHMARK_METHODS = ("ncd", "kinematic", "oscillator", "hmm", "supervised")
# ``ncd benchmark``'s summary: draws of each row's strides, and the share of them in which a method must be the
# lowest for its row to count as clearly won (at most 1 - it: clearly not won)
BENCHMARK_RESAMPLES = 2000
BENCHMARK_CLEAR = 0.95
SLIP_CONTROLLER_NAMES = ("sampling", "sac")
EXECUTOR_NAMES = ("events", "single")

SLIP_STEP_S = 0.01
"""The SLIP hopper's simulation and control step: what `ncd slip train` simulates at, and so its models' step."""
SLIP_MAX_TARGET_SPEED = 5.0
"""The largest forward speed (m/s, either sign) the SLIP controller is asked for, by the MPC node's parameter and
`ncd slip control --target-speed`: several times what the hopper reaches; beyond it every control saturates."""

TRAIN_START_S, TRAIN_DURATION_S = 5.0, 20.0
"""Protocol A's training window, [5, 25) s from a recording's first sample (scored from 25 s on): the default of
``ncd benchmark``, the demo and the stress table, so that every table in docs/ is on the same window."""

DEFAULT_TOLERANCE_S = 0.150
"""How far (s) an emitted event may be from its truth event and still match it (the paper's Table I)."""

NS_PER_S = 1_000_000_000
MAX_STAMP_S = 2**31
"""The first second a stamp cannot hold: ``builtin_interfaces/Time.sec`` is an int32 (2038-01-19 in system
time), a bag's log time an unsigned count of nanoseconds."""
LAST_STAMP_UTC = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(MAX_STAMP_S - 1))
"""The last second ``builtin_interfaces/Time`` holds, as a date: ``2038-01-19 03:14:07 UTC``."""


def event_source(name: str) -> str:
    """The ``TimeReference.source`` of an event: ``left_heel_strike`` -> ``left/heel_strike``.

    Names that are not gait events (``mode_a->mode_b`` transitions) are returned unchanged.
    """
    if name in EVENT_NAMES:
        side, kind = name.split("_", 1)
        return f"{side}/{kind}"
    return name


def event_name(source: str) -> str:
    """Inverse of :func:`event_source`: ``left/heel_strike`` -> ``left_heel_strike``; others unchanged."""
    candidate = source.replace("/", "_", 1)
    return candidate if candidate in EVENT_NAMES else source


@dataclass(frozen=True)
class Event:
    """One emitted event, as on the node's ``events`` topic.

    ``name``: an :data:`EVENT_NAMES` entry or ``mode_a->mode_b``; ``time``: the event's estimated time
    (``TimeReference.time_ref``); ``stamp``: the stamp of the input sample at which it was emitted
    (``header.stamp``).
    """

    name: str
    time: float
    stamp: float

    @property
    def source(self) -> str:
        """The ``TimeReference.source`` string of this event."""
        return event_source(self.name)


def seconds_to_ns(seconds: float) -> int:
    """Seconds as integer nanoseconds, rounded (``int()`` would truncate 0.29 s to 289999999 ns)."""
    return round(seconds * 1e9)


def stamp_parts(seconds: float) -> tuple[int, int]:
    """``(sec, nanosec)`` of the ROS stamp at ``seconds``, rounded to the nanosecond."""
    sec, nanosec = divmod(seconds_to_ns(seconds), NS_PER_S)
    return sec, nanosec


def stamp_to_seconds(sec: int, nanosec: int) -> float:
    """Seconds of a ROS stamp, the inverse of :func:`stamp_parts`: exact integer nanoseconds divided once, so
    every reader (bags, nodes, tests) gets the same float for the same stamp."""
    return (sec * NS_PER_S + nanosec) / 1e9
