"""What an input path may name: a FIFO blocks ``open`` (or a read) until a writer comes and a device never ends,
so every reader refuses them by name before it opens anything."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import BAG_FILE_SUFFIXES


def special_kind(mode: int) -> str | None:
    """"a FIFO" or "a device or socket" for such a file mode; None for a regular file or a directory."""
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    return "a FIFO" if stat.S_ISFIFO(mode) else "a device or socket"


def check_input_path(path: str | os.PathLike, what: str) -> None:
    """InputDataError for a path that names a FIFO, a device or a socket (``what``: what it should be)."""
    try:
        kind = special_kind(os.stat(path).st_mode)
    except OSError:
        return  # missing or unreadable: the reader's own error says so
    if kind is not None:
        raise InputDataError(f"{Path(path)}: {kind}, not {what}")


def holds_storage(folder: Path) -> bool:
    """Whether ``folder`` holds a bag storage file (an unreadable folder: no)."""
    try:
        return any(file.suffix in BAG_FILE_SUFFIXES for file in folder.iterdir())
    except OSError:
        return False


def enclosing_bag(path: str | os.PathLike) -> Path | None:
    """The bag folder that ``path`` would be written inside (its folder or any folder above it, holding
    metadata.yaml and a storage file), or None. An output there is refused: the bag's metadata would no longer
    describe its files, or a new one would replace them."""
    for folder in Path(os.path.abspath(path)).parents:
        if (folder / "metadata.yaml").is_file() and holds_storage(folder):
            return folder
    return None
