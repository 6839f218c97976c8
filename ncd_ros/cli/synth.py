"""``ncd synth-walk``: a synthetic walking bag (joint states and foot forces) from the geometric walker."""

from __future__ import annotations

import argparse

from ncd_ros.cli.arguments import positive
from ncd_ros.cli.data import print_written
from ncd_ros.vocabulary import BAG_STORAGES, WALKER_PRESET_NAMES


def run_synth_walk(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import write_recording_chunks
    from ncd_ros.data.synth import iter_synthetic_walk, walker_params

    chunks = iter_synthetic_walk(args.seconds, args.rate, args.seed, walker_params(args.preset))
    print_written(write_recording_chunks(((walk.joints, walk.force, None) for walk in chunks), args.bag,
                                         storage=args.storage))
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "synth-walk", help="synthetic walking bag with geometric foot-contact truth",
        description="Generate hip and knee angles of both legs from normative gait curves with stride-to-stride "
                    "variability, cadence changes, encoder noise and quantisation; foot contact from a planar "
                    "leg-and-foot geometry, written as vertical force on /<side>_foot/wrench. Deterministic "
                    "for a seed.")
    parser.add_argument("bag", metavar="OUT_BAG", help="bag folder to create (must not exist)")
    parser.add_argument("--seconds", type=positive, default=60.0, help="duration in s (default: 60)")
    parser.add_argument("--rate", type=positive, default=100.0, help="sample rate in Hz (default: 100)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--preset", choices=WALKER_PRESET_NAMES, default="normal", help="walker (default: normal)")
    parser.add_argument("--storage", choices=BAG_STORAGES, default="mcap", help="bag storage (default: mcap)")
    parser.set_defaults(run=run_synth_walk)
