"""Control: the true-model data controller hops; the MPC hops on the learned model alone."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

from ncd_ros.cli import main
from ncd_ros.errors import InputDataError
from ncd_ros.slip.control import (
    MAX_SPEED_ERROR,
    CostWeights,
    SamplingMPC,
    SequentialActionController,
    run_closed_loop,
)
from ncd_ros.slip.dynamics import SlipSimulator
from ncd_ros.slip.expert import RaibertController, simulate_raibert
from ncd_ros.slip.learn import train


@pytest.fixture(scope="module")
def model():
    return train(simulate_raibert(30.0, seed=0))


def test_raibert_controller_hops_forward_at_the_commanded_sign() -> None:
    simulator, controller = SlipSimulator(), RaibertController()
    for _ in range(1000):
        simulator.advance(controller(simulator.state, 0.5, 1.6))
    assert not simulator.fallen and simulator.state[0] > 1.5


def test_mpc_sequences_respect_the_actuator_limits(model) -> None:
    mpc = SamplingMPC(model, n_samples=16, horizon=20)
    u = mpc(np.array([0.0, 1.5, -1.0, 0.0]))
    assert np.all(np.abs(u) <= [30.0, 5.0])
    assert mpc.plan.shape == (20, 2)


def test_short_closed_loop_run_stays_up_and_moves_forward(model) -> None:
    run = run_closed_loop(SamplingMPC(model, CostWeights()), 8.0)  # from z_m = 2 m at rest
    figures = run.summary()
    assert not run.fell and figures["min_height"] > 0.5
    assert 0.2 < figures["mean_speed"] < 0.6  # hopping forward at about the target of 0.4 m/s


def test_sequential_action_control_hops_on_the_learned_model(model) -> None:
    run = run_closed_loop(SequentialActionController(model, CostWeights()), 8.0)
    assert not run.fell and run.states[-1, 0] > 1.0


@pytest.mark.parametrize("controller", [SamplingMPC, SequentialActionController], ids=["sampling", "sac"])
def test_one_wild_speed_cannot_wind_the_speed_integral_up(model, controller) -> None:
    """Only the correction was clipped (to +-0.3 m/s): one observed speed of -1e6 m/s stored an integral of 1e4,
    and the set-point stayed 0.3 m/s high for hours (1e4 / 0.003 per step). The speed error integrated is bounded
    now (MAX_SPEED_ERROR, 10 m/s): that sample moves the integral by at most 10 m/s * dt, and a hopper 0.3 m/s
    too fast unwinds it in 34 steps. A hopper's own errors are integrated unclipped, as before."""
    mpc, hopper = controller(model, CostWeights()), controller(model, CostWeights())
    mpc(np.array([-1e6, 1.0, 0.0, 0.0]))  # [xdot_m, z_m, zdot_m, leg_dx]
    assert 0 < mpc.speed_error_integral <= MAX_SPEED_ERROR * model.dt + 1e-12
    for _ in range(34):
        mpc(np.array([0.7, 1.6, 0.0, 0.0]))
    assert mpc.speed_error_integral < 0
    hopper(np.array([0.4 + 9.0, 1.6, 0.0, 0.0]))  # 9 m/s too fast: within the bound, integrated as it is
    assert hopper.speed_error_integral == (0.4 - (0.4 + 9.0)) * model.dt


def test_cli_train_control_evaluate(tmp_path: Path) -> None:
    model_path, bag = tmp_path / "slip.npz", tmp_path / "train_bag"

    def ncd(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "ncd_ros.cli", "slip", *args], cwd=REPO,
                              capture_output=True, text=True, timeout=300)

    assert ncd("train", "-o", str(model_path), "--bag", str(bag)).returncode == 0
    assert model_path.is_file() and bag.is_dir()
    scores = json.loads(ncd("evaluate", "--model", str(model_path), "--json").stdout)
    assert set(scores) == {"accuracy_constant", "accuracy_varying"} and min(scores.values()) >= 0.995
    result = ncd("control", "--model", str(model_path), "--seconds", "2", "--json", "--push", "1:0.2",
                 "--plot", str(tmp_path / "run.png"))
    figures = json.loads(result.stdout)
    assert {"mean_speed", "target_speed", "min_height", "fell", "step_ms_p50", "step_ms_p99"} <= set(figures)
    assert (tmp_path / "run.png").is_file()
    bad = ncd("control", "--model", str(tmp_path / "run.png"), "--seconds", "1")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "run.png" in bad.stderr


