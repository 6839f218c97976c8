"""slip_sim_node: the SLIP hopper simulated in real time at 100 Hz (or in lockstep with its controller).

Publishes ``/slip/state`` (``sensor_msgs/JointState``: ``position`` = [x_m, xdot_m, z_m, zdot_m, x_t] under
those names, ``header.stamp`` = simulated time) and ``/slip/mode`` (``std_msgs/UInt8``: true mode, 0 flight,
1 stance); subscribes ``/slip/control`` (``sensor_msgs/JointState``: ``effort`` = [u_s, u_t]). Parameters:
``rate_hz`` (100), ``initial_height`` (2.0 m), ``lockstep`` (false: a timer advances with the latest control;
true: one step per control message, so a run through the nodes equals the in-process one). Either way the
hopper stays at its start, its state repeated every period, until the first control arrives: a controller
that is still loading does not miss the start.
"""

from __future__ import annotations

import sys

import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8

from ncd_ros.ros.messages import stamp_seconds, time_message
from ncd_ros.ros.runtime import spin
from ncd_ros.slip.dynamics import CONTROL_NAMES, STATE_NAMES, SlipSimulator, initial_state
from ncd_ros.slip.recording import CONTROL_TOPIC, MODE_TOPIC, STATE_TOPIC


class SlipSimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("slip_sim_node", **kwargs)
        rate_hz = float(self.declare_parameter("rate_hz", 100.0).value)
        height = float(self.declare_parameter("initial_height", 2.0).value)
        self.lockstep = bool(self.declare_parameter("lockstep", False).value)
        self.simulator = SlipSimulator(dt=1.0 / rate_hz, state=initial_state(height))
        self.control: np.ndarray | None = None
        self.state_publisher = self.create_publisher(JointState, STATE_TOPIC, 10)
        self.mode_publisher = self.create_publisher(UInt8, MODE_TOPIC, 10)
        self.create_subscription(JointState, CONTROL_TOPIC, self.on_control, 10)
        # In lockstep the timer only repeats the current state until its control arrives (discovery may
        # lose the first messages); free running, it advances the hopper every period.
        self.create_timer(1.0 / rate_hz, self.on_timer)

    def on_control(self, message: JointState) -> None:
        if len(message.effort) != len(CONTROL_NAMES) or not np.isfinite(message.effort).all():
            self.get_logger().warning(f"ignoring control with effort {list(message.effort)}", throttle_duration_sec=1.0)
            return
        self.control = np.asarray(message.effort, dtype=float)
        if self.lockstep and abs(stamp_seconds(message.header.stamp) - self.simulator.time) < 1e-6:
            self.simulator.advance(self.control)
            self.publish_state()

    def on_timer(self) -> None:
        if not self.lockstep and self.control is not None and not self.simulator.fallen:
            self.simulator.advance(self.control)
        self.publish_state()

    def publish_state(self) -> None:
        message = JointState(name=list(STATE_NAMES), position=self.simulator.state.tolist())
        message.header.stamp = time_message(self.simulator.time)
        self.state_publisher.publish(message)
        self.mode_publisher.publish(UInt8(data=self.simulator.mode))


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=sys.argv if args is None else args)
    spin(SlipSimNode(), "single")


if __name__ == "__main__":
    main()
