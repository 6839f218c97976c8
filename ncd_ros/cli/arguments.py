"""Argument types shared by the subcommands: a bad number is an argument error (one line, exit 2) at parse time."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence
from pathlib import Path

from ncd_ros.data.atomic import check_stageable
from ncd_ros.data.paths import enclosing_bag, holds_storage, special_kind
from ncd_ros.errors import InputDataError


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def finite(text: str) -> float:
    """A finite number (a set-point, a push): nan or inf would only surface deep in a computation."""
    value = _number(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, not {text}")
    return value


# The largest duration, time, rate or tolerance an argument takes: 30 years in seconds, far beyond any recording,
# yet a time in nanoseconds (ROS time, a bag's index) still fits an int64.
MAX_ARGUMENT = 1e9


def positive(text: str) -> float:
    """A number in (0, MAX_ARGUMENT] (durations, rates, tolerances)."""
    value = _number(text)
    if not 0 < value <= MAX_ARGUMENT:
        raise argparse.ArgumentTypeError(f"must be a number > 0 and at most {MAX_ARGUMENT:g}, not {text}")
    return value


def positive_or_inf(text: str) -> float:
    """A number > 0, ``inf`` allowed (``ncd replay --rate inf``: as fast as possible)."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (or inf), not {text}")
    return value


def non_negative(text: str) -> float:
    """A number in [0, MAX_ARGUMENT] (0 switches the thing off)."""
    value = _number(text)
    if not 0 <= value <= MAX_ARGUMENT:
        raise argparse.ArgumentTypeError(f"must be a number >= 0 and at most {MAX_ARGUMENT:g}, not {text}")
    return value


def add_force(parser: argparse.ArgumentParser) -> None:
    """``--force``: every command that writes files refuses to overwrite one unless given it."""
    parser.add_argument("--force", action="store_true", help="overwrite output files that already exist")


def check_output(path: str | Path | None, force: bool, inputs: Sequence[str | Path | None] = ()) -> None:
    """Refuse, before any work, an output file that exists (without ``--force``), that is a folder, a link or no
    regular file, whose folder does not exist or cannot be written, that is one of the command's ``inputs`` or
    inside one (a bag folder's metadata or data file, or the file a link in the folder names: with ``--force`` it
    would be written over while, or after, it is read), or that is inside any other bag folder
    (``data.paths.enclosing_bag``)."""
    if path is None:
        return
    if os.path.basename(path) in ("", ".", ".."):  # "x.png/" or "x.png/.": Path() would make it the file x.png
        raise InputDataError(f"{path}: names a folder (it ends in /, /. or /..); give the output a file name")
    path = Path(path)
    if not path.parent.is_dir():
        raise InputDataError(f"{path}: folder {path.parent} does not exist")
    check_stageable(path)
    if not os.access(path.parent, os.W_OK):
        raise InputDataError(f"{path}: folder {path.parent} is not writable")
    # what the path names and the entry a write replaces (a symlink itself, not its target)
    targets = (path.resolve(), path.parent.resolve() / path.name)
    for source in (Path(source) for source in inputs if source is not None):
        if source.resolve() in targets:
            raise InputDataError(f"{path}: is also an input of this command; write the output to another file")
        bag = _bag_folder(source)
        if bag is not None:
            folder, entries = bag.resolve(), _entries(bag)
            if any(t.is_relative_to(folder) or t in entries for t in targets):
                raise InputDataError(f"{path}: is inside the input bag {bag}; write the output outside it")
    if (bag := enclosing_bag(path)) is not None:
        raise InputDataError(f"{path}: is inside the bag folder {bag}; write the output outside it")
    if path.is_dir():
        raise InputDataError(f"{path}: is a folder; give the output a file name")
    # the write renames a new file over the path: a link, device or FIFO would be replaced, not written to
    kind = None if path.is_symlink() or not path.exists() else special_kind(path.stat().st_mode)
    if path.is_symlink() or kind:
        what = f"not a regular file ({kind})" if kind else "a symbolic link"
        raise InputDataError(f"{path}: is {what}, which the output would replace; give a regular file's path")
    if path.exists() and not force:
        raise InputDataError(f"{path}: already exists; pass --force to overwrite it")


def _bag_folder(source: Path) -> Path | None:
    """The bag folder an input is or is in: the folder itself, or the folder of a storage file given alone. A
    folder given as input is a bag too when it holds a storage file without metadata (a recorder that crashed
    leaves one, and ``ncd recover-bag`` reads it)."""
    if source.is_dir() and holds_storage(source):
        return source
    for folder in (source, source.parent) if source.is_file() else (source,):
        if (folder / "metadata.yaml").is_file():
            return folder
    return None


def _entries(bag: Path) -> set[Path]:
    """What the bag folder's entries resolve to: a storage file may be a link to one kept elsewhere."""
    try:
        return {entry.resolve() for entry in bag.iterdir()}
    except OSError:
        return set()


def check_figure(path: str | Path | None) -> None:
    """Refuse a figure name matplotlib cannot write (by its extension; none: PNG) before any work, not after it."""
    if path is None or not Path(path).suffix:
        return
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    if Path(path).suffix.lower().lstrip(".") not in formats:
        raise InputDataError(f"{path}: a figure's name must end in one of "
                             f"{', '.join('.' + name for name in sorted(formats))}")


def check_outputs(force: bool, outputs: Sequence[str | Path | None], inputs: Sequence[str | Path | None]) -> None:
    """:func:`check_output` for each of several outputs, which must be distinct files too."""
    given = [path for path in outputs if path is not None]
    for index, path in enumerate(given):
        check_output(path, force, inputs)
        if any(Path(path).resolve() == Path(other).resolve() for other in given[:index]):
            raise InputDataError(f"{path}: given for two outputs; each needs its own file")
