"""The canonical walking CSV (``../shared/data/README.md``), read with strict validation.

Columns: ``time`` (s, strictly increasing), the joint angles ``left_hip, left_knee, right_hip, right_knee``
(rad), optionally the joint velocities ``left_hip_vel, left_knee_vel, right_hip_vel, right_knee_vel``
(rad/s; all four or none), and optionally the pair ``left_grf, right_grf`` (vertical force, N) and/or the
pair ``left_contact, right_contact`` (0/1). Column order is free; other columns are ignored, so lab exports
with extra signals load unchanged. Every bad cell is reported as ``FILE: line L, column NAME: problem``.
"""

from __future__ import annotations

import csv
import math
import os
from array import array
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from ncd_ros.data.atomic import atomic_output
from ncd_ros.data.paths import check_input_path
from ncd_ros.data.recording import MAX_JOINT_VALUE, ContactTruth, JointSeries, Recording
from ncd_ros.data.truth import (
    FORCE_THRESHOLD_N,
    HYSTERESIS_N,
    MIN_DURATION_S,
    truth_from_contact,
    truth_from_force,
)
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import JOINT_NAMES, SIDES

TIME_COLUMN = "time"
MAX_LINE_CHARS = 2**20  # characters, the ending not counted: a lab export of some 40,000 full-precision columns;
# read unbounded, a 300 MB line of commas was held whole and then split into as many cells
VELOCITY_SUFFIX = "_vel"
FORCE_SUFFIX = "_grf"
CONTACT_SUFFIX = "_contact"


@dataclass(frozen=True, eq=False)
class WalkingTable:
    """Everything a walking CSV holds; ``force`` / ``contact`` map side -> samples aligned with the joints."""

    path: Path
    joints: JointSeries
    force: dict[str, np.ndarray] | None
    contact: dict[str, np.ndarray] | None

    def truth(self, force_threshold: float = FORCE_THRESHOLD_N, hysteresis: float = HYSTERESIS_N,
              min_duration: float = MIN_DURATION_S) -> ContactTruth | None:
        """Contact truth: from the force where the file has it (the paper's 50 N rule), else from contact."""
        stamps = self.joints.stamps
        if self.force is not None:
            return truth_from_force({side: (stamps, values) for side, values in self.force.items()},
                                    force_threshold, hysteresis, min_duration)
        if self.contact is not None:
            return truth_from_contact({side: (stamps, values) for side, values in self.contact.items()},
                                      min_duration)
        return None

    def recording(self, **truth_options: float) -> Recording:
        """The joints and the :meth:`truth` (``truth_options`` are its keyword arguments)."""
        return Recording(self.joints, self.truth(**truth_options), str(self.path))


def _optional_group(path: Path, header: list[str], names: tuple[str, ...],
                    what: str) -> tuple[str, ...] | None:
    present = [name for name in names if name in header]
    if not present:
        return None
    if len(present) != len(names):
        missing = ", ".join(name for name in names if name not in header)
        raise InputDataError(f"{path}: line 1: {what} columns must come all together; missing {missing}")
    return names


def _columns(path: Path, header: list[str]) -> dict[str, tuple[str, ...] | None]:
    duplicated = sorted(name for name, count in Counter(header).items() if count > 1)
    if duplicated:
        more = f" and {len(duplicated) - 10} more" if len(duplicated) > 10 else ""
        raise InputDataError(f"{path}: line 1: duplicated column {', '.join(duplicated[:10])}{more}")
    required = (TIME_COLUMN, *JOINT_NAMES)
    missing = [name for name in required if name not in header]
    if missing:
        # a spreadsheet's export in a locale that separates with ';' (or a tab-separated file) is one column here
        separator = next((name for mark, name in ((";", "semicolons"), ("\t", "tabs"))
                          if len(header) == 1 and mark in header[0]), None)
        fix = f"; the columns are separated by {separator}: export with commas" if separator else ""
        raise InputDataError(f"{path}: line 1: missing column {', '.join(missing)} "
                             f"(required: {', '.join(required)}; found: {', '.join(header) or 'nothing'}){fix}")
    return {
        "velocity": _optional_group(path, header, tuple(j + VELOCITY_SUFFIX for j in JOINT_NAMES),
                                    "velocity"),
        "force": _optional_group(path, header, tuple(s + FORCE_SUFFIX for s in SIDES), "force"),
        "contact": _optional_group(path, header, tuple(s + CONTACT_SUFFIX for s in SIDES), "contact"),
    }


