"""``ncd benchmark``: which recordings a folder holds, which protocols they give, and the table it prints."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import ContactTruth, Recording
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.benchmark import (
    METHODS,
    MethodSummary,
    load_recordings,
    plan_protocols,
    recording_paths,
    run_benchmark,
    summarise,
)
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
    (tmp_path / "walk.csv").write_text("time\n")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputDataError, match="no recordings"):
        recording_paths(tmp_path / "empty")
    with pytest.raises(InputDataError, match=r"missing: no such folder; give the folder of recordings with --data"):
        recording_paths(tmp_path / "missing")
    with pytest.raises(InputDataError, match=r"walk.csv: not a folder; give the folder of recordings with --data"):
        recording_paths(tmp_path / "walk.csv")


def test_the_dev_pair_gives_protocol_a_on_each_file_and_b_from_pre_to_post(dev_pair):
    protocols, skipped = plan_protocols(dev_pair)
    assert skipped == []
    assert {(p.name, p.train, p.test, p.test_start) for p in protocols} == {
        ("A", PRE, PRE, 25.0), ("A", POST, POST, 25.0), ("B", PRE, POST, 0.0)}
    assert all((p.train_start, p.train_duration) == (5.0, 20.0) for p in protocols)


def test_recordings_without_truth_or_too_short_are_skipped_with_a_reason(dev_pair):
    truth = dev_pair[POST].truth
    late = ContactTruth(truth.contact, {name: times[times >= 26.0] for name, times in truth.events.items()})
    recordings = {"short": dev_pair[PRE].window(0.0, 30.0),
                  "blind": Recording(dev_pair[POST].joints, None, "blind.csv"),
                  "late": Recording(dev_pair[POST].joints, late, "late.csv")}  # no event in [5, 25) s
    protocols, skipped = plan_protocols(recordings)
    assert protocols == []
    assert sorted(skipped) == ["blind: no contact truth", "late: no contact event in the training window [5, 25) s",
                               "short: 30.0 s is shorter than the 25 s of training window plus 10 s of test"]


def test_every_method_is_scored_on_the_same_events(tmp_path, walking_dir):
    methods = ("kinematic", "oscillator")
    result = run_benchmark(one_recording_folder(tmp_path, walking_dir), methods={m: METHODS[m] for m in methods})
    assert [(row["method"], row["event"]) for row in result.rows] == [
        (method, event) for event in sorted(EVENT_NAMES) for method in methods]
    truths = {(row["event"], row["truth"]) for row in result.rows}
    assert len(truths) == len(EVENT_NAMES)  # both methods saw the same truth events
    for row in result.rows:  # one error per scored truth event, paired as the row's figures were
        errors = row["offset_ms_by_truth"]
        matched = [abs(error) for error in errors if error is not None]
        assert len(errors) == row["truth"] and len(matched) == row["matched"]
        assert sum(matched) / len(matched) == pytest.approx(row["offset_ms_mae"], abs=1e-9)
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
    assert missing.stderr.strip().startswith("ncd benchmark: error:") and "nope: no such folder" in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1


def _row(method: str, event: str, errors: list[float | None], fp: int = 0, fn: int = 0, protocol: str = "A") -> dict:
    matched = [abs(error) for error in errors if error is not None]
    return {"method": method, "protocol": protocol, "train": "r", "test": "r", "event": event,
            "offset_ms_mae": sum(matched) / len(matched) if matched else None, "offset_ms_by_truth": errors,
            "false_positives": fp, "false_negatives": fn}


def _counts(summary: MethodSummary) -> tuple:
    return summary.method, summary.rows, summary.lowest_mae, summary.with_errors


def test_the_summary_counts_lowest_mae_rows_with_ties_and_rows_with_errors():
    rows = [_row("ncd", "left_heel_strike", [5.0, -5.0]), _row("hmm", "left_heel_strike", [7.0, 7.0], fp=1),
            _row("ncd", "left_toe_off", [9.0, None, None], fn=2), _row("hmm", "left_toe_off", [9.0, -9.0, 9.0]),
            _row("ncd", "left_toe_off", [None], protocol="B"), _row("hmm", "left_toe_off", [30.0], protocol="B")]
    assert [_counts(s) for s in summarise(rows)] == [("ncd", 3, 2, 1), ("hmm", 3, 2, 1)]


def test_the_summary_says_which_rows_the_strides_decide():
    """A method better on every stride wins every draw of the strides; two draws from one error distribution
    are a near-tie that the draws leave open; a method that matched nothing is never the lowest."""
    base = np.random.default_rng(1).normal(0.0, 6.0, (3, 25))
    rows = [_row("ncd", "left_heel_strike", base[0].tolist()),
            _row("hmm", "left_heel_strike", (np.abs(base[0]) + 2.0).tolist()),  # 2 ms worse on every stride
            _row("ncd", "left_toe_off", base[1].tolist()), _row("hmm", "left_toe_off", base[2].tolist()),
            _row("ncd", "right_toe_off", [None] * 25, fn=25), _row("hmm", "right_toe_off", base[2].tolist())]
    ncd, hmm = summarise(rows)
    assert (ncd.clearly_lowest, ncd.clearly_not_lowest, ncd.too_close) == (1, 1, 1)
    assert (hmm.clearly_lowest, hmm.clearly_not_lowest, hmm.too_close) == (1, 1, 1)
    assert 0.3 < ncd.lowest_mae_sd < 0.6 and ncd.lowest_mae_sd == hmm.lowest_mae_sd  # the open row alone varies
    assert summarise(rows, seed=7) != summarise(rows) and summarise(rows) == summarise(rows)
    # a row no method can win (no truth event scored, or every one missed) is left out, not lost by all
    empty = [_row(method, event, errors) for method in ("ncd", "hmm") for event, errors in
             (("left_heel_strike", []), ("left_toe_off", [None, None]))]
    counted = [(s.rows, s.lowest_mae, s.clearly_lowest, s.clearly_not_lowest, s.too_close) for s in summarise(empty)]
    assert counted == [(2, 0, 0, 0, 0)] * 2
    with pytest.raises(ValueError, match="different truth events"):
        summarise([_row("ncd", "left_heel_strike", [1.0]), _row("hmm", "left_heel_strike", [1.0, 2.0])])


def test_the_training_window_is_given_and_a_short_recording_is_skipped_for_it(dev_pair):
    protocols, skipped = plan_protocols(dev_pair, train_start=2.0, train_duration=10.0)
    assert skipped == []
    assert {(p.name, p.train_start, p.train_duration, p.test_start) for p in protocols} == {
        ("A", 2.0, 10.0, 12.0), ("B", 2.0, 10.0, 0.0)}
    _, skipped = plan_protocols({"short": dev_pair[PRE].window(0.0, 30.0)}, train_start=2.0, train_duration=20.0)
    assert skipped == ["short: 30.0 s is shorter than the 22 s of training window plus 10 s of test"]


def test_a_bag_without_walking_topics_is_skipped_with_the_reason():
    recordings, skipped = load_recordings(recording_paths(REPO / "bags"))
    assert set(recordings) == {"synth_walk"}
    assert skipped == [next(note for note in skipped if note.startswith("slip_train: not a walking recording"))]
    assert "/joint_states" in skipped[0]


def _cli(args: list[str], cwd, timeout: float = 300) -> subprocess.CompletedProcess:
    """``ncd`` from the source tree, run in ``cwd`` (defaults are resolved from the working directory)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", "ncd_ros.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_cli_training_window_flags_and_the_summary_line_per_method(tmp_path, walking_dir):
    folder = one_recording_folder(tmp_path, walking_dir)
    result = _cli(["benchmark", "--data", str(folder), "--methods", "kinematic", "oscillator",
                   "--train-start", "2", "--train-duration", "15"], REPO)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == f"{folder}: 1 protocol(s), train [2, 17) s, tolerance 150 ms"
    summary = [line.split() for line in lines if "lowest MAE in" in line]
    assert [cells[0] for cells in summary] == ["kinematic", "oscillator"]
    lowest = [int(cells[cells.index("in") + 1]) for cells in summary]
    assert sum(lowest) >= len(EVENT_NAMES)  # every row has a lowest MAE (ties count for each)
    for line in (line for line in lines if "lowest MAE in" in line):  # the count's spread and every row placed
        spread = re.search(r" rows \(SD (\d+\.\d) over resampled strides; clearly in +(\d+), clearly not in +(\d+), "
                           r"too close in +(\d+)\), FP or FN in", line)
        assert spread and sum(int(count) for count in spread.groups()[1:]) == len(EVENT_NAMES), line
    last = max(i for i, line in enumerate(lines) if "lowest MAE in" in line)
    assert lines[last + 1].startswith("resampled strides: each row's (protocol and event's) scored truth events")
    rows = [cells for cells in map(str.split, lines[2:]) if cells[1:2] == ["A"]]
    assert len(rows) == 2 * len(EVENT_NAMES)

    bad = _cli(["benchmark", "--data", str(folder), "--train-duration", "0"], REPO, timeout=60)
    assert bad.returncode == 2 and "--train-duration" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    # every recording skipped (the window past its end): an empty table exited 0
    none = _cli(["benchmark", "--data", str(folder), "--methods", "kinematic", "--train-start", "500"], REPO)
    assert none.returncode == 2 and none.stderr.strip().splitlines()[-1].startswith("ncd benchmark: error: "), none
    assert f"{folder}: no recording can be scored" in none.stderr and "shorter than" in none.stderr


def test_cli_defaults_come_from_the_working_directory_not_the_installed_files(tmp_path):
    help_text = _cli(["benchmark", "--help"], REPO, timeout=60).stdout
    assert "../shared/data/walking" in help_text and "default 5" in help_text and "default 20" in help_text
    assert "site-packages" not in help_text and "lib/python" not in help_text
    elsewhere = _cli(["benchmark"], tmp_path, timeout=60)
    assert elsewhere.returncode == 2 and "run from the repository root or give --data DIR" in elsewhere.stderr
    (tmp_path / "bags").symlink_to(REPO / "bags")  # a clone without ../shared: the bundled bags
    result = _cli(["benchmark", "--methods", "kinematic"], tmp_path)
    assert result.returncode == 0, result.stderr
    assert "no ../shared/data/walking here: benchmarking the bundled synthetic recordings in bags" in result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("bags: 1 protocol(s)")
    assert any(line.startswith("skipped slip_train: not a walking recording") for line in lines)
    assert {cells[2] for cells in map(str.split, lines[2:]) if cells[1:2] == ["A"]} == {"synth_walk"}
