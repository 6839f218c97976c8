"""The environment a fresh clone gets: `make test` says what it did not run, and `source .venv/bin/activate`
(after `make setup`) finds the package the way `ros2 run` would."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

from ncd_ros import __version__

NODES = ("gait_phase_node", "slip_sim_node", "slip_mpc_node")


def test_the_test_summary_says_what_was_skipped_and_why_one_line_per_reason(tmp_path):
    env = {key: value for key, value in os.environ.items() if key not in ("CI", "NCD_WALKING_DIR")}
    env["NCD_WALKING_DIR"] = str(tmp_path / "absent")
    result = subprocess.run([sys.executable, "-m", "pytest", "-q", "test/test_gait.py"],
                            cwd=REPO, capture_output=True, text=True, timeout=300, env=env)
    assert result.returncode == 0, result.stdout
    summary = result.stdout.split("not run, and why")[1].splitlines()[1:]
    totals = re.search(r"(\d+) passed, (\d+) skipped", result.stdout)
    assert totals is not None, result.stdout
    assert summary[0] == (f"{totals[2]} skipped: the dev walking recordings are not in {tmp_path / 'absent'} "
                          "(../shared beside the repository; set NCD_WALKING_DIR to their folder)")
    assert int(totals[1]) >= 1 and int(totals[2]) >= 2  # the file holds tests without data and tests with it


def test_the_activated_environment_finds_the_package_and_runs_the_ros2_run_launchers():
    activate = Path(sys.prefix) / "bin" / "activate"
    if "ncd_ros: the ament index" not in (activate.read_text() if activate.is_file() else ""):
        pytest.skip(f"{sys.prefix} is not an environment made by `make setup`")
    env = {key: value for key, value in os.environ.items() if key not in ("AMENT_PREFIX_PATH", "VIRTUAL_ENV")}
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep) if not p.startswith(sys.prefix))
    # what `ros2 run ncd_ros NODE` does: the package's prefix from the ament index, then lib/ncd_ros/NODE
    script = (f'. "{activate}" && . "{activate}" && echo "AMENT_PREFIX_PATH=$AMENT_PREFIX_PATH" && '
              'prefix=$(python -c "from ament_index_python.packages import get_package_prefix as p; '
              'print(p(\'ncd_ros\'))") && echo "prefix=$prefix" && '
              + " && ".join(f'"$prefix/lib/ncd_ros/{node}" --help' for node in NODES)
              + ' && ncd --version')
    result = subprocess.run(["bash", "-c", script], cwd="/", capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 0, result.stderr
    prefix = str(Path(sys.prefix).resolve())
    assert f"AMENT_PREFIX_PATH={prefix}\n" in result.stdout  # set once, even when activate is sourced twice
    assert f"prefix={prefix}\n" in result.stdout
    for node in NODES:
        assert f"usage: {node}" in result.stdout
    assert result.stdout.strip().endswith(f"ncd {__version__}")
