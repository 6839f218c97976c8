"""The one file format of every model the package writes (gait and SLIP): read with bounded cost, no pickle.

A model file is a zip (``.npz``) of ``.npy`` members: ``header``, a UTF-8 JSON object stored as bytes (format
name, format version, and the kind's own fields), ``checksum``, the SHA-256 of header and arrays, and plain
numeric arrays. :func:`read_model_file` is the one loader discipline both kinds share: it refuses anything
that is not a regular file (a FIFO would block ``open``), reads at most :data:`MAX_FILE_BYTES`, checks every
member's name, declared type and size from its ``.npy`` header before reading its data, parses the header with
its size bounded, names the kind of a file of another kind and the commands that read it, then checks version
and checksum. A checksum proves a file intact, not sensible: each kind then checks its fields' types, ranges
and array shapes in closed form (the helpers below) before it builds anything from them.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import stat
import tokenize
import zipfile
import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.data.paths import special_kind
from ncd_ros.errors import ModelFileError, brief

MAX_FILE_BYTES = 16 * 2**20  # a model is a few kB: a file near this is not one (or is a zip bomb)
MAX_MEMBERS = 256
# What np.savez / np.savez_compressed write, and the only methods zipfile stops at a member's declared size: one
# bzip2 block of a kilobyte unpacks to gigabytes in a single call, whatever the directory says.
READABLE_COMPRESSION = (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED)
MAX_HEADER_BYTES = 2**20
MAX_HEADER_DEPTH = 16  # a model's header nests 4 levels (a channel's record in a list in the header)
# A trained model's numbers are of a few units (weights and biases on standardised features, operators, means and
# scales in radians or metres, per second): far beyond that, finite values overflow a lift, and the scores turn
# inf or NaN or one mode's swamps the rest, whatever the state.
MAX_MAGNITUDE = 1e6
SCALE_RANGE = (1e-6, 1e6)
NUMERIC_KINDS = "biuf"  # bool, int, unsigned, float: everything else (text, structured, object) is refused


@dataclass(frozen=True)
class ModelKind:
    """A kind of model file: its format name and version, what it is called, who writes and who reads it."""

    format: str
    version: int
    title: str
    writer: str
    readers: str


# Gait model version 2: transitions carry period_s (offsets that follow the stride); version 3: the joint-offset
# tracker's reference angles and time constant; version 4: voter channels (events decided by a majority).
GAIT_MODEL = ModelKind("ncd_ros.gait_model", 4, "gait model", "`ncd train`",
                       "`ncd evaluate`, `ncd info` and gait_phase_node")
SLIP_MODEL = ModelKind("ncd_ros.slip_model", 2, "SLIP model", "`ncd slip train`",
                       "`ncd slip control`, `ncd slip evaluate` and slip_mpc_node")
KINDS = {kind.format: kind for kind in (GAIT_MODEL, SLIP_MODEL)}


def checksum(header: bytes, arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of the header bytes and every array (by name, as float64)."""
    digest = hashlib.sha256(header)
    for name in sorted(arrays):
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(arrays[name], dtype=np.float64).tobytes())
    return digest.hexdigest()


def header_bytes(kind: ModelKind, fields: dict[str, Any]) -> bytes:
    """The header of a file of ``kind``: its format and version plus ``fields``, as sorted JSON."""
    return json.dumps({"format": kind.format, "format_version": kind.version, **fields}, sort_keys=True).encode()


def write_model_file(path: str | os.PathLike, kind: ModelKind, fields: dict[str, Any],
                     arrays: dict[str, np.ndarray]) -> None:
    """Write atomically (temporary file beside the target, then rename): never a half-written model."""
    header = header_bytes(kind, fields)
    with atomic_output(path) as tmp, tmp.open("wb") as stream:
        members: dict[str, Any] = {"header": np.frombuffer(header, dtype=np.uint8),
                                   "checksum": np.frombuffer(checksum(header, arrays).encode(), dtype=np.uint8),
                                   **arrays}
        np.savez(stream, **members)


