"""Atomic output: build beside the target, then rename, so an interrupted write leaves nothing half-done.

The temporary name is chosen before anything is created and the creation happens inside the clean-up's
``try``: a signal (Ctrl-C, SIGTERM) that lands right after the file or folder appears still removes it.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

from ncd_ros.errors import InputDataError

_TOKEN_BYTES = 8
_FILE_SUFFIX, _FOLDER_SUFFIX = ".tmp", ".partial"  # of a staged file (atomic_output), of a staged bag
# what a hidden staging name adds to its target's: a leading and a separating dot, the token, the longer suffix
_STAGING_OVERHEAD = 2 + 2 * _TOKEN_BYTES + max(len(_FILE_SUFFIX), len(_FOLDER_SUFFIX))


def _sibling(target: Path, suffix: str) -> Path:
    """A fresh hidden name beside ``target``, not yet created."""
    return target.parent / f".{target.name}.{secrets.token_hex(_TOKEN_BYTES)}{suffix}"


def check_stageable(target: str | os.PathLike) -> None:
    """InputDataError, before any work, for a name too long to stage beside: the hidden temporary adds
    ``.``, a token and a suffix to it, and the folder's name limit (255 bytes on most file systems) would refuse
    that only after the work was done."""
    target = Path(target)
    try:
        limit = os.pathconf(target.parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    if len(os.fsencode(target.name)) + _STAGING_OVERHEAD > limit:
        raise InputDataError(f"{target}: the name is too long to write safely (at most "
                             f"{limit - _STAGING_OVERHEAD} bytes here)")


def _for_target(error: OSError, target: Path) -> OSError:
    """The error of creating or renaming the hidden temporary, told of the path the user gave (its folder is the
    same)."""
    return type(error)(error.errno, error.strerror, str(target))


@contextlib.contextmanager
def atomic_output(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success it replaces ``target``, on error it is removed.

    The file is created with mode 0666 less the umask, the permissions a plain ``open(target, "w")`` gives.
    """
    target = Path(target)
    tmp = _sibling(target, _FILE_SUFFIX)
    try:
        try:
            os.close(os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))
        except OSError as error:
            raise _for_target(error, target) from None
        yield tmp
        try:
            os.replace(tmp, target)
        except OSError as error:  # e.g. a folder of that name
            raise _for_target(error, target) from None
    except BaseException:
        with contextlib.suppress(OSError):  # a failed unlink must not replace the error that got us here
            tmp.unlink(missing_ok=True)
        raise


def write_text(target: str | os.PathLike, text: str) -> None:
    """``Path(target).write_text(text)``, atomically: a reader sees the old file or the whole new one."""
    with atomic_output(target) as tmp:
        tmp.write_text(text)


@contextlib.contextmanager
def staging_folder(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a hidden folder beside ``target`` to build a multi-file output in (a bag); always removed on exit,
    so the caller renames what it built out of it first."""
    staging = _sibling(Path(target), _FOLDER_SUFFIX)
    try:
        try:
            staging.mkdir()
        except OSError as error:
            raise _for_target(error, Path(target)) from None
        yield staging
    finally:
        shutil.rmtree(staging, ignore_errors=True)
