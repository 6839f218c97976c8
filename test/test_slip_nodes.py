"""The SLIP sim and MPC nodes in one process, in lockstep: the run through topics equals the in-process run."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_harness import TIMEOUT_S, ros_context

from ncd_ros.ros.slip_mpc_node import SlipMpcNode
from ncd_ros.ros.slip_sim_node import SlipSimNode
from ncd_ros.slip.control import SamplingMPC
from ncd_ros.slip.dynamics import SlipSimulator, observation
from ncd_ros.slip.expert import simulate_raibert
from ncd_ros.slip.learn import train

STEPS = 25


def test_closed_loop_through_nodes_matches_in_process(tmp_path: Path) -> None:
    model = train(simulate_raibert(30.0, seed=0))
    model_path = model.save(tmp_path / "slip.npz")

    simulator, mpc = SlipSimulator(), SamplingMPC(model, seed=0)
    expected = []
    for _ in range(STEPS):
        simulator.advance(mpc(observation(simulator.state)))
        expected.append(simulator.state.copy())

    with ros_context() as context:
        sim = SlipSimNode(context=context, parameter_overrides=[Parameter("lockstep", value=True)])
        controller = SlipMpcNode(context=context, parameter_overrides=[Parameter("model_path", value=str(model_path))])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(sim)
        executor.add_node(controller)
        deadline = time.monotonic() + TIMEOUT_S
        while sim.simulator.time < STEPS * sim.simulator.dt - 1e-9 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        reached = sim.simulator.time
        final = sim.simulator.state.copy()
        executor.shutdown()
        sim.destroy_node()
        controller.destroy_node()
    assert reached >= STEPS * simulator.dt - 1e-9
    np.testing.assert_allclose(final, expected[-1], rtol=0, atol=1e-12)
