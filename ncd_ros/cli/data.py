"""Data subcommands: ``import-csv``."""

from __future__ import annotations

import argparse

from ncd_ros.data.bag_io import STORAGES, import_walking_csv


def run_import_csv(args: argparse.Namespace) -> int:
    import_walking_csv(args.csv, args.bag, storage=args.storage)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "import-csv", help="canonical walking CSV -> rosbag2 (MCAP or sqlite3)",
        description="Convert a canonical walking CSV (time, left_hip, left_knee, right_hip, right_knee, optional "
                    "<joint>_vel, left_grf/right_grf or left_contact/right_contact) to a bag of the contract "
                    "layout: /joint_states, /<side>_foot/wrench (force.z), /<side>_foot/contact.")
    parser.add_argument("csv", metavar="CSV", help="canonical walking CSV file")
    parser.add_argument("bag", metavar="BAG", help="bag folder to create (must not exist)")
    parser.add_argument("--storage", choices=tuple(STORAGES), default="mcap", help="bag storage (default: mcap)")
    parser.set_defaults(run=run_import_csv)
