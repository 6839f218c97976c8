"""Argument types shared by the subcommands: a bad number is an argument error (one line, exit 2) at parse time."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ncd_ros.errors import InputDataError


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def positive(text: str) -> float:
    """A finite number > 0 (durations, rates, tolerances)."""
    value = _number(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, not {text}")
    return value


def positive_or_inf(text: str) -> float:
    """A number > 0, ``inf`` allowed (``ncd replay --rate inf``: as fast as possible)."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (or inf), not {text}")
    return value


def non_negative(text: str) -> float:
    """A finite number >= 0 (0 switches the thing off)."""
    value = _number(text)
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, not {text}")
    return value


def add_force(parser: argparse.ArgumentParser) -> None:
    """``--force``: every command that writes files refuses to overwrite one unless given it."""
    parser.add_argument("--force", action="store_true", help="overwrite output files that already exist")


def check_output(path: str | Path | None, force: bool) -> None:
    """Refuse an output file that exists (without ``--force``) or whose folder does not, before any work."""
    if path is None:
        return
    path = Path(path)
    if not path.parent.is_dir():
        raise InputDataError(f"{path}: folder {path.parent} does not exist")
    if path.exists() and not force:
        raise InputDataError(f"{path}: already exists; pass --force to overwrite it")
