"""Wrong units and rates never pass silently; training says when it learned nothing usable; every writer refuses
to overwrite a file without ``--force``.

Each case is what once gave plausible output and exit 0: a CSV in degrees trained (a knee at 3800 "deg"), time in
milliseconds gave "the joints barely move", a 100 Hz model ran on 500 Hz data without a word.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import assert_one_line_exit_2, ncd, ncd_here
from ros_harness import (  # noqa: F401 (the fixtures start_node, ros_test_context)
    diagnostic_values,
    joint_state,
    ros_test_context_fixture,
    start_node_fixture,
)

from ncd_ros.data.recording import JointSeries
from ncd_ros.data.units import rate_mismatch, unit_problems
from ncd_ros.vocabulary import JOINT_NAMES

JOINTS = set(JOINT_NAMES)


def rewrite_csv(source: Path, target: Path, seconds: float = 30.0, time_scale: float = 1.0,
                joint_scale: float = 1.0, keep_truth: bool = True, every: int = 1) -> Path:
    """A copy of a walking CSV (its first ``seconds``) with time and joint angles rescaled, contact truth dropped
    or the rate divided by ``every``."""
    with source.open() as handle, target.open("w", newline="") as out:
        reader = csv.DictReader(handle)
        columns = [c for c in reader.fieldnames if keep_truth or c == "time" or c in JOINTS]
        writer = csv.DictWriter(out, columns, extrasaction="ignore")
        writer.writeheader()
        for index, row in enumerate(reader):
            if float(row["time"]) >= seconds:
                break
            if index % every:
                continue
            row["time"] = repr(float(row["time"]) * time_scale)
            for name in JOINTS:
                row[name] = repr(float(row[name]) * joint_scale)
            writer.writerow(row)
    return target


def test_unit_problems_name_degrees_and_time_units():
    stamps = np.arange(200) * 0.01
    angles = np.column_stack([np.sin(stamps * 6)] * 4)
    radians = JointSeries(stamps, JOINT_NAMES, angles)
    assert unit_problems(radians) == []
    [degrees] = unit_problems(JointSeries(stamps, JOINT_NAMES, np.degrees(angles) * 2))
    assert "degrees" in degrees and "pi/180" in degrees
    [milliseconds] = unit_problems(JointSeries(stamps * 1000, JOINT_NAMES, angles))
    assert "not in seconds" in milliseconds and "100 Hz" in milliseconds
    assert rate_mismatch(100.0, 120.0) is None and rate_mismatch(100.0, 100.4) is None
    assert "trained at 100 Hz" in rate_mismatch(100.0, 500.0) and "resample" in rate_mismatch(100.0, 50.0)
    assert rate_mismatch(100.0, math.nan) is None


@pytest.mark.parametrize("change", ["degrees", "milliseconds", "1e300"])  # 1e300: numpy's overflow warnings came first
def test_train_and_evaluate_refuse_data_that_cannot_be_radians_and_seconds(change, walking_dir, dev_model_path,
                                                                            tmp_path):
    scale = {"degrees": {"joint_scale": 180 / math.pi}, "milliseconds": {"time_scale": 1000.0},
             "1e300": {"time_scale": 1e300}}[change]
    data = rewrite_csv(walking_dir / "moore2015_s15_pre.csv", tmp_path / f"{change}.csv", **scale)
    word = "degrees" if change == "degrees" else "not in seconds"
    assert_one_line_exit_2(ncd("train", data, "-o", tmp_path / "m.npz", "--quiet"), str(data), word)
    assert not (tmp_path / "m.npz").exists()
    assert_one_line_exit_2(ncd("evaluate", data, "--model", dev_model_path), word)


def test_evaluate_warns_when_the_data_rate_is_far_from_the_models(walking_dir, dev_model_path, tmp_path):
    slower = rewrite_csv(walking_dir / "moore2015_s15_post.csv", tmp_path / "50hz.csv", every=2)
    result = ncd("evaluate", slower, "--model", dev_model_path, "--json")
    assert result.returncode == 0, result.stderr
    assert "warning" in result.stderr and "at 50 Hz but the model was trained at 100 Hz" in result.stderr
    same = ncd("evaluate", walking_dir / "moore2015_s15_post.csv", "--model", dev_model_path, "--json")
    assert same.returncode == 0 and "warning" not in same.stderr


def test_the_node_reports_a_rate_far_from_the_models_in_its_diagnostics(start_node, dev_model_path, dev_recordings,
                                                                       capfd):
    """And logs it once: without a `ros2` command (the pip install) the diagnostics go unread."""
    joints = dev_recordings[1].window(20, 2).joints
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=60000, diagnostics_period_s=0.1)
    for stamp, row in zip(joints.stamps / 5.0, joints.positions, strict=True):  # 500 Hz stamps, 100 Hz model
        harness.send(joint_state(stamp, joints.joint_names, row))
    assert harness.spin_until(lambda: any("trained at 100 Hz" in s.message for s in harness.probe.diagnostics))
    status = next(s for s in harness.probe.diagnostics if "trained at 100 Hz" in s.message)
    assert status.level == b"\x01"  # WARN
    assert float(diagnostic_values(status)["stamp_rate_hz"]) == pytest.approx(500, rel=0.05)
    assert capfd.readouterr().err.count("the data is at 500 Hz but the model was trained at 100 Hz") == 1


def test_train_without_contact_truth_says_so(walking_dir, tmp_path):
    data = rewrite_csv(walking_dir / "moore2015_s15_pre.csv", tmp_path / "no_truth.csv", keep_truth=False)
    result = ncd("train", data, "-o", tmp_path / "m.npz", "--quiet", "--start", 5, "--duration", 20)
    assert result.returncode == 0, result.stderr
    assert "warning" in result.stderr and "no contact truth" in result.stderr


def test_train_says_when_the_search_found_nothing_usable(walking_dir, tmp_path):
    """The contact truth played backwards: real gait events, unrelated to the kinematics beside them."""
    source = rewrite_csv(walking_dir / "moore2015_s15_pre.csv", tmp_path / "source.csv")
    with source.open() as handle:
        rows = list(csv.DictReader(handle))
    truth_columns = [name for name in rows[0] if name != "time" and name not in JOINTS]
    unrelated = tmp_path / "reversed_truth.csv"
    with unrelated.open("w", newline="") as out:
        writer = csv.DictWriter(out, list(rows[0]))
        writer.writeheader()
        for row, other in zip(rows, reversed(rows), strict=True):
            writer.writerow({**row, **{name: other[name] for name in truth_columns}})
    result = ncd("train", unrelated, "-o", tmp_path / "m.npz", "--start", 5, "--duration", 20, "--quiet")
    assert result.returncode == 0, result.stderr
    assert "not usable" in result.stderr, result.stderr  # with the truth as recorded it is not: test_cli_gait.py


def test_every_file_writer_refuses_an_existing_file_without_force(walking_dir, dev_model_path, tmp_path):
    existing = tmp_path / "existing"
    existing.write_bytes(b"keep me")
    data = walking_dir / "moore2015_s15_pre.csv"
    for command in (["train", data, "-o", existing, "--duration", 10, "--quiet"],
                    ["evaluate", data, "--model", dev_model_path, "--plot", existing],
                    ["slip", "train", "-o", existing, "--seconds", 5],
                    ["slip", "control", "--model", dev_model_path, "--plot", existing]):
        assert_one_line_exit_2(ncd_here(*command), str(existing), "--force")
        assert existing.read_bytes() == b"keep me"
    forced = ncd("train", data, "-o", existing, "--duration", 10, "--quiet", "--force")
    assert forced.returncode == 0, forced.stderr
    assert existing.read_bytes() != b"keep me"


def test_force_never_replaces_a_link_a_device_or_a_fifo(walking_dir, dev_model_path, tmp_path):
    """The writers rename a finished file over the path: `--plot /dev/null --force` left /dev/null a 222 kB PNG
    (as root), and a symlink or FIFO became a plain file, its target untouched."""
    import os

    target = tmp_path / "target.csv"
    target.write_text("old")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    data = walking_dir / "moore2015_s15_pre.csv"
    for path, what in ((link, "a symbolic link"), (fifo, "not a regular file"), (Path("/dev/null"), "not a regular")):
        refused = ncd("evaluate", data, "--model", dev_model_path, "--events-csv", path, "--force")
        assert_one_line_exit_2(refused, f"{path}: is {what}", "give a regular file's path")
    assert link.is_symlink() and target.read_text() == "old" and fifo.is_fifo()
    assert Path("/dev/null").is_char_device()


def test_a_fifo_given_as_an_input_is_refused_without_blocking(walking_dir, dev_model_path, tmp_path):
    """open() on a FIFO waits for a writer: `ncd evaluate ff.csv` (or a .mcap, or a --config) hung for good."""
    import os

    for name in ("walk.csv", "walk.mcap", "train.yaml"):
        os.mkfifo(tmp_path / name)
    assert_one_line_exit_2(ncd("evaluate", tmp_path / "walk.csv", "--model", dev_model_path),
                           "walk.csv: a FIFO, not a CSV file")
    assert_one_line_exit_2(ncd("bag-info", tmp_path / "walk.mcap"), "walk.mcap: a FIFO, not a bag folder")
    assert_one_line_exit_2(ncd("train", walking_dir / "moore2015_s15_pre.csv", "-o", tmp_path / "m.npz",
                               "--config", tmp_path / "train.yaml"), "train.yaml: a FIFO, not a YAML file")
    # `recover-bag` opened it too, and every bag reader a FIFO *.mcap in a folder without metadata.yaml
    assert_one_line_exit_2(ncd("recover-bag", tmp_path / "walk.mcap", "-o", tmp_path / "r.mcap"),
                           "walk.mcap: a FIFO, not an MCAP file")
    folder = tmp_path / "folder"
    folder.mkdir()
    os.mkfifo(folder / "x.mcap")
    assert_one_line_exit_2(ncd("recover-bag", folder, "-o", tmp_path / "r.mcap"), "x.mcap: a FIFO, not an MCAP file")
    assert_one_line_exit_2(ncd("bag-info", folder), "a folder without metadata.yaml")


def test_no_output_goes_inside_a_bag_folder_or_under_a_name_too_long_to_stage(tmp_path):
    """A new bag inside a bag, a model in a sub-folder of one and the demo's folder in one were written, exit 0; a
    name too long for its hidden temporary failed after the work, naming the temporary; a dangling link as a bag's
    name failed after generating the bag."""
    import shutil

    from ncd_ros.errors import InputDataError
    from ncd_ros.evaluation.demo import run_demo

    bundled = Path(__file__).resolve().parents[1] / "bags" / "synth_walk"
    bag = tmp_path / "bag"
    shutil.copytree(bundled, bag)
    (bag / "sub").mkdir()
    before = sorted(bag.rglob("*"))
    assert_one_line_exit_2(ncd_here("synth-walk", bag / "inner", "--seconds", "2"), "inside the bag folder", str(bag))
    assert_one_line_exit_2(ncd_here("train", bundled, "-o", bag / "sub" / "m.npz"), "inside the bag folder", str(bag))
    with pytest.raises(InputDataError, match="inside the bag folder"):
        run_demo(bag / "sub" / "results", bag, None)
    assert sorted(bag.rglob("*")) == before
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    assert_one_line_exit_2(ncd_here("synth-walk", tmp_path / "dangling", "--seconds", "2"), "already exists")
    long = tmp_path / ("m" * 240 + ".npz")
    assert_one_line_exit_2(ncd_here("train", bag, "-o", long), "the name is too long to write safely")
    assert not list(tmp_path.glob(".m*")) and not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize(("options", "words"), [(("--rate", "1e9"), "--rate 1e+09 Hz: at most 100000 Hz"),
                                                (("--seconds", "1e9"), "--seconds: 5e+11 samples in one phase"),
                                                (("--ramp-seconds", "1e6"), "--ramp-seconds: 8e+09 samples")])
def test_bench_node_refuses_a_phase_too_large_to_hold(options, words, walking_dir, dev_model_path):
    """`--rate 1e9` ran 222 s to 23.6 GB (SIGTERM did not stop it), `--seconds 1e9` asked numpy for 3.6 TiB."""
    refused = ncd("bench-node", "--model", dev_model_path, "--recording", walking_dir / "moore2015_s15_pre.csv",
                  *options)
    assert_one_line_exit_2(refused, words)
