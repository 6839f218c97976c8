"""What a newcomer meets first: fast and complete ``--help`` of the CLI and the nodes, ``--version``, text
output for people (units, no ``None``, no ``-0.0``, no 17-digit floats), and counts that agree."""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import REPO

from ncd_ros import __version__
from ncd_ros.cli import build_parser
from ncd_ros.cli.text import fixed, number

HEAVY_MODULES = ("numpy", "scipy", "sklearn", "hdbscan", "matplotlib", "rclpy", "rosbags", "yaml")
NODES = ("gait_phase_node", "slip_sim_node", "slip_mpc_node")


def _cli(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ncd_ros.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=_source_tree_env())


def _source_tree_env() -> dict[str, str]:
    import os

    return {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}


def _subcommands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(command words, parser) of every subcommand, nested ones (``slip control``) included."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, subparser in action.choices.items():
                yield (*prefix, name), subparser
                yield from _subcommands(subparser, (*prefix, name))


# --- start-up ----------------------------------------------------------------------------------------------
def test_help_of_ncd_and_of_every_subcommand_loads_no_numerical_or_ros_stack():
    commands = [[]] + [list(words) for words, _ in _subcommands(build_parser())]
    probe = ("import sys\nfrom ncd_ros.cli import main\nfor argv in {commands!r}:\n"
             "    try:\n        main([*argv, '--help'])\n    except SystemExit:\n        pass\n"
             "print('LOADED', sorted({{m.split('.')[0] for m in sys.modules}} & set({heavy!r})), file=sys.stderr)")
    result = subprocess.run([sys.executable, "-c", probe.format(commands=commands, heavy=HEAVY_MODULES)],
                            cwd=REPO, capture_output=True, text=True, timeout=120, env=_source_tree_env())
    assert result.returncode == 0, result.stderr
    assert "LOADED []" in result.stderr, result.stderr
    assert result.stdout.count("usage: ncd") == len(commands)


def test_version_is_the_packages_version():
    result = _cli("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"ncd {__version__}"
    assert ET.parse(REPO / "package.xml").getroot().findtext("version") == __version__
    assert f'version="{__version__}"' in (REPO / "setup.py").read_text()


def test_the_light_names_the_parser_lists_are_the_keys_of_the_tables_behind_them():
    from ncd_ros import vocabulary
    from ncd_ros.data.bag_io import STORAGES
    from ncd_ros.data.synth import WALKER_PRESETS
    from ncd_ros.evaluation.benchmark import METHODS
    from ncd_ros.ros.runtime import EXECUTORS
    from ncd_ros.slip.control import CONTROLLERS

    assert tuple(STORAGES) == vocabulary.BAG_STORAGES
    assert tuple(WALKER_PRESETS) == vocabulary.WALKER_PRESET_NAMES
    assert tuple(METHODS) == vocabulary.BENCHMARK_METHODS
    assert tuple(CONTROLLERS) == vocabulary.SLIP_CONTROLLER_NAMES
    assert tuple(EXECUTORS) == vocabulary.EXECUTOR_NAMES


# --- --help content ------------------------------------------------------------------------------------
def test_every_option_of_every_subcommand_is_described_and_says_its_default():
    undescribed, no_default = [], []
    for words, parser in _subcommands(build_parser()):
        assert parser.description, f"ncd {' '.join(words)} has no description"
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction | argparse._SubParsersAction):
                continue
            label = f"ncd {' '.join(words)} {action.option_strings or action.dest}"
            if not action.help:
                undescribed.append(label)
            elif (action.option_strings and not action.required and action.default not in (None, False, [])
                  and "default" not in action.help):
                no_default.append(label)
    assert undescribed == [] and no_default == []


@pytest.mark.parametrize("node", NODES)
def test_node_help_lists_every_declared_parameter_and_starts_nothing(node):
    import importlib

    module = importlib.import_module(f"ncd_ros.ros.{node}")
    # a node that started instead would never exit: the timeout turns that into a failure
    result = subprocess.run([sys.executable, "-m", f"ncd_ros.ros.{node}", "--help"], cwd=REPO, capture_output=True,
                            text=True, timeout=60, env=_source_tree_env())
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no model_path error, no ROS log line
    assert f"usage: {node}" in result.stdout
    parameters = result.stdout.split("ROS parameters")[1]
    listed = re.findall(r"^  (\w+) \((.+?); default: (.+)\)$", parameters, flags=re.MULTILINE)
    assert [name for name, _, _ in listed] == list(module.DESCRIPTORS)
    for name, _, default in listed:
        if name in module.DEFAULTS:
            assert default == json.dumps(module.DEFAULTS[name]) or default == str(module.DEFAULTS[name]).lower()


