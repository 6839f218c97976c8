"""Resampling a walking recording to another rate: how one recording stands in for encoders at 150 or 500 Hz,
and, with its time axis stretched, for the same subject walking at another cadence.

Joint angles are interpolated with a cubic spline (they are smooth, low-pass signals), forces linearly, and
binary contact by the last value (a step signal must not be smoothed); contact truth is then derived at the
new rate exactly as for a recording made at that rate.
"""

from __future__ import annotations

import csv
import os

import numpy as np
from scipy.interpolate import CubicSpline

from ncd_ros.atomic import atomic_output
from ncd_ros.recording import JointSeries
from ncd_ros.walking_csv import CONTACT_SUFFIX, FORCE_SUFFIX, TIME_COLUMN, WalkingTable, read_walking_table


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


def stretch_table(table: WalkingTable, factor: float) -> WalkingTable:
    """The recording with its time axis scaled by ``factor`` (0.8: every stride 20 % shorter), at its own rate.

    Angles keep their values (the same movement, faster or slower), velocities scale by ``1 / factor``; the
    stretched signals are then resampled to the original sample rate, so only the cadence changes.
    """
    if not factor > 0:
        raise ValueError(f"stretch factor must be positive, got {factor}")
    joints = table.joints
    rate_hz = float(1.0 / np.median(np.diff(joints.stamps)))
    stretched = JointSeries(joints.stamps[0] + (joints.stamps - joints.stamps[0]) * factor, joints.joint_names,
                            joints.positions, None if joints.velocities is None else joints.velocities / factor)
    return resample_table(WalkingTable(table.path, stretched, table.force, table.contact), rate_hz)


def write_walking_csv(table: WalkingTable, path: str | os.PathLike) -> None:
    """Write the canonical CSV atomically (temporary file beside the target, then rename)."""
    joints = table.joints
    header = [TIME_COLUMN, *joints.joint_names]
    columns = [joints.stamps, *joints.positions.T]
    if joints.velocities is not None:
        header += [f"{name}_vel" for name in joints.joint_names]
        columns += list(joints.velocities.T)
    for signals, suffix in ((table.force, FORCE_SUFFIX), (table.contact, CONTACT_SUFFIX)):
        if signals is not None:
            header += [side + suffix for side in signals]
            columns += [np.asarray(values, dtype=float) for values in signals.values()]
    with atomic_output(path) as tmp, tmp.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(np.column_stack(columns).tolist())


def resample_csv(source: str | os.PathLike, target: str | os.PathLike, rate_hz: float) -> None:
    write_walking_csv(resample_table(read_walking_table(source), rate_hz), target)
