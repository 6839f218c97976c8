"""slip_mpc_node: the sampling MPC on the learned hybrid model, one control per hopper state.

Subscribes ``/slip/state`` (``sensor_msgs/JointState``, ``position`` = [x_m, xdot_m, z_m, zdot_m, x_t]) and
publishes ``/slip/control`` (``sensor_msgs/JointState``: ``effort`` = [u_s, u_t] named ``u_s, u_t``,
``header.stamp`` = that of the state it answers). A state whose stamp was already answered is ignored.
Parameters: ``model_path`` (from ``ncd slip train``), ``target_speed`` (0.4 m/s), ``controller``
(``sampling``, the sampling MPC, or ``sac``, Sequential Action Control).
"""

from __future__ import annotations

import sys

import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ncd_ros.errors import NcdError
from ncd_ros.ros.runtime import create_node_or_exit, spin
from ncd_ros.slip.control import CONTROLLERS, CostWeights
from ncd_ros.slip.dynamics import CONTROL_NAMES, STATE_NAMES, observation
from ncd_ros.slip.model import HybridKoopmanModel
from ncd_ros.slip.recording import CONTROL_TOPIC, STATE_TOPIC


class SlipMpcNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("slip_mpc_node", **kwargs)
        model_path = str(self.declare_parameter("model_path", "").value)
        target_speed = float(self.declare_parameter("target_speed", 0.4).value)
        kind = str(self.declare_parameter("controller", "sampling").value)
        if not model_path:
            raise NcdError("parameter model_path is empty: give the model file written by `ncd slip train`")
        if kind not in CONTROLLERS:
            raise NcdError(f"parameter controller is {kind!r}: choose one of {', '.join(CONTROLLERS)}")
        weights = CostWeights(target=(0.0, target_speed, 1.6, 0.0, 0.0))
        self.controller = CONTROLLERS[kind](HybridKoopmanModel.load(model_path), weights)
        self.last_stamp: tuple[int, int] | None = None
        self.control_publisher = self.create_publisher(JointState, CONTROL_TOPIC, 10)
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, 10)

    def on_state(self, message: JointState) -> None:
        key = (message.header.stamp.sec, message.header.stamp.nanosec)
        if key == self.last_stamp or len(message.position) != len(STATE_NAMES):
            return
        self.last_stamp = key
        u = self.controller(observation(np.asarray(message.position, dtype=float)))
        reply = JointState(name=list(CONTROL_NAMES), effort=u.tolist())
        reply.header.stamp = message.header.stamp
        self.control_publisher.publish(reply)


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=sys.argv if args is None else args)
    spin(create_node_or_exit("slip_mpc_node", SlipMpcNode), "single")


if __name__ == "__main__":
    main()
