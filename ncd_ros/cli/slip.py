"""``ncd slip``: train the learned hybrid model of the SLIP hopper, hop it with the MPC, score its indicator."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ncd_ros.cli.arguments import positive
from ncd_ros.errors import InputDataError


def register(subparsers: argparse._SubParsersAction) -> None:
    slip = subparsers.add_parser("slip", help="SLIP hopper: learned guard, per-mode Koopman models, MPC")
    commands = slip.add_subparsers(dest="slip_command", metavar="SLIP_COMMAND", required=True,
                                   parser_class=type(slip))

    train = commands.add_parser("train", help="simulate training data with a true-model controller, fit NCD")
    train.add_argument("-o", "--output", required=True, type=Path, help="model file to write (.npz)")
    train.add_argument("--bag", type=Path, help="also save the training trajectory as this rosbag2 bag")
    train.add_argument("--seconds", type=positive, default=30.0, help="training data length (default 30)")
    train.add_argument("--seed", type=int, default=0, help="seed of commands and exploration (default 0)")
    train.set_defaults(run=run_train)

    control = commands.add_parser("control", help="hop the true hopper with the MPC on the learned model")
    control.add_argument("--model", required=True, type=Path)
    control.add_argument("--seconds", type=positive, default=60.0)
    control.add_argument("--target-speed", type=float, default=0.4)
    control.add_argument("--push", action="append", default=[], metavar="T:DV",
                         help="at time T (s) add DV (m/s) to the forward speed; repeatable")
    control.add_argument("--controller", choices=("sampling", "sac"), default="sampling",
                         help="sampling MPC (default) or discrete Sequential Action Control, both on the model")
    control.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    control.add_argument("--plot", type=Path, help="write a PNG of the trajectory and the controls")
    control.set_defaults(run=run_control)

    evaluate = commands.add_parser("evaluate", help="indicator accuracy against the analytic guard, held-out runs")
    evaluate.add_argument("--model", required=True, type=Path)
    evaluate.add_argument("--json", action="store_true")
    evaluate.set_defaults(run=run_evaluate)


def _parse_push(text: str) -> tuple[float, float]:
    try:
        when, delta = (float(part) for part in text.split(":"))
    except ValueError:
        raise InputDataError(f"--push {text!r}: expected TIME:DELTA_SPEED, e.g. 20:0.5") from None
    return when, delta


def run_train(args: argparse.Namespace) -> int:
    from ncd_ros.slip.expert import simulate_raibert
    from ncd_ros.slip.learn import train
    from ncd_ros.slip.recording import write_trajectory_bag

    trajectory = simulate_raibert(args.seconds, seed=args.seed)
    model = train(trajectory)
    if args.bag is not None:
        write_trajectory_bag(trajectory, args.bag)
    model.save(args.output)
    print(f"{args.output}: {model.n_modes} modes, basis {model.basis_spec}, trained on {args.seconds:g} s")
    return 0


def run_control(args: argparse.Namespace) -> int:
    from ncd_ros.slip.control import CONTROLLERS, CostWeights, run_closed_loop
    from ncd_ros.slip.model import HybridKoopmanModel

    pushes = tuple(_parse_push(text) for text in args.push)
    model = HybridKoopmanModel.load(args.model)
    weights = CostWeights(target=(0.0, args.target_speed, 1.6, 0.0, 0.0))
    run = run_closed_loop(CONTROLLERS[args.controller](model, weights), args.seconds, pushes=pushes)
    summary = run.summary()
    if args.plot is not None:
        from ncd_ros.slip.plots import plot_run

        plot_run(run, args.plot)
    if args.json:
        print(json.dumps(summary))
    else:
        for key, value in summary.items():
            print(f"{key}: {value}")
    return 0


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
