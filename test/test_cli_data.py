"""``ncd import-csv`` as a user runs it: a real process, exit status, one-line errors, nothing half-written."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from conftest import NCD, REPO, assert_one_line_exit_2, ncd, ncd_here

from ncd_ros.data.bag_io import read_recording
from ncd_ros.data.walking_csv import read_walking_csv
from ncd_ros.vocabulary import JOINT_NAMES


def test_import_csv_writes_a_bag_that_reads_back(walking_dir, tmp_path):
    csv_path = walking_dir / "moore2015_s15_pre.csv"
    result = ncd("import-csv", csv_path, tmp_path / "pre", "--storage", "sqlite3")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "pre" / "pre.db3").is_file()
    assert result.stdout.startswith(f"wrote {tmp_path / 'pre'}: sqlite3 (pre.db3), 17100 messages, 57.0 s"), \
        result.stdout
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
    result = ncd_here("import-csv", csv_path, tmp_path / "out")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ncd import-csv: error: ")
    assert str(csv_path) in lines[0] and all(part in lines[0] for part in where)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_non_numeric_cell_is_named(tmp_path):
    csv_path = bad_csv(tmp_path, "none")
    csv_path.write_text(csv_path.read_text().replace("0.03,0.1", "0.03,left"))
    result = ncd_here("import-csv", csv_path, tmp_path / "out")
    assert result.returncode == 2
    assert "line 5, column left_hip: not a number: 'left'" in result.stderr
    assert not (tmp_path / "out").exists()


def test_existing_bag_is_refused(walking_dir, tmp_path):
    (tmp_path / "out").mkdir()
    result = ncd_here("import-csv", walking_dir / "moore2015_s15_post.csv", tmp_path / "out")
    assert result.returncode == 2 and "already exists" in result.stderr
    assert list((tmp_path / "out").iterdir()) == []


def test_help_and_usage_errors():
    assert ncd_here("import-csv", "--help").returncode == 0
    result = ncd_here("import-csv", "only_one_argument.csv")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1


def test_a_huge_finite_value_is_one_line_for_import_and_train(tmp_path):
    """1e300 is a finite float: it used to import, then end `ncd train` in a scikit-learn overflow traceback."""
    csv_path = bad_csv(tmp_path, "none")
    csv_path.write_text(csv_path.read_text().replace("0.03,0.1", "0.03,1e300"))
    for command in (["import-csv", csv_path, tmp_path / "out"], ["train", csv_path, "-o", tmp_path / "m.npz"]):
        result = ncd(*command)
        assert result.returncode == 2, result.stderr
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "line 5, column left_hip: 1e300 is beyond" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_a_utf8_bom_before_the_header_is_not_part_of_the_first_column(walking_dir, tmp_path):
    csv_path = tmp_path / "bom.csv"
    csv_path.write_bytes(b"\xef\xbb\xbf" + (walking_dir / "moore2015_s15_pre.csv").read_bytes())
    result = ncd("import-csv", csv_path, tmp_path / "out")
    assert result.returncode == 0, result.stderr
    assert len(read_recording(tmp_path / "out").joints) == len(read_walking_csv(csv_path).joints)


def test_the_duplicate_column_check_is_linear_in_the_header(tmp_path):
    """40,000 columns took 17 s with a count() per column; a hang guard (timeout), not a speed figure."""
    csv_path = tmp_path / "wide.csv"
    header = ["time", *JOINT_NAMES, *(f"extra{i % 20_000}" for i in range(40_000))]
    csv_path.write_text(",".join(header) + "\n")
    result = subprocess.run([*NCD, "import-csv", str(csv_path), str(tmp_path / "out")], cwd=REPO,
                            capture_output=True, text=True, timeout=15)
    assert result.returncode == 2 and "duplicated column extra0, extra1," in result.stderr
    assert "and 19990 more" in result.stderr and len(result.stderr) < 1000  # one readable line


def test_sigterm_during_import_leaves_nothing_behind(walking_dir, tmp_path):
    """SIGTERM is handled like Ctrl-C: the staging folder goes, exit 143 with one line (no traceback)."""
    import signal
    import time

    source = (walking_dir / "moore2015_s15_pre.csv").read_text().splitlines()
    rows = source[1:]
    step = float(rows[1].split(",")[0]) - float(rows[0].split(",")[0])
    lines = [source[0]]
    for repeat in range(40):  # a long recording: about 40 copies of the walk end to end
        for row in rows:
            cells = row.split(",")
            cells[0] = f"{float(cells[0]) + repeat * (len(rows) * step):.6f}"
            lines.append(",".join(cells))
    csv_path = tmp_path / "long.csv"
    csv_path.write_text("\n".join(lines) + "\n")
    process = subprocess.Popen([*NCD, "import-csv", str(csv_path), str(tmp_path / "out")], cwd=REPO,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not any(path.name.endswith(".partial") for path in tmp_path.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert stderr.strip().splitlines() == ["ncd import-csv: terminated"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.csv"]


def test_a_second_signal_a_millisecond_after_the_first_does_not_interrupt_the_clean_up(tmp_path):
    """Ctrl-C, then SIGTERM 1 ms later (a user pressing twice, a supervisor stopping it): the second signal landed
    in the clean-up the first had started, which ended in a `Terminated` traceback with exit status 1 in six of
    nine runs, or left the staging folder behind. Later signals are now ignored once the first is handled; one
    that arrives while the interpreter exits (its handlers reset by then) can still end it with its own status."""
    import signal
    import time

    for _ in range(3):
        process = subprocess.Popen([*NCD, "synth-walk", str(tmp_path / "big"), "--seconds", "1200"], cwd=REPO,
                                   stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while not any(path.name.endswith(".partial") for path in tmp_path.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.2)  # into the writing
        process.send_signal(signal.SIGINT)
        time.sleep(0.001)
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=60)
        # the clean-up's one line, and 130; or the status of a signal, once the clean-up is done (a known limit)
        assert process.returncode in (130, -signal.SIGTERM, -signal.SIGINT), stderr
        assert stderr.strip().splitlines() == ["ncd synth-walk: interrupted"]
        assert not list(tmp_path.iterdir())


def test_bag_info_refuses_metadata_with_counts_or_times_no_bag_has(walking_dir, tmp_path):
    """bag-info reports metadata.yaml as it stands: a negative message count was printed as the bag's."""
    bag = tmp_path / "bag"
    assert ncd("import-csv", walking_dir / "moore2015_s15_pre.csv", bag).returncode == 0
    metadata = bag / "metadata.yaml"
    good = metadata.read_text()
    metadata.write_text(good.replace("- message_count: ", "- message_count: -", 1))
    assert_one_line_exit_2(ncd("bag-info", bag), f"{bag}: metadata.yaml is damaged (message counts")
    metadata.write_text(good)
    assert ncd("bag-info", bag).returncode == 0


def test_a_bag_whose_metadata_is_cut_short_is_one_line_exit_2(walking_dir, tmp_path):
    """The YAML parser's own message spans lines; the user still gets one."""
    bag = tmp_path / "bag"
    assert ncd("import-csv", walking_dir / "moore2015_s15_pre.csv", bag).returncode == 0
    metadata = bag / "metadata.yaml"
    metadata.write_text(metadata.read_text()[:300])
    result = ncd("bag-info", bag)
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "metadata.yaml" in result.stderr and "Traceback" not in result.stderr
    metadata.unlink()  # rosbags named the folder as the missing metadata file
    for result in (ncd("bag-info", bag), ncd("replay", bag, "--wait", 0)):
        assert_one_line_exit_2(result, f"{bag}: a folder without metadata.yaml, so not a rosbag2 bag")