def test_a_node_still_rejects_an_unknown_option_in_one_line():
    result = subprocess.run([sys.executable, "-m", "ncd_ros.ros.slip_sim_node", "--frobnicate"], cwd=REPO,
                            capture_output=True, text=True, timeout=60, env=_source_tree_env())
    assert result.returncode == 2
    assert "unrecognized arguments: --frobnicate" in result.stderr


# --- numbers for people ----------------------------------------------------------------------------------
def test_numbers_for_people():
    assert number(100.00000000000213, "Hz") == "100 Hz"
    assert number(-0.0) == "0" and fixed(-0.04) == "0.0" and fixed(-0.06) == "-0.1"
    assert number(None) == "-" and fixed(None) == "-" and number(float("nan")) == "-"
    assert number(True) == "yes" and number(12) == "12" and number(1234567.8) == "1234568"


def test_table_rows_never_print_minus_zero():
    from ncd_ros.evaluation.evaluation import table_rows

    figures = {"truth": 10, "false_positives": 0, "false_negatives": 0, "offset_ms_mean": -0.04,
               "offset_ms_std": 1.0, "offset_ms_mae": 0.5, "delay_ms_mean": -0.01, "delay_ms_p95": -0.049,
               "emitted": True}
    row = table_rows({"events": {"left_heel_strike": figures}})[1]
    assert "-0.0" not in row and row.split()[-1] == "0.0"


# --- a model trained once on the bundled synthetic bag ----------------------------------------------------
@pytest.fixture(scope="module")
def synth_model(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("synth") / "model.npz"
    result = _cli("train", "bags/synth_walk", "-o", str(path), "--start", "5", "--duration", "20", "--quiet")
    assert result.returncode == 0, result.stderr
    return path


@pytest.fixture(scope="module")
def no_truth_csv(tmp_path_factory) -> Path:
    """The synthetic walk's joints only: a recording without contact truth."""
    from ncd_ros.data.bag_io import load_recording

    joints = load_recording(REPO / "bags" / "synth_walk").joints
    path = tmp_path_factory.mktemp("csv") / "joints_only.csv"
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["time", *joints.joint_names])
        writer.writerows([stamp, *row] for stamp, row in zip(joints.stamps.tolist(), joints.positions.tolist(),
                                                             strict=True))
    return path


def test_info_text_rounds_numbers_and_prints_no_python_containers(synth_model):
    result = _cli("info", str(synth_model))
    assert result.returncode == 0, result.stderr
    assert re.search(r"^sample_rate_hz: 100$", result.stdout, flags=re.MULTILINE), result.stdout
    decimals = re.findall(r"\d+\.\d+", result.stdout)
    assert decimals and all(len(d.replace(".", "").lstrip("0")) <= 6 for d in decimals)  # not 17 digits
    assert not re.search(r"[\[\]{}]|None", result.stdout)
    exact = json.loads(_cli("info", str(synth_model), "--json").stdout)
    assert exact["sample_rate_hz"] == pytest.approx(100.0)
    # a reader that left before the output came (`| head`) is no error: nothing on stderr, status 0
    piped = subprocess.run(["bash", "-c", f'set -o pipefail; {{ sleep 0.5; "{sys.executable}" -m ncd_ros.cli info '
                            f'"{synth_model}"; }} | true'], cwd=REPO, capture_output=True, text=True, timeout=60,
                           env=_source_tree_env())
    assert (piped.returncode, piped.stderr) == (0, "")


def test_evaluate_without_truth_counts_the_same_events_in_text_json_and_the_events_csv(
        synth_model, no_truth_csv, tmp_path):
    text = _cli("evaluate", str(no_truth_csv), "--model", str(synth_model), "--start", "25",
                "--events-csv", str(tmp_path / "events.csv"))
    assert text.returncode == 0, text.stderr
    report = json.loads(_cli("evaluate", str(no_truth_csv), "--model", str(synth_model), "--start", "25",
                             "--json").stdout)
    counted = int(re.search(r"no contact truth to score against; (\d+) events emitted in \[25, ",
                            text.stdout).group(1))
    with (tmp_path / "events.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert report["events"] == {} and report["other_events"] == counted == len(rows) > 50
    first_stamp = float(json.loads(_cli("evaluate", str(no_truth_csv), "--model", str(synth_model), "--json")
                                   .stdout)["start_s"])
    for row in rows:
        # in the scored window, announced at (or, with a learned offset, around) the sample that emitted it
        assert report["start_s"] <= float(row["time_s"]) < report["end_s"]
        assert float(row["stamp_s"]) >= first_stamp
        assert row["name"]
    assert not list(tmp_path.glob(".events.csv.*"))  # the atomic writer left no temporary file


def test_the_events_csv_holds_the_estimators_events_of_the_window(synth_model, tmp_path):
    from ncd_ros.data.bag_io import load_recording
    from ncd_ros.evaluation.evaluation import evaluate
    from ncd_ros.gait.model import GaitModel

    result = _cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "30", "--end", "40",
                  "--events-csv", str(tmp_path / "events.csv"))
    assert result.returncode == 0, result.stderr
    expected = evaluate(GaitModel.load(synth_model), load_recording(REPO / "bags" / "synth_walk"), start=30,
                        end=40).scored_events
    with (tmp_path / "events.csv").open() as stream:
        rows = [(row["name"], float(row["time_s"]), float(row["stamp_s"])) for row in csv.DictReader(stream)]
    assert rows == [(event.name, event.time, event.stamp) for event in expected] and rows
    assert f"{len(rows)} events in [30, 39.99] s" in result.stdout
    report = json.loads(_cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "30", "--end",
                             "40", "--json").stdout)
    scored = sum(figures["matched"] + figures["false_positives"] for figures in report["events"].values())
    assert scored + report["other_events"] == len(rows)  # every exported event is counted once in the JSON
    assert f"\n{report['other_events']} other events emitted in [30, 39.99] s" in result.stdout


