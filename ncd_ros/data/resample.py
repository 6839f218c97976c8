"""Resampling a walking recording to another rate: how one recording stands in for encoders at 150 or 500 Hz,
and, with its time axis stretched, for the same subject walking at another cadence.

Joint angles are interpolated with a cubic spline (they are smooth, low-pass signals), forces linearly, and
binary contact by the last value (a step signal must not be smoothed); contact truth is then derived at the
new rate exactly as for a recording made at that rate.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

from ncd_ros.data.recording import JointSeries
from ncd_ros.data.units import sample_rate_hz
from ncd_ros.data.walking_csv import WalkingTable


def positions_at(joints: JointSeries, times: np.ndarray) -> np.ndarray:
    """Joint positions at ``times`` (absolute stamps inside the recording), interpolated by a cubic spline."""
    return CubicSpline(joints.stamps, joints.positions, axis=0)(times)


def resample_table(table: WalkingTable, rate_hz: float) -> WalkingTable:
    """The same recording on a uniform grid of ``rate_hz`` over the original time span."""
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    old = table.joints.stamps
    new = old[0] + np.arange(int(np.floor((old[-1] - old[0]) * rate_hz)) + 1) / rate_hz
    positions = positions_at(table.joints, new)
    velocities = None if table.joints.velocities is None else CubicSpline(old, table.joints.velocities, axis=0)(new)
    force = None if table.force is None else {s: np.interp(new, old, f) for s, f in table.force.items()}
    last = np.searchsorted(old, new, side="right") - 1
    contact = None if table.contact is None else {s: c[last] for s, c in table.contact.items()}
    return WalkingTable(table.path, JointSeries(new, table.joints.joint_names, positions, velocities), force, contact)


def stretch_table(table: WalkingTable, factor: float) -> WalkingTable:
    """The recording with its time axis scaled by ``factor`` (0.8: every stride 20 % shorter), at its own rate.

    Angles keep their values (the same movement, faster or slower), velocities scale by ``1 / factor``; the
    stretched signals are then resampled to the original sample rate, so only the cadence changes.
    """
    if not factor > 0:
        raise ValueError(f"stretch factor must be positive, got {factor}")
    joints = table.joints
    rate_hz = sample_rate_hz(joints.stamps)
    stretched = JointSeries(joints.stamps[0] + (joints.stamps - joints.stamps[0]) * factor, joints.joint_names,
                            joints.positions, None if joints.velocities is None else joints.velocities / factor)
    return resample_table(WalkingTable(table.path, stretched, table.force, table.contact), rate_hz)
