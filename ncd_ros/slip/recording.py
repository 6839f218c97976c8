"""SLIP runs as bags, on the topics the SLIP nodes use."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ncd_ros.data.bag_io import TYPESTORE, JointState, make_header, write_bag
from ncd_ros.slip.dynamics import CONTROL_NAMES, STATE_NAMES
from ncd_ros.slip.expert import Trajectory
from ncd_ros.vocabulary import seconds_to_ns

STATE_TOPIC = "/slip/state"
CONTROL_TOPIC = "/slip/control"
MODE_TOPIC = "/slip/mode"


def write_trajectory_bag(trajectory: Trajectory, path: str | Path, storage: str = "mcap") -> Path:
    """The run as a bag: ``/slip/state`` and ``/slip/control`` as ``sensor_msgs/JointState`` (state in
    ``position`` named x_m, xdot_m, z_m, zdot_m, x_t; control in ``effort`` named u_s, u_t) and the true
    mode as ``std_msgs/UInt8`` on ``/slip/mode`` (0 flight, 1 stance) - the topics the SLIP nodes use."""
    uint8 = TYPESTORE.types["std_msgs/msg/UInt8"]
    empty = np.zeros(0)

    def messages():
        for stamp, state, control, mode in zip(
            trajectory.times, trajectory.states, trajectory.controls, trajectory.modes, strict=True
        ):
            ns = seconds_to_ns(float(stamp))
            header = make_header(float(stamp))
            yield STATE_TOPIC, JointState(header=header, name=list(STATE_NAMES), position=state, velocity=empty,
                                          effort=empty), ns
            yield CONTROL_TOPIC, JointState(header=header, name=list(CONTROL_NAMES), position=empty,
                                            velocity=empty, effort=control), ns
            yield MODE_TOPIC, uint8(data=int(mode)), ns

    return write_bag(path, messages(), storage=storage)