def test_evaluate_says_what_usually_makes_a_model_miss_most_events(synth_model):
    """Legs given the other way round (a mistaken --joint-names) run without error and miss every event; the
    warning names the likely cause and the model's joint order. The right order gives no such warning."""
    swapped = _cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "25", "--joint-names",
                   "right_hip", "right_knee", "left_hip", "left_knee")
    assert swapped.returncode == 0, swapped.stderr
    warning = [line for line in swapped.stderr.splitlines() if line.startswith("ncd evaluate: warning:")]
    assert len(warning) == 1 and re.search(r"left_heel_strike \d+ of \d+ missed", warning[0]), swapped.stderr
    assert ("check that right_hip, right_knee, left_hip, left_knee are, in this order, its left_hip, left_knee, "
            "right_hip, right_knee") in warning[0]
    assert json.loads(_cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "25", "--json",
                           "--joint-names", "right_hip", "right_knee", "left_hip", "left_knee").stdout)["events"]
    right = _cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "25")
    assert right.returncode == 0 and "warning" not in right.stderr, right.stderr


def test_window_messages_say_where_the_window_is_without_none(synth_model):
    result = _cli("evaluate", "bags/synth_walk", "--model", str(synth_model), "--start", "80")
    assert result.returncode == 2
    assert "0 samples in [80 s, the end) of a 45.0 s recording" in result.stderr
    assert "None" not in result.stderr


# --- slip control text -----------------------------------------------------------------------------------
def test_slip_control_text_has_a_label_and_a_unit_for_every_figure(tmp_path):
    from ncd_ros.cli.slip import CONTROL_FIGURES

    assert _cli("slip", "train", "-o", str(tmp_path / "slip.npz"), "--seconds", "12").returncode == 0
    text = _cli("slip", "control", "--model", str(tmp_path / "slip.npz"), "--seconds", "3")
    figures = json.loads(_cli("slip", "control", "--model", str(tmp_path / "slip.npz"), "--seconds", "3",
                              "--json").stdout)
    assert text.returncode == 0, text.stderr
    assert set(figures) == set(CONTROL_FIGURES)
    lines = text.stdout.splitlines()
    assert len(lines) == len(figures)
    assert "None" not in text.stdout
    assert re.search(r"^lowest body height: +[\d.]+ m$", text.stdout, flags=re.MULTILINE), text.stdout
    assert re.search(r"^controller step p99: +[\d.]+ ms$", text.stdout, flags=re.MULTILINE)
    # a 3 s run ends before the 5 s settling time: the figures after it are '-', not None
    assert re.search(r"^mean forward speed after 5 s: +-$", text.stdout, flags=re.MULTILINE)


# --- progress ----------------------------------------------------------------------------------------------
def test_benchmark_shows_progress_on_stderr_and_keeps_the_json_clean(tmp_path):
    (tmp_path / "synth_walk").symlink_to(REPO / "bags" / "synth_walk")
    result = _cli("benchmark", "--data", str(tmp_path), "--methods", "kinematic", "oscillator", "--json")
    assert result.returncode == 0, result.stderr
    assert {row["method"] for row in json.loads(result.stdout)["rows"]} == {"kinematic", "oscillator"}
    assert result.stderr.splitlines() == [f"ncd benchmark: reading {tmp_path / 'synth_walk'}",
                                          "ncd benchmark: [1/2] kinematic: protocol A synth_walk",
                                          "ncd benchmark: [2/2] oscillator: protocol A synth_walk"]