def read_model_file(path: str | os.PathLike, kind: ModelKind) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Header and arrays of a file of ``kind``, with the file's integrity checked; ModelFileError otherwise.

    FileNotFoundError passes through (the caller says "no such file" its own way).
    """
    path = Path(path)
    members = _read_members(path, _read_bounded(path))
    raw, header = _parse_header(path, members.pop("header", None))
    found = header.get("format")
    if found != kind.format:
        other = KINDS.get(found) if isinstance(found, str) else None
        if other is not None:
            raise ModelFileError(f"{path}: this is a {other.title} file, read by {other.readers}; "
                                 f"give a {kind.title} file here (from {kind.writer})")
        raise ModelFileError(f"{path}: not an ncd_ros {kind.title} file (format {found!r}); "
                             f"give a file written by {kind.writer}")
    version = header.get("format_version")
    if version != kind.version:
        newer = isinstance(version, int) and not isinstance(version, bool) and version > kind.version
        raise ModelFileError(f"{path}: {kind.title} format version {version!r} but this ncd_ros reads version "
                             f"{kind.version}; " + ("upgrade ncd_ros to read it, or re-train the model with "
                                                    f"{kind.writer}" if newer
                                                    else f"re-train the model with {kind.writer}"))
    stored = members.pop("checksum", None)
    if (stored is None or stored.dtype != np.uint8 or stored.ndim != 1
            or checksum(raw, members) != stored.tobytes().decode("ascii", "replace")):
        raise ModelFileError(f"{path}: checksum mismatch, the file is corrupted; re-train or copy it again")
    return header, members


def _read_bounded(path: Path) -> bytes:
    """The file's bytes, if it is a regular file of at most MAX_FILE_BYTES (never blocking on a FIFO)."""
    try:
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise
    except OSError as error:
        raise ModelFileError(f"{path}: cannot be opened ({error.strerror})") from None
    mode = os.fstat(descriptor).st_mode
    if not stat.S_ISREG(mode):
        os.close(descriptor)
        raise ModelFileError(f"{path}: {special_kind(mode) or 'a directory'}, not a model file")
    with os.fdopen(descriptor, "rb") as stream:
        try:
            data = stream.read(MAX_FILE_BYTES + 1)
        except OSError as error:
            raise ModelFileError(f"{path}: cannot be read ({error.strerror})") from None
    if len(data) > MAX_FILE_BYTES:
        raise ModelFileError(f"{path}: more than {MAX_FILE_BYTES} bytes, not an ncd_ros model file")
    return data


def _read_members(path: Path, data: bytes) -> dict[str, np.ndarray]:
    """Every ``.npy`` member, each checked (name, declared type and size) before its data is read."""
    if data.startswith(b"\x93NUMPY"):
        raise ModelFileError(f"{path}: not an ncd_ros model file (a bare array, not an .npz archive)")
    declared = _declared_members(data)
    if declared is not None and declared > MAX_MEMBERS:
        count = "a zip64 archive (65,535 members or more)" if declared == 0xFFFF else f"{declared} archive members"
        raise ModelFileError(f"{path}: {count}, not an ncd_ros model file")
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            infos = archive.infolist()
            if len(infos) > MAX_MEMBERS:
                raise ModelFileError(f"{path}: {len(infos)} archive members, not an ncd_ros model file")
            unpacked = sum(info.file_size for info in infos)
            if unpacked > MAX_FILE_BYTES:
                raise ModelFileError(f"{path}: the archive unpacks to {unpacked} bytes, not an ncd_ros model file")
            members = {}
            for info in infos:
                if not info.filename.endswith(".npy") or info.is_dir():
                    raise ModelFileError(f"{path}: archive member {info.filename!r} is not an .npy array, "
                                         "not an ncd_ros model file")
                if info.compress_type not in READABLE_COMPRESSION:
                    method = {zipfile.ZIP_BZIP2: "bzip2", zipfile.ZIP_LZMA: "lzma"}.get(
                        info.compress_type, f"method {info.compress_type}")
                    raise ModelFileError(f"{path}: archive member {info.filename!r} is compressed with {method} "
                                         "(not stored or deflate), not an ncd_ros model file")
                with archive.open(info) as stream:
                    members[info.filename.removesuffix(".npy")] = _read_array(path, info.filename, stream)
    except ModelFileError:
        raise
    # RuntimeError: zipfile's "encrypted"; a damaged member: zlib.error (deflate); a damaged .npy header:
    # SyntaxError, or tokenize.TokenError from numpy's second parse (of headers Python 2 wrote)
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError, RuntimeError, OverflowError,
            SyntaxError, tokenize.TokenError) as error:
        raise ModelFileError(f"{path}: not a readable ncd_ros model file ({error}): another kind of file, or a "
                             "truncated one; give a model file, or re-train or copy it again") from None
    return members


def _declared_members(data: bytes) -> int | None:
    """The member count the zip's end record declares (read before zipfile parses the whole directory, which
    for a 10 MB file of empty members takes seconds); 0xFFFF (zip64, which no model needs) counts as too many,
    None when there is no end record (zipfile then says the file is not a zip)."""
    end = data.rfind(b"PK\x05\x06", max(0, len(data) - 65_557))
    if end < 0 or end + 12 > len(data):
        return None
    return int.from_bytes(data[end + 10:end + 12], "little") or None


