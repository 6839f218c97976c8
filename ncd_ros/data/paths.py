"""What an input path may name: a FIFO blocks ``open`` (or a read) until a writer comes and a device never ends,
so every reader refuses them by name before it opens anything."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from ncd_ros.errors import InputDataError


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
