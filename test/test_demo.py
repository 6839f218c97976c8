"""`ncd demo`, the main job: on the bundled bags it writes the models, reports, figures and a summary."""

import json
import subprocess
import sys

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
