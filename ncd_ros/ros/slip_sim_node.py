"""slip_sim_node: the SLIP hopper simulated in real time at 100 Hz (or in lockstep with its controller).

Publishes ``/slip/state`` (``sensor_msgs/JointState``: ``position`` = [x_m, xdot_m, z_m, zdot_m, x_t] under
those names, ``header.stamp`` = simulated time) and ``/slip/mode`` (``std_msgs/UInt8``: true mode, 0 flight,
1 stance); subscribes ``/slip/control`` (``sensor_msgs/JointState``: ``effort`` = [u_s, u_t]). Parameters:
``rate_hz`` (100), ``initial_height`` (2.0 m), ``lockstep`` (false: a timer advances with the latest control;
true: one step per control message, so a run through the nodes equals the in-process one). Either way the
hopper stays at its start, its state repeated every period, until the first control arrives: a controller
that is still loading does not miss the start. A control stamped after the simulated time answers no state
this simulator published (a stray stamp, another simulation's controller): it is logged and ignored, so it
cannot hold the loop.
"""

from __future__ import annotations

import sys

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt8

from ncd_ros.errors import NcdError, names_shown
from ncd_ros.ros.messages import IgnoredMessages, named_values, stamp_seconds, time_message
from ncd_ros.ros.runtime import (
    create_node_or_exit,
    declare_parameters,
    init_node_process,
    parse_node_arguments,
    spin,
)
from ncd_ros.slip.dynamics import CONTROL_NAMES, STATE_NAMES, SlipParams, SlipSimulator, initial_state
from ncd_ros.slip.recording import CONTROL_TOPIC, MODE_TOPIC, STATE_TOPIC
from ncd_ros.vocabulary import NS_PER_S

RATES_HZ = (1.0, 10_000.0)
STAMP_MATCH_S = 1e-6  # a control answers the state of this stamp (stamps round-trip to the nanosecond)
MAX_HEIGHT_M = SlipParams().max_start_height
MIN_HEIGHT_M = SlipParams().fall_height  # lower, the hopper starts fallen and never moves
NODE_NAME = "slip_sim_node"
DESCRIPTORS = {
    "rate_hz": ParameterDescriptor(
        description=f"simulation and publishing rate, Hz, in [{RATES_HZ[0]:g}, {RATES_HZ[1]:g}]",
        type=ParameterType.PARAMETER_DOUBLE, read_only=True),
    "initial_height": ParameterDescriptor(description=f"height the hopper starts from, at rest, m, in "
                                                      f"({MIN_HEIGHT_M:g}, {MAX_HEIGHT_M:g}]",
                                          type=ParameterType.PARAMETER_DOUBLE, read_only=True),
    "lockstep": ParameterDescriptor(
        description="advance one step per control message (a run through the nodes then equals the in-process "
                    "one) instead of one per timer period with the latest control",
        type=ParameterType.PARAMETER_BOOL, read_only=True),
}
DEFAULTS = {"rate_hz": 100.0, "initial_height": 2.0, "lockstep": False}


class SlipSimNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, DESCRIPTORS, DEFAULTS)
        rate_hz, height, self.lockstep = values["rate_hz"], values["initial_height"], values["lockstep"]
        if not RATES_HZ[0] <= rate_hz <= RATES_HZ[1]:
            raise NcdError(f"parameter rate_hz is {rate_hz:g}: give a rate in [{RATES_HZ[0]:g}, {RATES_HZ[1]:g}] Hz")
        if not MIN_HEIGHT_M < height <= MAX_HEIGHT_M:
            raise NcdError(f"parameter initial_height is {height:g}: give a height in ({MIN_HEIGHT_M:g}, "
                           f"{MAX_HEIGHT_M:g}] m (at {MIN_HEIGHT_M:g} m the hopper has fallen)")
        self.simulator = SlipSimulator(dt=1.0 / rate_hz, state=initial_state(height))
        self.control: np.ndarray | None = None
        self.control_stamp = -np.inf  # of the state the current control answers
        self.failed = False  # the simulator raised: the hopper no longer moves
        self.ignored_controls = IgnoredMessages(self.get_logger())  # malformed, or stamped after the simulated time
        self.state_publisher = self.create_publisher(JointState, STATE_TOPIC, 10)
        self.mode_publisher = self.create_publisher(UInt8, MODE_TOPIC, 10)
        self.create_subscription(JointState, CONTROL_TOPIC, self.on_control, 10)
        # In lockstep the timer only repeats the current state until its control arrives (discovery may
        # lose the first messages); free running, it advances the hopper every period.
        self.create_timer(1.0 / rate_hz, self.on_timer)

    def on_control(self, message: JointState) -> None:
        control = named_values(message.name, message.effort, CONTROL_NAMES)
        stamp = stamp_seconds(message.header.stamp)
        if control is None:
            self.ignored_controls.ignore(f"control {list(message.effort[:8])} of {names_shown(message.name)}: "
                                         f"expected {', '.join(CONTROL_NAMES)}, finite")
            return
        if message.header.stamp.nanosec >= NS_PER_S or stamp > self.simulator.time + STAMP_MATCH_S:
            self.ignored_controls.ignore(
                f"control stamped {message.header.stamp.sec} s {message.header.stamp.nanosec} ns: after the "
                f"simulated time {self.simulator.time:.3f} s, so it answers no state published here")
            return
        if stamp < self.control_stamp:  # an answer to an older state, arriving late: the newer one stands
            return
        self.control, self.control_stamp = control, stamp
        if self.lockstep and not self.failed and abs(stamp - self.simulator.time) < STAMP_MATCH_S:
            self.advance(control)
            self.publish_state()

    def on_timer(self) -> None:
        if not self.lockstep and self.control is not None and not (self.simulator.fallen or self.failed):
            self.advance(self.control)
        self.publish_state()

    def advance(self, control: np.ndarray) -> None:
        """One step with ``control``; a simulator fault stops the hopper, not the node. A fall is said once: the
        node goes on publishing the state lying on the ground, which alone looked like a running simulation."""
        was_up = not self.simulator.fallen
        try:
            self.simulator.advance(control)
        except ValueError as error:  # scipy's integrator on a state gone non-finite
            self.get_logger().error(f"simulation stopped at t={self.simulator.time:.3f} s: {error}; the state is "
                                    "published as it is until the node is restarted")
            self.failed = True
            return
        if was_up and self.simulator.fallen:
            self.get_logger().warning(
                f"the hopper fell at t={self.simulator.time:.3f} s (mass height {self.simulator.state[2]:.3f} m); the "
                "state is published as it lies until the node is restarted"
                + ("" if self.lockstep else ": free-running needs controls within each step (lockstep:=true waits)"))

    def publish_state(self) -> None:
        message = JointState(name=list(STATE_NAMES), position=self.simulator.state.tolist())
        message.header.stamp = time_message(self.simulator.time)
        self.state_publisher.publish(message)
        self.mode_publisher.publish(UInt8(data=self.simulator.mode))


def main(args: list[str] | None = None) -> None:
    parse_node_arguments(NODE_NAME, __doc__, DESCRIPTORS, DEFAULTS, args)
    init_node_process(sys.argv if args is None else args)
    spin(create_node_or_exit(NODE_NAME, SlipSimNode), "single")


if __name__ == "__main__":
    main()
