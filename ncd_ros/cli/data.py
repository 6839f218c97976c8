"""Data subcommands: ``import-csv``, ``bag-info``, ``recover-bag``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ncd_ros.cli.arguments import add_force, check_output
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import BAG_STORAGES


def run_import_csv(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import import_walking_csv

    print_written(import_walking_csv(args.csv, args.bag, storage=args.storage))
    return 0


def summary_lines(summary: dict) -> list[str]:
    """``ncd bag-info``'s listing: storage, messages, duration and how windows are read, then one line a topic."""
    return [f"{summary['bag']}: {summary['storage']} ({', '.join(summary['files'])}), {summary['messages']} messages, "
            f"{summary['duration_s']:.1f} s (log time {summary['start_s']:.3f} .. {summary['end_s']:.3f} s); "
            f"window reads: {summary['window_reads']}",
            *(f"  {topic['topic']:28s} {topic['type']:36s} {topic['messages']}" for topic in summary["topics"])]


def print_written(bag: Path) -> None:
    """What a command that writes a bag wrote, listed as ``ncd bag-info`` lists it."""
    from ncd_ros.data.bag_io import bag_summary

    print("wrote " + "\n".join(summary_lines(bag_summary(bag))))


def run_bag_info(args: argparse.Namespace) -> int:
    from ncd_ros.data.bag_io import bag_summary

    summary = bag_summary(args.bag)
    print(json.dumps(summary, indent=2) if args.json else "\n".join(summary_lines(summary)))
    return 0


def run_recover_bag(args: argparse.Namespace) -> int:
    from ncd_ros.data.mcap_recovery import recover_mcap

    if not args.output.endswith(".mcap"):
        raise InputDataError(f"{args.output}: the recovered file is an MCAP file; name it *.mcap")
    check_output(args.output, args.force, inputs=(args.bag,))
    kept = recover_mcap(args.bag, args.output)
    topics = ", ".join(f"{topic} {count}" for topic, count in sorted(kept.topics.items()))
    print(f"{args.output}: {kept.messages} messages ({topics}), log time {kept.start_ns / 1e9:.3f} .. "
          f"{kept.end_ns / 1e9:.3f} s; the source ({kept.source_bytes} bytes) was {kept.ended}"
          + (f"; {kept.damaged} damaged records or chunks skipped" if kept.damaged else ""))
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
    recover = subparsers.add_parser(
        "recover-bag", help="the whole messages of an MCAP bag cut short (recorder stopped, power lost) -> .mcap",
        description="Copy every whole message of an MCAP file whose recorder stopped before the footer (no summary, "
                    "maybe a last record cut short; rosbags and so every other command refuse it) to a new MCAP "
                    "file with a summary and index, schemas and channels as recorded. A chunk cut short keeps the "
                    "records it holds whole. A complete file is copied message by message.")
    recover.add_argument("bag", metavar="BAG", help="the .mcap file, or a bag folder holding one")
    recover.add_argument("-o", "--output", required=True, metavar="FILE", help="MCAP file to write (.mcap)")
    add_force(recover)
    recover.set_defaults(run=run_recover_bag)
