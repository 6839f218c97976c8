"""Data subcommands: ``import-csv``, ``bag-info``."""

from __future__ import annotations

import argparse
import json

from ncd_ros.vocabulary import BAG_STORAGES


def run_import_csv(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import import_walking_csv

    import_walking_csv(args.csv, args.bag, storage=args.storage)
    return 0


def run_bag_info(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import bag_summary

    summary = bag_summary(args.bag)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{summary['bag']}: {summary['storage']} ({', '.join(summary['files'])}), {summary['messages']} messages, "
          f"{summary['duration_s']:.1f} s (log time {summary['start_s']:.3f} .. {summary['end_s']:.3f} s); "
          f"window reads: {summary['window_reads']}")
    for topic in summary["topics"]:
        print(f"  {topic['topic']:28s} {topic['type']:36s} {topic['messages']}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    info = subparsers.add_parser(
        "bag-info", help="what a bag holds: topics, types, message counts, duration, whether it has an index",
        description="List a bag from its metadata and index only (nothing is decoded): storage, duration and "
                    "log-time range, messages per topic, and how `ncd train/evaluate` windows seek in it.")
    info.add_argument("bag", metavar="BAG", help="bag (folder, .mcap, .db3)")
    info.add_argument("--json", action="store_true", help="as one JSON object")
    info.set_defaults(run=run_bag_info)
    parser = subparsers.add_parser(
        "import-csv", help="canonical walking CSV -> rosbag2 (MCAP or sqlite3)",
        description="Convert a canonical walking CSV (time, left_hip, left_knee, right_hip, right_knee, optional "
                    "<joint>_vel, left_grf/right_grf or left_contact/right_contact) to a bag of the documented "
                    "layout: /joint_states, /<side>_foot/wrench (force.z), /<side>_foot/contact.")
    parser.add_argument("csv", metavar="CSV", help="canonical walking CSV file")
    parser.add_argument("bag", metavar="BAG", help="bag folder to create (must not exist)")
    parser.add_argument("--storage", choices=BAG_STORAGES, default="mcap", help="bag storage (default: mcap)")
    parser.set_defaults(run=run_import_csv)
