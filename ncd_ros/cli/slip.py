"""``ncd slip``: train the learned hybrid model of the SLIP hopper, hop it with the MPC, score its indicator."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from ncd_ros.cli.arguments import add_force, check_output, check_outputs, finite, positive
from ncd_ros.cli.text import number
from ncd_ros.vocabulary import SLIP_CONTROLLER_NAMES, SLIP_MAX_TARGET_SPEED, SLIP_STEP_S


def register(subparsers: argparse._SubParsersAction) -> None:
    slip = subparsers.add_parser(
        "slip", help="SLIP hopper: learned guard, per-mode Koopman models, MPC",
        description="The spring-loaded inverted pendulum hopper of the paper's control study: learn its hybrid "
                    "model with NCD (train), score the learned guard (evaluate), hop it with model predictive "
                    "control on the learned model (control).")
    commands = slip.add_subparsers(dest="slip_command", metavar="SLIP_COMMAND", required=True,
                                   parser_class=type(slip))

    train = commands.add_parser(
        "train", help="simulate training data with a true-model controller, fit NCD",
        description="Simulate SECONDS of hopping under a Raibert-style controller on the true model, with "
                    "exploration noise, and fit the hybrid model: NCD modes, an SVM guard, one Koopman model per "
                    "mode.")
    train.add_argument("-o", "--output", required=True, metavar="MODEL", help="model file to write (.npz)")
    train.add_argument("--bag", type=Path, metavar="BAG",
                       help="also save the training trajectory as this rosbag2 bag (default: no bag)")
    train.add_argument("--seconds", type=_simulated_seconds, default=30.0,
                       help="simulated training data, s (default 30)")
    train.add_argument("--seed", type=_seed, default=0, help="seed of commands and exploration (default 0)")
    add_force(train)
    train.set_defaults(run=run_train)

    control = commands.add_parser(
        "control", help="hop the true hopper with the MPC on the learned model",
        description="Hop the simulated true hopper from z = 2 m at rest, the controller seeing only the learned "
                    "model; print the mean forward speed after 5 s, heights, whether it fell and the controller's "
                    "step times.")
    control.add_argument("--model", required=True, type=Path, metavar="MODEL",
                         help="SLIP model file from `ncd slip train`")
    control.add_argument("--seconds", type=_simulated_seconds, default=60.0, help="simulated time, s (default 60)")
    control.add_argument("--target-speed", type=_target_speed, default=0.4, metavar="M_PER_S",
                         help=f"forward speed to reach, m/s, within +-{SLIP_MAX_TARGET_SPEED:g} (default 0.4)")
    control.add_argument("--push", type=_push, action="append", default=[], metavar="T:DV",
                         help=f"at time T >= 0 (s, within --seconds) add DV (m/s, within +-{SLIP_MAX_TARGET_SPEED:g}) "
                              "to the forward speed; repeatable (default: no push)")
    control.add_argument("--controller", choices=SLIP_CONTROLLER_NAMES, default=SLIP_CONTROLLER_NAMES[0],
                         help="sampling MPC (default) or discrete Sequential Action Control, both on the model")
    control.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    control.add_argument("--plot", metavar="PNG", help="write a PNG of the trajectory and the controls")
    add_force(control)
    control.set_defaults(run=run_control)

    evaluate = commands.add_parser(
        "evaluate", help="indicator accuracy against the analytic guard, held-out runs",
        description="Score the learned guard (the SVM mode indicator) against the analytic stance/flight guard "
                    "on held-out runs at constant and at varying speed: the share of samples it gets right.")
    evaluate.add_argument("--model", required=True, type=Path, metavar="MODEL",
                          help="SLIP model file from `ncd slip train`")
    evaluate.add_argument("--json", action="store_true", help="print the accuracies (0..1) as one JSON object")
    evaluate.set_defaults(run=run_evaluate)


# an hour of hopping: training on it takes 6 minutes and 1.2 GB (a day, hours and 24 GB; 1e308 s, more than exists)
MAX_SIMULATED_S = 3600.0


def _simulated_seconds(text: str) -> float:
    """A simulated duration of at least one step (none gives an empty run) and at most an hour."""
    value = positive(text)
    if not SLIP_STEP_S <= value <= MAX_SIMULATED_S:
        raise argparse.ArgumentTypeError(f"must be at least one {SLIP_STEP_S:g} s step and at most "
                                         f"{MAX_SIMULATED_S:g} s, not {text}")
    return value


def _target_speed(text: str) -> float:
    """A set-point the MPC node would take too (its ``target_speed`` parameter has the same bound)."""
    value = finite(text)
    if not abs(value) <= SLIP_MAX_TARGET_SPEED:
        raise argparse.ArgumentTypeError(f"must be within +-{SLIP_MAX_TARGET_SPEED:g} m/s, not {text}")
    return value


def _seed(text: str) -> int:
    """A non-negative integer: numpy's generators take no negative seed."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, not {text}")
    return value


