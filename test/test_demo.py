"""`ncd demo`, the main job: on the bundled bags it writes the models, reports, figures and a summary."""

import json
import os
import subprocess
import sys

import pytest
from conftest import REPO


def test_demo_on_the_bundled_bags_writes_every_result(tmp_path):
    out = tmp_path / "results"
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "demo", "--out", str(out), "--no-dev-data",
                             "--slip-seconds", "6"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert str(out / "summary.md") in result.stdout
    for name in ("model.npz", "test.json", "transitions.png", "test_segmentation.png", "test_offsets.png"):
        assert (out / "synthetic" / name).stat().st_size > 1000, name
    report = json.loads((out / "synthetic" / "test.json").read_text())
    assert sum(s["matched"] for s in report["events"].values()) > 0.9 * sum(
        s["truth"] for s in report["events"].values())
    slip = json.loads((out / "slip" / "control.json").read_text())
    assert not slip["fell"] and slip["accuracy_constant"] > 0.99
    assert (out / "slip" / "trajectory.png").stat().st_size > 10_000
    summary = (out / "summary.md").read_text()
    assert "left_heel_strike" in summary and "SLIP" in summary


def test_demo_away_from_the_repository_still_runs_the_synthetic_case_and_names_what_it_skipped(tmp_path):
    out = tmp_path / "results"
    missing = tmp_path / "no_such_data"
    result = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "demo", "--out", str(out), "--data", str(missing),
                             "--slip-seconds", "0"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    assert result.returncode == 0, result.stderr
    assert "generating the same walk" in result.stdout
    report = json.loads((out / "synthetic" / "test.json").read_text())
    assert report["bag"] == str(out / "bags" / "synth_walk") and report["samples"] > 1000
    skipped = [line.strip() for line in result.stdout.splitlines() if line.strip().startswith("skipped ")]
    assert skipped == [
        "skipped dev (Protocols A and B on the Moore recordings): moore2015_s15_pre.csv, moore2015_s15_post.csv "
        f"not found in {missing} (give the folder with --data, or DATA= to make demo)",
        "skipped SLIP hopper: --slip-seconds 0"]
    summary = (out / "summary.md").read_text()
    assert "### Skipped" in summary and "### synthetic" in summary
    for line in skipped:
        assert f"- {line.removeprefix('skipped ')}" in summary


def test_the_regenerated_synthetic_walk_is_the_bundled_one(tmp_path):
    import numpy as np

    from ncd_ros.data.bag_io import load_recording
    from ncd_ros.evaluation.demo import synthetic_bag

    generated = load_recording(synthetic_bag(tmp_path / "no_bags", tmp_path, lambda _line: None))
    bundled = load_recording(REPO / "bags" / "synth_walk")
    assert np.array_equal(generated.joints.stamps, bundled.joints.stamps)
    assert np.array_equal(generated.joints.positions, bundled.joints.positions)
    assert all(np.array_equal(times, bundled.truth.events[name]) for name, times in generated.truth.events.items())


def test_each_run_reads_the_recordings_again(walking_dir, tmp_path):
    """The dev recordings were imported once into OUT/bags and that copy scored on every later run: a CSV edited
    since, or another --data, changed nothing, without a word."""
    import shutil

    from ncd_ros.errors import InputDataError
    from ncd_ros.evaluation.demo import DEV_FILES, walking_cases

    cases, _ = walking_cases(REPO / "bags", walking_dir, tmp_path / "out", lambda _line: None)
    assert [case.name for case in cases] == ["synthetic", "dev"]
    edited = tmp_path / "edited"
    edited.mkdir()
    shutil.copy(walking_dir / DEV_FILES[1], edited / DEV_FILES[1])
    (edited / DEV_FILES[0]).write_text("this is not a csv\n")
    with pytest.raises(InputDataError, match=str(edited / DEV_FILES[0])):
        walking_cases(REPO / "bags", edited, tmp_path / "out", lambda _line: None)
