"""Typed errors for input the user can fix (the CLI prints them as one line and exits with status 2), and the
helpers that keep a message one bounded line whatever it quotes."""

from __future__ import annotations

import reprlib
from collections.abc import Sequence


class NcdError(Exception):
    """Base of every error caused by a file, a recording, an argument or a model the user supplied."""


class InputDataError(NcdError, ValueError):
    """A recording (CSV or bag) is malformed or does not hold what was asked for."""


class ModelFileError(NcdError):
    """A model file is unreadable, corrupted, of another format version or does not fit the data."""


def one_line(message: object) -> str:
    """A message as one line, its lines joined: a library's error inside ours (a YAML parser's, rclpy's name
    check drawing a caret under the name) may span several. An OSError reads ``FILE: problem``, the form of our
    own errors (not Python's ``[Errno 2] ...: 'FILE'``)."""
    if isinstance(message, OSError):
        where = f"{message.filename}: " if message.filename else ""
        message = f"{where}{message.strerror or message}"
    return " / ".join(line.strip() for line in str(message).splitlines() if line.strip())


_BRIEF = reprlib.Repr()
_BRIEF.maxlevel, _BRIEF.maxlist, _BRIEF.maxtuple, _BRIEF.maxdict, _BRIEF.maxstring, _BRIEF.maxother = 3, 8, 8, 8, 60, 60


def brief(value: object, length: int = 60) -> str:
    """``repr(value)`` cut to ``length`` characters, without spelling out the whole of it first: a YAML alias bomb
    of a few lines is a list of billions of items, whose full repr took gigabytes before the cut."""
    return _BRIEF.repr(value)[:length]


MAX_NAMES_SHOWN = 10


def names_shown(names: Sequence[object]) -> str:
    """Names for a log line or an error message, from a message or a request anyone may send: each as its
    :func:`brief` repr (a newline or an escape sequence shows as ``\\n`` or ``\\x1b``, so a name can neither
    forge a log line nor drive a terminal, and is cut to 60 characters), at most MAX_NAMES_SHOWN of them and how
    many more. Bounded work, too: a JointState may carry 200,000 names, or names of megabytes."""
    if not names:
        return "no names"
    shown = ", ".join(brief(name) for name in names[:MAX_NAMES_SHOWN])
    return shown + (f" and {len(names) - MAX_NAMES_SHOWN} more" if len(names) > MAX_NAMES_SHOWN else "")
