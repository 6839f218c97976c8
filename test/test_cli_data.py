"""``ncd import-csv`` as a user runs it: a real process, exit status, one-line errors, nothing half-written."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ncd_ros.data.bag_io import read_recording
from ncd_ros.data.walking_csv import read_walking_csv
from ncd_ros.vocabulary import JOINT_NAMES

# The same entry point as the ``ncd`` console script, run from the source tree.
NCD = [sys.executable, "-c", "import sys; from ncd_ros.cli import main; sys.exit(main(sys.argv[1:]))"]


def ncd(*args) -> subprocess.CompletedProcess:
    return subprocess.run([*NCD, *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=120)


def test_import_csv_writes_a_bag_that_reads_back(walking_dir, tmp_path):
    csv_path = walking_dir / "moore2015_s15_pre.csv"
    result = ncd("import-csv", csv_path, tmp_path / "pre", "--storage", "sqlite3")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "pre" / "pre.db3").is_file()
    expected = read_walking_csv(csv_path)
    recording = read_recording(tmp_path / "pre")
    np.testing.assert_array_equal(recording.joints.positions, expected.joints.positions)
    for name, times in expected.truth.events.items():
        np.testing.assert_allclose(recording.truth.events[name], times, atol=1e-9)


def bad_csv(tmp_path, problem):
    header = ["time", *JOINT_NAMES, "left_grf", "right_grf"]
    rows = [[f"{0.01 * i:.2f}", 0.1, 0.2, 0.3, 0.4, 600, 0] for i in range(5)]
    if problem == "missing column":
        header.remove("left_knee")
        rows = [row[:2] + row[3:] for row in rows]
    elif problem == "NaN":
        rows[2][3] = "NaN"
    elif problem == "non-increasing time":
        rows[2][0] = "0.00"
    elif problem == "non-numeric cell":
        rows[2][6] = "12,5"
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(",".join(map(str, row)) for row in [header, *rows]) + "\n")
    return path


@pytest.mark.parametrize(("problem", "where"), [
    ("missing column", ("line 1", "left_knee")),
    ("NaN", ("line 4", "column right_hip")),
    ("non-increasing time", ("line 4", "column time")),
    ("non-numeric cell", ("line 4",)),  # "12,5" splits into two cells: a ragged row
])
def test_bad_csv_is_one_line_exit_2_and_no_bag(tmp_path, problem, where):
    csv_path = bad_csv(tmp_path, problem)
    result = ncd("import-csv", csv_path, tmp_path / "out")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ncd import-csv: error: ")
    assert str(csv_path) in lines[0] and all(part in lines[0] for part in where)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_non_numeric_cell_is_named(tmp_path):
    csv_path = bad_csv(tmp_path, "none")
    csv_path.write_text(csv_path.read_text().replace("0.03,0.1", "0.03,left"))
    result = ncd("import-csv", csv_path, tmp_path / "out")
    assert result.returncode == 2
    assert "line 5, column left_hip: not a number: 'left'" in result.stderr
    assert not (tmp_path / "out").exists()


def test_existing_bag_is_refused(walking_dir, tmp_path):
    (tmp_path / "out").mkdir()
    result = ncd("import-csv", walking_dir / "moore2015_s15_post.csv", tmp_path / "out")
    assert result.returncode == 2 and "already exists" in result.stderr
    assert list((tmp_path / "out").iterdir()) == []


def test_help_and_usage_errors():
    assert ncd("import-csv", "--help").returncode == 0
    result = ncd("import-csv", "only_one_argument.csv")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
