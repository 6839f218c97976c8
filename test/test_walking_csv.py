"""The canonical walking CSV reader: what it accepts, and a one-line error naming line and column otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from ncd_ros.data.walking_csv import MAX_LINE_CHARS, read_walking_csv, read_walking_table
from ncd_ros.errors import InputDataError
from ncd_ros.vocabulary import JOINT_NAMES

HEADER = ["time", *JOINT_NAMES, "left_grf", "right_grf"]


def write_csv(path, header=HEADER, rows=None):
    if rows is None:
        rows = [[f"{0.01 * i:.2f}", "0.1", "0.2", "0.3", "0.4", "600" if i < 3 else "0", "0"] for i in range(6)]
    path.write_text("\n".join(",".join(map(str, row)) for row in [header, *rows]) + "\n")
    return path


def error_of(path) -> str:
    with pytest.raises(InputDataError) as caught:
        read_walking_table(path)
    message = str(caught.value)
    assert "\n" not in message and str(path) in message
    return message


def test_dev_recording_loads_with_force_truth(walking_dir):
    recording = read_walking_csv(walking_dir / "moore2015_s15_pre.csv")
    joints = recording.joints
    assert joints.joint_names == JOINT_NAMES
    assert joints.positions.shape == (len(joints), 4) and len(joints) > 1000
    assert np.all(np.diff(joints.stamps) > 0)
    assert joints.velocities is None
    assert set(recording.truth.events) == {"left_heel_strike", "left_toe_off", "right_heel_strike", "right_toe_off"}


def test_column_order_is_free_extra_columns_are_ignored_and_velocities_are_read(tmp_path):
    header = ["right_knee_vel", "pelvis_tilt", *reversed(JOINT_NAMES), "time", "left_hip_vel", "left_knee_vel",
              "right_hip_vel", "left_contact", "right_contact"]
    rows = [[4 + i, 9, 0.4, 0.3, 0.2, 0.1, i * 0.01, 1 + i, 2 + i, 3 + i, 1, int(i > 1)] for i in range(4)]
    table = read_walking_table(write_csv(tmp_path / "w.csv", header, rows))
    np.testing.assert_array_equal(table.joints.positions[0], [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(table.joints.velocities[2], [3, 4, 5, 6])
    assert table.force is None
    np.testing.assert_array_equal(table.contact["right"], [False, False, True, True])
    np.testing.assert_array_equal(table.recording().truth.events["right_heel_strike"], [0.02])


def test_a_file_without_foot_signals_has_no_truth(tmp_path):
    rows = [[i * 0.01, 0.1, 0.2, 0.3, 0.4] for i in range(3)]
    assert read_walking_csv(write_csv(tmp_path / "w.csv", HEADER[:5], rows)).truth is None


def test_missing_column(tmp_path):
    message = error_of(write_csv(tmp_path / "w.csv", ["time", "left_hip", "left_knee", "right_hip"],
                                 [[0, 1, 2, 3]]))
    assert "line 1" in message and "right_knee" in message


def test_half_a_force_pair(tmp_path):
    rows = [[0, 1, 2, 3, 4, 5]]
    message = error_of(write_csv(tmp_path / "w.csv", HEADER[:6], rows))
    assert "line 1" in message and "right_grf" in message


@pytest.mark.parametrize(("cell", "problem"), [("nan", "not a finite number"), ("inf", "not a finite number"),
                                               ("abc", "not a number"), ("", "empty cell"),
                                               ("0_5", "not a number")])  # float() reads it as 5.0
def test_bad_cell_is_named_by_line_and_column(tmp_path, cell, problem):
    path = write_csv(tmp_path / "w.csv")
    lines = path.read_text().splitlines()
    cells = lines[4].split(",")
    cells[HEADER.index("right_hip")] = cell
    lines[4] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    message = error_of(path)
    assert "line 5" in message and "column right_hip" in message and problem in message


@pytest.mark.parametrize("repeated_time", ["0.02", "0.01"])
def test_non_increasing_time(tmp_path, repeated_time):
    path = write_csv(tmp_path / "w.csv")
    lines = path.read_text().splitlines()
    lines[4] = repeated_time + lines[4][4:]  # line 5 held time 0.03
    path.write_text("\n".join(lines) + "\n")
    message = error_of(path)
    assert "line 5" in message and "column time" in message and "line 4" in message


def test_times_closer_than_a_nanosecond_are_refused_as_one_stamp(tmp_path):
    """`import-csv` wrote such a file as a bag that every reader then refused (two samples stamped alike)."""
    path = write_csv(tmp_path / "w.csv")
    lines = path.read_text().splitlines()
    lines[4] = "0.0200000000001" + lines[4][4:]  # 0.1 ns after line 4's 0.02
    path.write_text("\n".join(lines) + "\n")
    assert "line 5, column time: 0.02 does not increase (previous line 4: 0.02) by the nanosecond a stamp resolves" \
        in error_of(path)


def test_contact_must_be_zero_or_one(tmp_path):
    header = [*HEADER[:5], "left_contact", "right_contact"]
    rows = [[0, 1, 2, 3, 4, 1, 0], [0.01, 1, 2, 3, 4, 2, 0]]
    message = error_of(write_csv(tmp_path / "w.csv", header, rows))
    assert "line 3" in message and "column left_contact" in message


def test_ragged_row_and_empty_file(tmp_path):
    assert "line 3" in error_of(write_csv(tmp_path / "w.csv", HEADER, [[0, 1, 2, 3, 4, 5, 6], [0.01, 1, 2]]))
    (tmp_path / "empty.csv").write_text("")
    assert "missing column" in error_of(tmp_path / "empty.csv")
    assert "no data rows" in error_of(write_csv(tmp_path / "header_only.csv", HEADER, []))


def test_a_file_separated_by_semicolons_or_tabs_is_named_as_such(tmp_path):
    """A spreadsheet export in a locale with decimal commas separates with ';': the message listed one long column."""
    for separator, name in ((";", "semicolons"), ("\t", "tabs")):
        path = tmp_path / "export.csv"
        path.write_text(separator.join(HEADER[:5]) + "\n" + separator.join(["0", "1", "2", "3", "4"]) + "\n")
        message = error_of(path)
        assert "line 1: missing column time, left_hip" in message and f"the columns are separated by {name}" in message
    comma = error_of(write_csv(tmp_path / "w.csv", ["time", "left_hip"], [[0, 1]]))
    assert "missing column left_knee" in comma and "separated by" not in comma


def test_a_line_longer_than_any_walking_row_is_refused_where_it_is_read(tmp_path):
    """Read whole, a 300 MB line of commas took 15 s and 2.8 GB before it was refused as 300,000,001 cells."""
    rows = [[f"{0.01 * i:.2f}", "0.1", "0.2", "0.3", "0.4", "0", "0"] for i in range(100)]
    rows[50][6] = "0" + "," * MAX_LINE_CHARS
    message = error_of(write_csv(tmp_path / "w.csv", HEADER, rows))
    assert f"w.csv: line 52 is longer than {MAX_LINE_CHARS} characters" in message


def test_a_line_of_the_longest_length_is_read_with_either_line_ending(tmp_path):
    """The bound counts the characters of the line, not its ending: ignored columns fill one row to it (twelve
    notes, each within the csv module's own cell limit)."""
    notes = [f"note{i}" for i in range(12)]
    rows = [[f"{0.01 * i:.2f}", "0.1", "0.2", "0.3", "0.4", "0", "0", *("x" for _ in notes)] for i in range(10)]
    short = MAX_LINE_CHARS - len(",".join(rows[5]))
    rows[5][-len(notes):] = ["x" * (1 + short // len(notes) + (i < short % len(notes))) for i in range(len(notes))]
    assert len(",".join(rows[5])) == MAX_LINE_CHARS
    for ending in ("\n", "\r\n"):
        path = tmp_path / "w.csv"
        path.write_bytes(ending.join(",".join(r) for r in [[*HEADER, *notes], *rows]).encode() + ending.encode())
        assert len(read_walking_table(path).recording().joints) == 10


def test_a_quote_that_does_not_close_is_named_by_the_line_it_opens_on(tmp_path):
    """It reads the rest of the file as one cell: the message gave csv's "field larger than field limit" alone."""
    rows = [[f"{0.01 * i:.2f}", "0.1", "0.2", "0.3", "0.4", "0", "0"] for i in range(20_000)]
    rows[500][2] = '"0.2'
    message = error_of(write_csv(tmp_path / "w.csv", HEADER, rows))
    assert "w.csv: line 502: not readable as CSV (field larger than field limit" in message
    assert "(field larger than field limit (131072): a cell that long, or a quote that does not close)" in message
