"""Stretching a recording's time axis: the same movement at another cadence, at the original sample rate."""

from pathlib import Path

import numpy as np
import pytest

from ncd_ros.data.recording import JointSeries
from ncd_ros.data.resample import stretch_table
from ncd_ros.data.walking_csv import WalkingTable
from ncd_ros.vocabulary import JOINT_NAMES


def walking_table(period_s: float = 1.0, rate_hz: float = 100.0, seconds: float = 10.0) -> WalkingTable:
    """Sine joints and a square-wave foot force (on the ground the first 60 % of each stride), both legs."""
    stamps = np.arange(round(seconds * rate_hz)) / rate_hz
    phase = (stamps / period_s) % 1.0
    positions = np.column_stack([np.sin(2 * np.pi * (stamps / period_s + shift)) for shift in (0, 0.1, 0.5, 0.6)])
    force = {side: np.where(((phase + shift) % 1.0) < 0.6, 700.0, 0.0) for side, shift in (("left", 0.0),
                                                                                            ("right", 0.5))}
    return WalkingTable(Path("synthetic.csv"), JointSeries(stamps, JOINT_NAMES, positions), force, None)


@pytest.mark.parametrize("factor", [0.8, 1.25])
def test_stretching_scales_strides_and_truth_and_keeps_rate_and_angles(factor):
    table = walking_table()
    stretched = stretch_table(table, factor)
    stamps = stretched.joints.stamps
    assert np.median(np.diff(stamps)) == pytest.approx(0.01)
    assert stamps[-1] == pytest.approx(table.joints.stamps[-1] * factor, abs=0.01)
    assert np.abs(stretched.joints.positions).max() == pytest.approx(1.0, abs=1e-3)
    original, changed = table.recording().truth.events, stretched.recording().truth.events
    for name in original:
        assert np.median(np.diff(changed[name])) == pytest.approx(factor * np.median(np.diff(original[name])),
                                                                  abs=0.011)
    with pytest.raises(ValueError, match="positive"):
        stretch_table(table, 0.0)
