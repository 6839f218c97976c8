"""Resampling a walking recording to another rate: how one recording stands in for encoders at 150 or 500 Hz.

Joint angles are interpolated with a cubic spline (they are smooth, low-pass signals), forces linearly, and
binary contact by the last value (a step signal must not be smoothed); contact truth is then derived at the
new rate exactly as for a recording made at that rate.
"""

from __future__ import annotations

import os

import numpy as np
from scipy.interpolate import CubicSpline

from ncd_ros.data.recording import JointSeries
from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv


def resample_table(table: WalkingTable, rate_hz: float) -> WalkingTable:
    """The same recording on a uniform grid of ``rate_hz`` over the original time span."""
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    old = table.joints.stamps
    new = old[0] + np.arange(int(np.floor((old[-1] - old[0]) * rate_hz)) + 1) / rate_hz
    positions = CubicSpline(old, table.joints.positions, axis=0)(new)
    velocities = None if table.joints.velocities is None else CubicSpline(old, table.joints.velocities, axis=0)(new)
    force = None if table.force is None else {s: np.interp(new, old, f) for s, f in table.force.items()}
    last = np.searchsorted(old, new, side="right") - 1
    contact = None if table.contact is None else {s: c[last] for s, c in table.contact.items()}
    return WalkingTable(table.path, JointSeries(new, table.joints.joint_names, positions, velocities), force, contact)


def resample_csv(source: str | os.PathLike, target: str | os.PathLike, rate_hz: float) -> None:
    write_walking_csv(resample_table(read_walking_table(source), rate_hz), target)