def _push(text: str) -> tuple[float, float]:
    """``T:DV``: at time T >= 0 (s) add DV (m/s), no larger than the largest set-point: a push of 1e308 m/s
    overflowed the simulation into a "did not fall" summary."""
    try:
        when, delta = (finite(part) for part in text.split(":"))
    except (argparse.ArgumentTypeError, ValueError):  # ValueError: not two parts
        raise argparse.ArgumentTypeError(f"expected TIME:DELTA_SPEED, two finite numbers (e.g. 20:0.5), "
                                         f"not {text!r}") from None
    if when < 0 or not abs(delta) <= SLIP_MAX_TARGET_SPEED:
        raise argparse.ArgumentTypeError(f"{text}: the time must be >= 0 s and the speed change within "
                                         f"+-{SLIP_MAX_TARGET_SPEED:g} m/s")
    return when, delta


def run_train(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import check_new_bag
    from ncd_ros.slip.expert import simulate_raibert
    from ncd_ros.slip.learn import train
    from ncd_ros.slip.recording import write_trajectory_bag

    if args.bag is not None:
        check_new_bag(args.bag)
    check_outputs(args.force, (args.output, args.bag), inputs=())
    trajectory = simulate_raibert(args.seconds, seed=args.seed)
    model = train(trajectory)
    if args.bag is not None:
        write_trajectory_bag(trajectory, args.bag)
    try:
        model.save(args.output)
    except BaseException:  # all or nothing: the bag of a model that was not written goes too
        if args.bag is not None:
            shutil.rmtree(args.bag, ignore_errors=True)
        raise
    print(f"{args.output}: {model.n_modes} modes, basis {model.basis_spec}, trained on {args.seconds:g} s")
    return 0


def run_control(args: argparse.Namespace) -> int:
    from ncd_ros.slip.control import CONTROLLERS, CostWeights, run_closed_loop
    from ncd_ros.slip.model import HybridKoopmanModel

    check_output(args.plot, args.force, inputs=(args.model,))
    pushes = tuple(args.push)
    model = HybridKoopmanModel.load(args.model)
    weights = CostWeights.for_speed(args.target_speed)
    run = run_closed_loop(CONTROLLERS[args.controller](model, weights), args.seconds, pushes=pushes)
    summary = run.summary()
    if args.plot is not None:
        from ncd_ros.slip.plots import plot_run

        plot_run(run, args.plot)
    if args.json:
        print(json.dumps(summary))
    else:
        print("\n".join(control_lines(summary)))
    return 0


# The text of each ``run.summary()`` figure: (label, unit); the JSON keeps the keys and exact values.
CONTROL_FIGURES = {
    "mean_speed": ("mean forward speed after 5 s", "m/s"),
    "target_speed": ("target speed", "m/s"),
    "min_height": ("lowest body height", "m"),
    "mean_height": ("mean body height after 5 s", "m"),
    "mean_apex_height": ("mean apex height after 5 s", "m"),
    "fell": ("fell", ""),
    "step_ms_p50": ("controller step p50", "ms"),
    "step_ms_p99": ("controller step p99", "ms"),
    "step_cpu_ms_p99": ("controller step CPU p99", "ms"),
}


def control_lines(summary: dict) -> list[str]:
    """One ``label: value unit`` line per figure (``-`` where the run ended before the figure exists)."""
    width = max(len(label) for label, _ in CONTROL_FIGURES.values()) + 1
    lines = []
    for key, value in summary.items():
        label, unit = CONTROL_FIGURES.get(key, (key, ""))
        lines.append(f"{label + ':':{width}s} {number(value, unit, digits=4)}")
    return lines


def run_evaluate(args: argparse.Namespace) -> int:
    from ncd_ros.slip.expert import evaluation_trajectories
    from ncd_ros.slip.learn import indicator_accuracy
    from ncd_ros.slip.model import HybridKoopmanModel

    model = HybridKoopmanModel.load(args.model)
    scores = {f"accuracy_{name}": indicator_accuracy(model, run) for name, run in evaluation_trajectories().items()}
    if args.json:
        print(json.dumps(scores))
    else:
        for key, value in scores.items():
            print(f"{key}: {100 * value:.2f} %")
    return 0
