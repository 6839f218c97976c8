"""Data subcommands: ``import-csv``."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("import-csv", help="canonical walking CSV -> rosbag2 (MCAP or sqlite3)")
    parser.set_defaults(run=lambda args: print("not available yet") or 2)
