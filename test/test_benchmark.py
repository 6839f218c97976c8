"""``ncd benchmark``: which recordings a folder holds, which protocols they give, and the table it prints."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import REPO

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import Recording
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.benchmark import METHODS, plan_protocols, recording_paths, run_benchmark
from ncd_ros.vocabulary import EVENT_NAMES

PRE, POST = "moore2015_s15_pre", "moore2015_s15_post"


@pytest.fixture(scope="module")
def dev_pair(walking_dir) -> dict[str, Recording]:
    return {name: load_recording(walking_dir / f"{name}.csv") for name in (PRE, POST)}


def one_recording_folder(tmp_path, walking_dir):
    """A folder with the pre recording only (a link: the data stays in ../shared)."""
    (tmp_path / f"{PRE}.csv").symlink_to(walking_dir / f"{PRE}.csv")
    return tmp_path


def test_a_folder_holds_its_csvs_and_bags_and_nothing_else(tmp_path):
    (tmp_path / "walk.csv").write_text("time\n")
    (tmp_path / "run.mcap").write_bytes(b"")
    (tmp_path / "stairs").mkdir()
    (tmp_path / "stairs" / "metadata.yaml").write_text("{}")
    (tmp_path / "notes.txt").write_text("not a recording")
    (tmp_path / "empty_dir").mkdir()
    assert [path.name for path in recording_paths(tmp_path)] == ["run.mcap", "stairs", "walk.csv"]


def test_a_folder_without_recordings_is_a_clear_error(tmp_path):
    with pytest.raises(InputDataError, match="no recordings"):
        recording_paths(tmp_path)
    with pytest.raises(InputDataError, match="not a folder"):
        recording_paths(tmp_path / "missing")


def test_the_dev_pair_gives_protocol_a_on_each_file_and_b_from_pre_to_post(dev_pair):
    protocols, skipped = plan_protocols(dev_pair)
    assert skipped == []
    assert {(p.name, p.train, p.test, p.test_start) for p in protocols} == {
        ("A", PRE, PRE, 25.0), ("A", POST, POST, 25.0), ("B", PRE, POST, 0.0)}
    assert all((p.train_start, p.train_duration) == (5.0, 20.0) for p in protocols)


def test_recordings_without_truth_or_too_short_are_skipped_with_a_reason(dev_pair):
    recordings = {"short": dev_pair[PRE].window(0.0, 30.0),
                  "blind": Recording(dev_pair[POST].joints, None, "blind.csv")}
    protocols, skipped = plan_protocols(recordings)
    assert protocols == []
    assert sorted(skipped) == ["blind: no contact truth",
                               "short: 30.0 s is shorter than the 25 s of training window plus 10 s of test"]


def test_every_method_is_scored_on_the_same_events(tmp_path, walking_dir):
    methods = ("kinematic", "oscillator")
    result = run_benchmark(one_recording_folder(tmp_path, walking_dir), methods={m: METHODS[m] for m in methods})
    assert [(row["method"], row["event"]) for row in result.rows] == [
        (method, event) for event in sorted(EVENT_NAMES) for method in methods]
    truths = {(row["event"], row["truth"]) for row in result.rows}
    assert len(truths) == len(EVENT_NAMES)  # both methods saw the same truth events
    assert all(row["train_s"] > 0 and row["run_s"] > 0 for row in result.rows)


def test_cli_runs_every_method_on_one_recording_and_prints_the_table(tmp_path, walking_dir):
    folder = one_recording_folder(tmp_path, walking_dir)
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "benchmark", "--data", str(folder)],
                            cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[1].split()[:6] == ["method", "protocol", "event", "truth", "FP", "FN"]
    rows = [cells for cells in map(str.split, lines[2:]) if cells[1:2] == ["A"]]
    assert {row[0] for row in rows} == {"ncd", "kinematic", "oscillator", "hmm", "supervised"}
    assert all(row[2] == PRE and row[3] in EVENT_NAMES for row in rows)
    assert len(rows) == 5 * len(EVENT_NAMES)
    assert "B" not in {row[1] for row in rows}  # no _post partner in this folder


def test_cli_json_and_bad_folder(tmp_path, walking_dir):
    folder = one_recording_folder(tmp_path, walking_dir)
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "benchmark", "--data", str(folder), "--json",
                             "--methods", "kinematic"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert {row["event"] for row in report["rows"]} == set(EVENT_NAMES)
    assert all(row["method"] == "kinematic" and row["matched"] <= row["truth"] for row in report["rows"])

    missing = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "benchmark", "--data", str(tmp_path / "nope")],
                             cwd=REPO, capture_output=True, text=True, timeout=60)
    assert missing.returncode == 2
    assert missing.stderr.strip().startswith("ncd benchmark: error:") and "not a folder" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1