@pytest.mark.parametrize("argv", [
    ["train", "--seconds", "5", "--seed", "-1"], ["train", "--seconds", "0.001"], ["train", "--seconds", "1e308"],
    ["control", "--seconds", "0.001"], ["control", "--push", "0.5:inf"], ["control", "--push", "nan:1"],
    ["control", "--target-speed", "nan"], ["control", "--target-speed", "5.5"],
    ["control", "--target-speed", "-5.5"], ["control", "--push", "0.5:1e308"], ["control", "--push", "0.5:-6"]])
def test_cli_refuses_values_the_simulation_cannot_run_at_parse_time(argv, model, tmp_path, capsys) -> None:
    """A negative seed, an empty or impossibly long run and a push to infinite speed ended in a ValueError or
    IndexError traceback; a nan set-point or push was accepted, and a set-point the MPC node refuses (beyond +-5
    m/s). Refused before any work, naming the option."""
    model_path, output = tmp_path / "slip.npz", tmp_path / "out.npz"
    model.save(model_path)
    where = ["-o", str(output)] if argv[0] == "train" else ["--model", str(model_path), "--seconds", "1"]
    with pytest.raises(SystemExit) as exit_:  # an argument error
        main(["slip", argv[0], *where, *argv[1:]])
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"argument {argv[-2]}:" in error and argv[-1] in error
    assert not output.exists()


def test_control_refuses_a_push_after_the_end_of_the_run(model, tmp_path, capsys) -> None:
    """A push at 100 s, or in the last step, of a 2 s run was silently never applied."""
    model_path = tmp_path / "slip.npz"
    model.save(model_path)
    assert main(["slip", "control", "--model", str(model_path), "--seconds", "2", "--push", "1:0.2",
                 "--push", "100:0.5", "--push", "1.995:0.1"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1
    assert "push 100:0.5 1.995:0.1 (time:speed): after the run's last step (1.99 s of a 2 s run)" in error


def test_train_refuses_a_bag_it_cannot_write_before_any_work(tmp_path, capsys) -> None:
    """``-o X --bag X`` wrote the bag, then failed on the model naming a hidden temporary and left the bag; an
    existing bag was refused only after the simulation and the fit. Both now fail first, writing nothing."""
    same, existing, model_path = tmp_path / "x", tmp_path / "old_bag", tmp_path / "slip.npz"
    existing.mkdir()
    assert main(["slip", "train", "--seconds", "6", "-o", str(same), "--bag", str(same)]) == 2
    assert "given for two outputs" in capsys.readouterr().err and not same.exists()
    assert main(["slip", "train", "--seconds", "6", "-o", str(model_path), "--bag", str(existing)]) == 2
    assert "bags are never overwritten" in capsys.readouterr().err and not model_path.exists()
    assert not any(existing.iterdir())


def test_training_data_that_leave_a_mode_without_dynamics_is_one_line(tmp_path, capsys) -> None:
    """20 s of seed 1: a learned mode kept a single snapshot pair, and the fit ended in a ValueError traceback
    ("no samples ... to fit a Koopman operator on") after a divide-by-zero warning."""
    assert main(["slip", "train", "--seconds", "20", "--seed", "1", "-o", str(tmp_path / "slip.npz")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "holds fewer than two pairs of consecutive samples" in error
    assert not any(tmp_path.iterdir())


def test_a_run_shorter_than_one_control_step_is_refused(model) -> None:
    """A model's step is its own (``dt`` in the file): a run that rounds to no step had no figures (IndexError)."""
    with pytest.raises(InputDataError, match=r"a 0\.004 s run rounds to no control step of the model \(0\.01 s each\)"):
        run_closed_loop(SamplingMPC(model), 0.004)


@pytest.mark.benchmark
def test_benchmark_sixty_seconds_from_two_metres(model) -> None:
    """The acceptance run: 60 s from z_m = 2 m at rest, target 0.4 m/s; prints the figures."""
    figures = run_closed_loop(SamplingMPC(model, CostWeights()), 60.0).summary()
    print("\nslip control 60 s, target 0.4 m/s:", json.dumps(figures))
    assert not figures["fell"] and 0.392 <= figures["mean_speed"] <= 0.408