def _read_array(path: Path, name: str, stream: Any) -> np.ndarray:
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
    else:
        raise ModelFileError(f"{path}: member {name!r}: .npy format version {version}, not a model file")
    if dtype.kind not in NUMERIC_KINDS and not (name == "header.npy" and dtype.kind == "U" and shape == ()):
        raise ModelFileError(f"{path}: member {name!r} holds {dtype.str} data, not plain numbers: not an "
                             "ncd_ros model file")
    size = math.prod(shape) * dtype.itemsize
    if size > MAX_FILE_BYTES:
        raise ModelFileError(f"{path}: member {name!r} declares {size} bytes, not an ncd_ros model file")
    data = stream.read(size + 1)
    if len(data) != size:
        raise ModelFileError(f"{path}: member {name!r} holds {len(data)} bytes for its declared {size}: the file "
                             "is damaged; re-train or copy it again")
    return np.frombuffer(data, dtype=dtype).reshape(shape, order="F" if fortran else "C")


def _parse_header(path: Path, member: np.ndarray | None) -> tuple[bytes, dict[str, Any]]:
    """The header as stored (the checksum covers these bytes) and the JSON object it holds."""
    if member is None:
        raise ModelFileError(f"{path}: not an ncd_ros model file (no header)")
    if member.dtype.kind == "U":  # format 1 of the SLIP model stored its header as text
        raw = str(member).encode()
    elif member.dtype == np.uint8 and member.ndim == 1:
        raw = member.tobytes()
    else:
        raise ModelFileError(f"{path}: not an ncd_ros model file (its header is not stored as bytes)")
    if len(raw) > MAX_HEADER_BYTES:
        raise ModelFileError(f"{path}: a {len(raw)}-byte header, not an ncd_ros model file")
    try:
        header = json.loads(raw)
    except (UnicodeDecodeError, ValueError, RecursionError) as error:  # RecursionError: deeply nested JSON
        reason = "nested too deeply" if isinstance(error, RecursionError) else "not JSON"
        raise ModelFileError(f"{path}: not an ncd_ros model file (its header is {reason})") from None
    if not isinstance(header, dict):
        raise ModelFileError(f"{path}: not an ncd_ros model file (its header is not a JSON object)")
    if _nested_beyond(header, MAX_HEADER_DEPTH):
        raise ModelFileError(f"{path}: not an ncd_ros model file (its header is nested more than "
                             f"{MAX_HEADER_DEPTH} levels deep)")
    return raw, header


def _nested_beyond(value: Any, limit: int) -> bool:
    """Whether JSON ``value`` nests more than ``limit`` levels, found without recursion (what would read a
    value nested a thousand deep by recursion, ``json.dumps`` among them, runs out of stack)."""
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            if depth >= limit:
                return True
            stack.extend((child, depth + 1) for child in (item.values() if isinstance(item, dict) else item))
    return False


# --- closed-form checks each kind applies to its fields before building anything --------------------------
def is_int(value: Any, low: int, high: int) -> bool:
    """An integer (not a bool) in [low, high]."""
    return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high


def is_number(value: Any, low: float, high: float) -> bool:
    """A finite number (not a bool) in [low, high]."""
    return (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            and low <= value <= high)


def is_text(value: Any, max_length: int, allow_empty: bool = False) -> TypeGuard[str]:
    """A name a model file may hold: a string, printable (no control character reaches a terminal or a topic)."""
    return (isinstance(value, str) and (allow_empty or value != "") and len(value) <= max_length
            and value.isprintable())


def array_problems(arrays: dict[str, np.ndarray], shapes: dict[str, tuple[int, ...]]) -> list[str]:
    """What is wrong with the named float arrays: missing, another shape, not finite floats, beyond MAX_MAGNITUDE."""
    problems = []
    for name, shape in shapes.items():
        array = arrays.get(name)
        if array is None:
            problems.append(f"array {name} missing")
        elif array.shape != shape:
            problems.append(f"array {name} has shape {array.shape}, expected {shape}")
        elif array.dtype.kind != "f" or not np.isfinite(array).all():
            problems.append(f"array {name} must hold finite floats")
        elif np.abs(array).max(initial=0.0) > MAX_MAGNITUDE:
            problems.append(f"array {name} must lie in [-{MAX_MAGNITUDE:g}, {MAX_MAGNITUDE:g}]")
    return problems


def unexpected_members(arrays: dict[str, np.ndarray], expected: Iterable[str]) -> list[str]:
    """Arrays the header does not account for: a file of this writer holds none, so one that does was made
    otherwise and is not what its header describes."""
    extra = sorted(set(arrays) - set(expected))
    return [f"arrays {brief(extra, 120)} that no field of the header uses"] if extra else []


def scale_problems(name: str, arrays: dict[str, np.ndarray]) -> list[str]:
    """A standardisation scale divides the state: zero or tiny, and the lift overflows."""
    low, high = SCALE_RANGE
    scale = arrays[name]
    return [] if np.all((scale >= low) & (scale <= high)) else [f"array {name} must lie in [{low:g}, {high:g}]"]
