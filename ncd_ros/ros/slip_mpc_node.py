"""slip_mpc_node: the sampling MPC on the learned hybrid model, one control per hopper state.

Subscribes ``/slip/state`` (``sensor_msgs/JointState``, ``position`` = [x_m, xdot_m, z_m, zdot_m, x_t]) and
publishes ``/slip/control`` (``sensor_msgs/JointState``: ``effort`` = [u_s, u_t] named ``u_s, u_t``,
``header.stamp`` = that of the state it answers). A state not newer than the last one answered is ignored
(a repeat, a late message), unless it is more than ``NEW_TIME_BASE_S`` older: then the simulation has been
restarted (or the last state answered was a stray stamp far ahead), and it is answered as a new time base. A state
no hopper can be in (:meth:`~ncd_ros.slip.dynamics.SlipParams.possible`) is ignored, counted and logged like a
malformed one, before the controller sees it: one such state once wound up the speed integral for hours.
Parameters (read at start, read-only): ``model_path`` (from ``ncd slip train``), ``target_speed`` (0.4 m/s,
within +-5), ``controller`` (``sampling``, the sampling MPC, or ``sac``, Sequential Action Control).
"""

from __future__ import annotations

import sys

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ncd_ros.data.recording import MAX_JOINT_VALUE
from ncd_ros.errors import NcdError, names_shown
from ncd_ros.ros.messages import IgnoredMessages, named_values, stamp_seconds
from ncd_ros.ros.runtime import (
    create_node_or_exit,
    declare_parameters,
    init_node_process,
    parse_node_arguments,
    spin,
)
from ncd_ros.slip.control import CONTROLLERS, CostWeights
from ncd_ros.slip.dynamics import CONTROL_NAMES, STATE_NAMES, observation
from ncd_ros.slip.model import HybridKoopmanModel
from ncd_ros.slip.recording import CONTROL_TOPIC, STATE_TOPIC
from ncd_ros.vocabulary import NS_PER_S, SLIP_MAX_TARGET_SPEED

NODE_NAME = "slip_mpc_node"
NEW_TIME_BASE_S = 1.0  # 100 periods at 100 Hz: no late message is that late
DESCRIPTORS = {
    "model_path": ParameterDescriptor(description="SLIP model file written by `ncd slip train` (required)",
                                      type=ParameterType.PARAMETER_STRING, read_only=True),
    "target_speed": ParameterDescriptor(
        description=f"forward speed the controller steers to, m/s, in [-{SLIP_MAX_TARGET_SPEED:g}, "
                    f"{SLIP_MAX_TARGET_SPEED:g}]",
        type=ParameterType.PARAMETER_DOUBLE, read_only=True),
    "controller": ParameterDescriptor(
        description=f"{' or '.join(CONTROLLERS)}: the sampling MPC or Sequential Action Control, both on the "
                    "learned model", type=ParameterType.PARAMETER_STRING, read_only=True),
}
DEFAULTS = {"model_path": "", "target_speed": 0.4, "controller": "sampling"}


class SlipMpcNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, DESCRIPTORS, DEFAULTS)
        model_path, target_speed, kind = values["model_path"], values["target_speed"], values["controller"]
        if not model_path:
            raise NcdError("parameter model_path is empty: give the model file written by `ncd slip train`")
        if not abs(target_speed) <= SLIP_MAX_TARGET_SPEED:
            raise NcdError(f"parameter target_speed is {target_speed}: give a speed in [-{SLIP_MAX_TARGET_SPEED:g}, "
                           f"{SLIP_MAX_TARGET_SPEED:g}] m/s")
        if kind not in CONTROLLERS:
            raise NcdError(f"parameter controller is {kind!r}: choose one of {', '.join(CONTROLLERS)}")
        weights = CostWeights.for_speed(target_speed)
        self.controller = CONTROLLERS[kind](HybridKoopmanModel.load(model_path), weights)
        self.params = self.controller.params  # of the hopper it controls: what a state of it can be
        self.last_stamp: float | None = None
        self.ignored_states = IgnoredMessages(self.get_logger())  # malformed, not a time, or no hopper's
        self.control_publisher = self.create_publisher(JointState, CONTROL_TOPIC, 10)
        self.create_subscription(JointState, STATE_TOPIC, self.on_state, 10)

    def on_state(self, message: JointState) -> None:
        """Answer a new, well-formed state; a bad one is logged and skipped (the hopper keeps its last control)."""
        stamp = stamp_seconds(message.header.stamp)
        if message.header.stamp.nanosec >= NS_PER_S:
            self.ignored_states.ignore(f"a state stamped with nanosec {message.header.stamp.nanosec}: not a time")
            return
        if self.last_stamp is not None and stamp <= self.last_stamp:
            if stamp > self.last_stamp - NEW_TIME_BASE_S:
                return
            self.get_logger().info(f"state at t={stamp:.3f} s, {self.last_stamp - stamp:.3f} s before the last "
                                   "one answered: a new time base (a restarted simulation), answered",
                                   throttle_duration_sec=1.0)
        state = named_values(message.name, message.position, STATE_NAMES)
        if state is None or not self.params.possible(state):
            self.ignored_states.ignore(
                f"state {list(message.position[:8])} of {names_shown(message.name)}: expected "
                f"{', '.join(STATE_NAMES)}, finite, within +-{MAX_JOINT_VALUE:g} and a hopper's (z_m >= 0, at most "
                f"{self.params.max_energy:g} J of kinetic and gravitational energy)")
            return
        self.last_stamp = stamp
        try:
            u = self.controller(observation(state))
        except Exception as error:  # a controller fault costs one control, never the node
            self.get_logger().error(f"controller failed on the state at t={stamp:.3f} s: "
                                    f"{type(error).__name__}: {error}", throttle_duration_sec=1.0)
            return
        if not np.isfinite(u).all():
            self.get_logger().error(f"controller gave a non-finite control {u.tolist()}: not sent",
                                    throttle_duration_sec=1.0)
            return
        reply = JointState(name=list(CONTROL_NAMES), effort=u.tolist())
        reply.header.stamp = message.header.stamp
        self.control_publisher.publish(reply)


def main(args: list[str] | None = None) -> None:
    parse_node_arguments(NODE_NAME, __doc__, DESCRIPTORS, DEFAULTS, args)
    init_node_process(sys.argv if args is None else args)
    spin(create_node_or_exit(NODE_NAME, SlipMpcNode), "single")


if __name__ == "__main__":
    main()
