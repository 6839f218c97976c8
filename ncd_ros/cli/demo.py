"""``ncd demo``: the main job on the bundled bags (and the dev recordings when they are beside the repo)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ncd_ros.cli.arguments import non_negative


def run_demo(args: argparse.Namespace) -> int:
    from ncd_ros.evaluation.demo import run_demo as demo

    walking = None if args.no_dev_data else Path(args.data)
    summary = demo(Path(args.out), Path(args.bags), walking, slip_seconds=args.slip_seconds)
    print(f"ncd demo: results in {Path(args.out).resolve()} (start with {summary.resolve()})")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo", help="train, evaluate and plot on the bundled bags; SLIP chain; writes a results folder",
        description="The main job: train a gait model on each bundled walking bag (and on the dev recordings "
                    "when --data exists), evaluate it with the node's estimator, write the figures and a "
                    "Table-I-style summary, and run the SLIP chain briefly.")
    parser.add_argument("--out", default="results", help="output folder (default: results)")
    parser.add_argument("--bags", default="bags",
                        help="folder of the bundled bags (default: bags); without synth_walk in it the same "
                             "synthetic walk is generated into OUT/bags")
    parser.add_argument("--data", default="../shared/data/walking",
                        help="dev walking CSVs, used when present, else that case is skipped with the reason "
                             "(default: ../shared/data/walking)")
    parser.add_argument("--no-dev-data", action="store_true", help="only the bundled bags")
    parser.add_argument("--slip-seconds", type=non_negative, default=20.0,
                        help="length of the SLIP closed-loop run (default 20; 0 skips the SLIP chain)")
    parser.set_defaults(run=run_demo)