def _parse_rows(path: Path, rows_after_header: Iterable[list[str]], header: list[str],
                wanted: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Line numbers and the ``wanted`` columns as floats; each cell must be a finite number."""
    indices = [header.index(name) for name in wanted]
    joint_columns = {*JOINT_NAMES, *(joint + VELOCITY_SUFFIX for joint in JOINT_NAMES)}
    lines, cells = array("q"), array("d")  # compact: a million rows cost 8 bytes a value, not a Python float each
    for line, row in enumerate(rows_after_header, start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise InputDataError(f"{path}: line {line}: {len(row)} cells, the header has {len(header)}")
        lines.append(line)
        for name, index in zip(wanted, indices, strict=True):
            cell = row[index].strip()
            try:
                if "_" in cell:  # float() reads "0_5" as 5.0: a digit separator, never a CSV number
                    raise ValueError(cell)
                value = float(cell)
            except ValueError:
                problem = "empty cell" if not cell else f"not a number: {cell!r}"
                raise InputDataError(f"{path}: line {line}, column {name}: {problem}") from None
            if not math.isfinite(value):
                raise InputDataError(f"{path}: line {line}, column {name}: {cell} is not a finite number")
            if name != TIME_COLUMN and name in joint_columns and abs(value) > MAX_JOINT_VALUE:
                raise InputDataError(f"{path}: line {line}, column {name}: {cell} is beyond +-{MAX_JOINT_VALUE:g}, "
                                     "not a joint measurement")
            cells.append(value)
    if not lines:
        raise InputDataError(f"{path}: no data rows after the header")
    return np.frombuffer(lines, dtype=np.int64), np.frombuffer(cells, dtype=np.float64).reshape(len(lines), -1)


def _bounded_lines(path: Path, handle: TextIO) -> Iterator[str]:
    """The file's lines, each read no further than MAX_LINE_CHARS characters and its ending (a longer one is
    refused there)."""
    number = 0
    while line := handle.readline(MAX_LINE_CHARS + 2):  # room for a CRLF ending
        number += 1
        if len(line.rstrip("\r\n")) > MAX_LINE_CHARS:
            raise InputDataError(f"{path}: line {number} is longer than {MAX_LINE_CHARS} characters; not a row of "
                                 "a walking CSV")
        yield line


def read_walking_table(path: str | os.PathLike[str]) -> WalkingTable:
    """Parse and validate a canonical walking CSV; raise InputDataError naming file, line and column."""
    path = Path(path)
    check_input_path(path, "a CSV file")
    ended = 0  # the line the last whole row ended on: a csv.Error is in the row after it
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:  # a BOM (spreadsheet export) is no column name
            reader = csv.reader(_bounded_lines(path, handle))

            def rows() -> Iterator[list[str]]:
                nonlocal ended
                for row in reader:
                    ended = reader.line_num
                    yield row
            records = rows()
            header = [name.strip() for name in next(records, [])]
            groups = _columns(path, header)
            wanted = [TIME_COLUMN, *JOINT_NAMES]
            for group in groups.values():
                wanted.extend(group or ())
            lines, table = _parse_rows(path, records, header, wanted)
    except UnicodeDecodeError as error:
        raise InputDataError(f"{path}: not a readable CSV text file ({error})") from None
    except csv.Error as error:
        # a quote that does not close reads the rest of the file as one cell, up to the field limit
        cause = ": a cell that long, or a quote that does not close" if "field limit" in str(error) else ""
        raise InputDataError(f"{path}: line {ended + 1}: not readable as CSV ({error}{cause})") from None
    column = {name: table[:, index] for index, name in enumerate(wanted)}

    time = column[TIME_COLUMN]
    # as a bag stamps them (vocabulary.seconds_to_ns): times within a nanosecond are one stamp there and at the node;
    # times too large for nanoseconds (inf, their differences NaN) are left to the unit check, which names them
    with np.errstate(over="ignore", invalid="ignore"):
        backward = np.flatnonzero(np.diff(np.round(time * 1e9)) <= 0)
    if backward.size:
        row = backward[0] + 1
        raise InputDataError(f"{path}: line {lines[row]}, column {TIME_COLUMN}: {time[row]:.10g} does not "
                             f"increase (previous line {lines[row - 1]}: {time[row - 1]:.10g})"
                             + (" by the nanosecond a stamp resolves" if time[row] > time[row - 1] else ""))
    contact = None
    if groups["contact"]:
        for name in groups["contact"]:
            bad = np.flatnonzero((column[name] != 0) & (column[name] != 1))
            if bad.size:
                raise InputDataError(f"{path}: line {lines[bad[0]]}, column {name}: "
                                     f"{column[name][bad[0]]:g} is not 0 or 1")
        contact = {side: column[side + CONTACT_SUFFIX] == 1 for side in SIDES}

    velocities = (np.column_stack([column[name] for name in groups["velocity"]])
                  if groups["velocity"] else None)
    positions = np.column_stack([column[name] for name in JOINT_NAMES])
    joints = JointSeries(time, JOINT_NAMES, positions, velocities)
    force = {side: column[side + FORCE_SUFFIX] for side in SIDES} if groups["force"] else None
    return WalkingTable(path, joints, force, contact)


def read_walking_csv(path: str | Path, **truth_options: float) -> Recording:
    """A canonical walking CSV as a :class:`Recording` (contact truth from force, else contact, else none);
    ``truth_options``: ``force_threshold``, ``hysteresis``, ``min_duration`` of :meth:`WalkingTable.truth`.
    """
    return read_walking_table(path).recording(**truth_options)


def write_walking_csv(table: WalkingTable, path: str | os.PathLike) -> None:
    """Write the canonical CSV atomically (temporary file beside the target, then rename)."""
    joints = table.joints
    header = [TIME_COLUMN, *joints.joint_names]
    columns = [joints.stamps, *joints.positions.T]
    if joints.velocities is not None:
        header += [f"{name}_vel" for name in joints.joint_names]
        columns += list(joints.velocities.T)
    for signals, suffix in ((table.force, FORCE_SUFFIX), (table.contact, CONTACT_SUFFIX)):
        if signals is not None:
            header += [side + suffix for side in signals]
            columns += [np.asarray(values, dtype=float) for values in signals.values()]
    with atomic_output(path) as tmp, tmp.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        writer.writerows(np.column_stack(columns).tolist())
