"""The gait-phase node in-process (ros_harness): the same output as the batch estimator, bad input survived,
stale input reported, model swaps validated, parameters as declared and documented."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import REPO, assert_one_line_exit_2, ncd_here
from diagnostic_msgs.msg import DiagnosticStatus
from ros_harness import (  # noqa: F401 (the fixtures start_node, ros_test_context)
    TIMEOUT_S,
    diagnostic_values,
    joint_state,
    ros_test_context_fixture,
    start_node_fixture,
)

from ncd_ros.cli.node_tools import bench_lines
from ncd_ros.data.bag_io import import_walking_csv, load_recording
from ncd_ros.gait.estimator import UNKNOWN_MODE, StreamingEstimator
from ncd_ros.gait.model import GaitModel
from ncd_ros.gait.phase import stride_phases
from ncd_ros.ros.bag_player import BagPlayer
from ncd_ros.ros.gait_phase_node import DESCRIPTORS
from ncd_ros.vocabulary import JOINT_NAMES, event_source

DIAGNOSTICS_PERIOD_S = 0.1  # the shortest allowed, so tests see a status soon
# Lock-step tests pair each sample with the next mode; a stale 255 in between (a stall of the loaded test
# machine longer than the timeout) would break the pairing, so the stale timer is kept out of their way.
NO_STALE_MS = 60000


@pytest.fixture(scope="module")
def stream(dev_recordings):
    """Four seconds of real walking (post recording, outside the training data): stamps, names, positions."""
    joints = dev_recordings[1].window(20, 4).joints
    return joints.stamps, list(joints.joint_names), joints.positions


def _expected_modes(model: GaitModel, stamps, positions) -> list[int]:
    estimator = StreamingEstimator(model)
    return [estimator.update(stamp, row).mode for stamp, row in zip(stamps, positions, strict=True)]


def test_replaying_a_bag_through_the_node_gives_exactly_the_batch_estimators_modes_and_events(
        start_node, dev_model_path, dev_model, walking_dir, tmp_path):
    bag = import_walking_csv(walking_dir / "moore2015_s15_post.csv", tmp_path / "post")
    joints = load_recording(bag).joints
    expected = StreamingEstimator(dev_model).run(joints.stamps, joints.positions)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    player = BagPlayer(harness.probe, bag, topics=["/joint_states"])
    assert player.wait_for_subscribers(TIMEOUT_S)

    def answered(_topic: str) -> None:  # lock-step: the next sample only once the node has answered
        expected_count = len(harness.probe.modes) + 1
        assert harness.spin_until(lambda: len(harness.probe.modes) >= expected_count)

    assert player.play(rate=math.inf, after_publish=answered) == len(joints.stamps)
    assert harness.spin_until(lambda: len(harness.probe.events) >= len(expected.events))

    assert harness.probe.modes == expected.modes.tolist()
    received = harness.probe.event_list()
    assert [source for source, _, _ in received] == [event_source(e.name) for e in expected.events]
    np.testing.assert_allclose([t for _, t, _ in received], [e.time for e in expected.events], atol=1e-6)
    np.testing.assert_allclose([s for _, _, s in received], [e.stamp for e in expected.events], atol=1e-6)
    assert len(expected.events) > 0
    # forecasts are about the model's own events and carry the stamp of the sample they were made at
    assert harness.probe.forecasts
    assert {f.source for f in harness.probe.forecasts} <= {event_source(n) for n in dev_model.event_names}
    # the phase of each leg, one per sample, is what ncd evaluate computes from the same events
    phases = stride_phases(joints.stamps, expected.events, dev_model.event_names)
    for side, published in harness.probe.phases.items():
        assert harness.spin_until(lambda p=published: len(p) >= len(joints.stamps))
        np.testing.assert_allclose(published, phases[side].astype(np.float32), rtol=0, atol=1e-6)
        assert np.isfinite(published).mean() > 0.9


def _nan(stamp, names, row):
    return joint_state(stamp, names, [math.nan, *row[1:]])


def _inf(stamp, names, row):
    return joint_state(stamp, names, [*row[:-1], math.inf])


def _glitch(stamp, names, row):
    """A finite value no joint reaches: let through, it would shift the tracked joint offsets for minutes."""
    return joint_state(stamp, names, [1e300, *row[1:]])


def _duplicate_joint(stamp, names, row):
    """A model joint named twice (which value is it?): the first used to win."""
    return joint_state(stamp, [*names, names[0]], [*row, 0.5])


def _invalid_stamp(stamp, names, row):
    """nanosec of 1e9 or more is no time: read as seconds ahead, it restarted the estimator (a gap)."""
    message = joint_state(stamp, names, row)
    message.header.stamp.nanosec = 2**32 - 1
    return message


def _missing_joint(stamp, names, row):
    return joint_state(stamp, names[1:], row[1:])


def _wrong_length(stamp, names, row):
    return joint_state(stamp, names, row[:-1])


def _velocity_wrong_length(stamp, names, row):
    return joint_state(stamp, names, row, velocities=[0.0])


def _effort_wrong_length(stamp, names, row):
    """Unused by the estimator, but a bag of such messages is refused offline: the node took them."""
    message = joint_state(stamp, names, row)
    message.effort = [0.0]
    return message


def _stamp_backwards(stamp, names, row):
    return joint_state(stamp - 0.5, names, row)


@pytest.mark.parametrize(("bad_message", "reason"), [
    (_nan, "non_finite"), (_inf, "non_finite"), (_glitch, "out_of_range"), (_missing_joint, "missing_joint"),
    (_duplicate_joint, "duplicate_joint"), (_invalid_stamp, "invalid_stamp"),
    (_wrong_length, "wrong_length"), (_velocity_wrong_length, "wrong_length"), (_effort_wrong_length, "wrong_length"),
    (_stamp_backwards, "stamp_not_increasing"),
])
def test_a_bad_sample_is_rejected_counted_answered_with_255_and_the_node_goes_on_unchanged(
        start_node, dev_model_path, dev_model, stream, bad_message: Callable, reason: str):
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=NO_STALE_MS)
    bad_at = len(stamps) // 2
    modes = []
    for index, (stamp, row) in enumerate(zip(stamps, positions, strict=True)):
        if index == bad_at:
            # in the middle of the stream, with the previous sample's stamp + a little: only the content is bad
            assert harness.send(bad_message(stamps[index - 1] + 1e-4, names, list(row))) == UNKNOWN_MODE
        modes.append(harness.send(joint_state(stamp, names, row)))

    assert modes == _expected_modes(dev_model, stamps, positions)  # as if the bad sample never came
    assert harness.spin_until(lambda: any(diagnostic_values(s).get(f"rejected_{reason}") == "1"
                                          for s in harness.probe.diagnostics))


def test_a_model_that_estimates_its_velocities_takes_the_nan_velocities_of_ros2_controls_broadcaster(
        start_node, dev_model_path, dev_model, stream):
    """joint_state_broadcaster sends NaN velocity and effort for a joint without those interfaces (position-only
    exoskeleton joints): a model that estimates its own velocities answers as if they were not there."""
    assert dev_model.velocity_source != "measured"
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    modes = []
    for stamp, row in zip(stamps, positions, strict=True):
        message = joint_state(stamp, names, row, velocities=[math.nan] * len(names))
        message.effort = [math.nan] * len(names)
        modes.append(harness.send(message))
    assert modes == _expected_modes(dev_model, stamps, positions)


def test_diagnostics_report_the_estimators_compute_time_within_the_callback_time(
        start_node, dev_model_path, stream):
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=NO_STALE_MS)
    sent_before = len(harness.probe.diagnostics)
    for stamp, row in zip(stamps[:200], positions[:200], strict=True):
        harness.send(joint_state(stamp, names, row))

    def timed() -> list[dict[str, str]]:
        return [values for values in map(diagnostic_values, harness.probe.diagnostics[sent_before:])
                if values["compute_p50_us"] != "nan"]

    assert harness.spin_until(lambda: bool(timed()))
    for values in timed():  # every sample's compute is a part of its callback
        assert 0 < float(values["compute_p50_us"]) <= float(values["callback_p50_us"])
        assert 0 < float(values["compute_p99_us"]) <= float(values["callback_p99_us"])


def test_a_joint_offset_after_training_is_reported_in_the_diagnostics_and_warned_of(
        start_node, dev_model_path, dev_recordings):
    """A left knee reading 30 degrees more than in training (an exoskeleton shifted on the leg): the diagnostics
    show the drift the estimator removes, and WARN once it passes 15 degrees, naming the joint."""
    joints = dev_recordings[1].window(20, 8).joints
    knee = joints.joint_names.index("left_knee")
    positions = joints.positions.copy()
    positions[:, knee] += math.radians(30.0)
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=NO_STALE_MS)
    for stamp, row in zip(joints.stamps, positions, strict=True):
        harness.send(joint_state(stamp, list(joints.joint_names), row))

    def warned() -> DiagnosticStatus | None:
        return next((s for s in reversed(harness.probe.diagnostics) if "left_knee offset drifted" in s.message), None)

    assert harness.spin_until(lambda: warned() is not None)
    drift = dict(item.split("=") for item in diagnostic_values(warned())["offset_drift_deg"].split())
    assert set(drift) == set(joints.joint_names)
    assert 15.0 < float(drift["left_knee"]) <= 31.0
    assert all(abs(float(value)) < 5.0 for name, value in drift.items() if name != "left_knee")


def test_a_gap_restarts_the_estimator_and_the_node_answers_like_the_estimator_on_the_same_stream(
        start_node, dev_model_path, dev_model, stream):
    stamps, names, positions = stream
    stamps = stamps.copy()
    stamps[len(stamps) // 2:] += 1.0  # one second without samples
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=NO_STALE_MS)
    modes = [harness.send(joint_state(stamp, names, row)) for stamp, row in zip(stamps, positions, strict=True)]

    assert modes == _expected_modes(dev_model, stamps, positions)
    assert modes[len(stamps) // 2] == UNKNOWN_MODE  # warming up again after the gap
    assert harness.spin_until(lambda: any(diagnostic_values(s).get("estimator_resets") == "1"
                                          for s in harness.probe.diagnostics))


def test_stale_input_gives_255_and_a_warning_then_the_node_answers_again(
        start_node, dev_model_path, dev_model, stream):
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=300)
    half = len(stamps) // 2
    modes = [harness.send(joint_state(s, names, row)) for s, row in zip(stamps[:half], positions[:half], strict=True)]
    assert modes[-1] != UNKNOWN_MODE
    answers = len(harness.probe.modes)

    assert harness.spin_until(lambda: len(harness.probe.modes) > answers)  # no sample in: 255 anyway
    assert harness.probe.modes[answers:] == [UNKNOWN_MODE]
    assert harness.spin_until(lambda: harness.probe.diagnostics[-1].message.startswith("stale")
                              if harness.probe.diagnostics else False)
    # the stream resumes with its own stamps (no gap in them): the estimator state carries on
    modes += [harness.send(joint_state(s, names, row)) for s, row in zip(stamps[half:], positions[half:], strict=True)]
    assert modes == _expected_modes(dev_model, stamps, positions)
    assert harness.spin_until(lambda: harness.probe.diagnostics[-1].message == "ok")


def test_waiting_for_the_first_sample_is_not_stale(start_node, dev_model_path, stream):
    """Before any data: no 255 (with its WARN log line) from the stale timer and OK diagnostics that say what
    the node waits for; staleness starts with the first sample."""
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=50)
    assert harness.spin_until(lambda: len(harness.probe.diagnostics) >= 5)
    assert harness.probe.modes == []
    assert all(s.level == DiagnosticStatus.OK and s.message == "waiting for the first JointState on /joint_states"
               for s in harness.probe.diagnostics)
    harness.send(joint_state(stamps[0], names, positions[0]))
    assert harness.spin_until(lambda: harness.probe.modes[-1:] == [UNKNOWN_MODE] and len(harness.probe.modes) == 2)
    assert harness.spin_until(lambda: harness.probe.diagnostics[-1].level == DiagnosticStatus.WARN)


def test_another_publishers_joint_state_on_the_topic_is_ignored_and_keeps_nothing_alive(
        start_node, dev_model_path, dev_model, stream):
    """A gripper's JointState between the leg's samples was rejected as `missing_joint` and answered with 255:
    a controller saw the leg lost at every one, and a leg sensor that died behind another publisher never went
    stale. A leg named otherwise than the model's joints looks the same: the diagnostics say what to set."""
    stamps, names, positions = stream
    harness = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=300)
    gripper = ["gripper_finger"]
    modes = []
    for stamp, row in zip(stamps, positions, strict=True):
        harness.probe.joint_states.publish(joint_state(stamp, gripper, [0.01]))  # delivered in order before the leg's
        modes.append(harness.send(joint_state(stamp, names, row)))
    assert modes == _expected_modes(dev_model, stamps, positions) and len(harness.probe.modes) == len(stamps)
    assert harness.spin_until(lambda: any(
        diagnostic_values(s)["ignored_other_joints"] == str(len(stamps)) and diagnostic_values(s)["rejected"] == "0"
        and diagnostic_values(s)["received"] == str(len(stamps)) for s in harness.probe.diagnostics))
    answers = len(harness.probe.modes)
    deadline = time.monotonic() + 5.0
    while len(harness.probe.modes) == answers and time.monotonic() < deadline:  # the leg is gone, the gripper not
        harness.probe.joint_states.publish(joint_state(stamps[-1] + 1.0, gripper, [0.01]))
        harness.spin_until(lambda: False, timeout_s=0.02)
    assert harness.probe.modes[answers:] == [UNKNOWN_MODE]  # stale
    assert harness.spin_until(lambda: harness.probe.diagnostics[-1].message.startswith("stale"))

    misnamed = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                          stale_timeout_ms=300)
    for stamp, row in zip(stamps[:20], positions[:20], strict=True):
        misnamed.probe.joint_states.publish(joint_state(stamp, ["hip_l", "knee_l", "hip_r", "knee_r"], row))
    assert misnamed.spin_until(lambda: any(
        s.level == DiagnosticStatus.WARN and "set joint_names" in s.message and diagnostic_values(s)[
            "ignored_other_joints"] == "20" for s in misnamed.probe.diagnostics))
    assert misnamed.probe.modes == []

    # joint_names set at run time to names the stream does not carry: stale, and the diagnostics say why
    swapped = start_node(model_path=str(dev_model_path), diagnostics_period_s=DIAGNOSTICS_PERIOD_S,
                         stale_timeout_ms=300)
    for stamp, row in zip(stamps[:20], positions[:20], strict=True):
        swapped.send(joint_state(stamp, names, row))
    renamed = swapped.set_parameters(joint_names=["hip_l", "knee_l", "hip_r", "knee_r"])
    assert all(result.successful for result in renamed)
    deadline = time.monotonic() + 5.0
    for stamp, row in zip(stamps[20:], positions[20:], strict=True):
        swapped.probe.joint_states.publish(joint_state(stamp, names, row))
        swapped.spin_until(lambda: False, timeout_s=0.01)
        if time.monotonic() > deadline or any(s.message.startswith("stale") and "set joint_names" in s.message
                                              for s in swapped.probe.diagnostics):
            break
    assert any(s.message.startswith("stale") and "set joint_names" in s.message for s in swapped.probe.diagnostics)


@pytest.fixture(scope="module")
def second_model_path(dev_recordings, tmp_path_factory) -> Path:
    """Another real model (trained on the post recording), to swap in at run time."""
    from ncd_ros.gait.training import GaitNCD

    path = tmp_path_factory.mktemp("models") / "post_5_25.npz"
    GaitNCD().fit(dev_recordings[1].window(5, 20)).model_.save(path)
    return path


def test_a_good_model_file_set_at_run_time_replaces_the_running_model(
        start_node, dev_model_path, second_model_path, stream):
    stamps, names, positions = stream
    second = GaitModel.load(second_model_path)
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    harness.send(joint_state(stamps[0], names, positions[0]))

    [result] = harness.set_parameters(model_path=str(second_model_path))

    assert result.successful, result.reason
    assert harness.node.get_parameter("mode_names").value == list(second.mode_names)
    modes = [harness.send(joint_state(s, names, row)) for s, row in zip(stamps[1:], positions[1:], strict=True)]
    assert modes == _expected_modes(second, stamps[1:], positions[1:])


@pytest.mark.parametrize("damage", ["truncated", "missing"])
def test_a_bad_model_file_set_at_run_time_is_refused_and_the_running_model_kept(
        start_node, dev_model_path, dev_model, stream, tmp_path, damage: str):
    stamps, names, positions = stream
    bad = tmp_path / "bad.npz"
    if damage == "truncated":
        data = Path(dev_model_path).read_bytes()
        bad.write_bytes(data[: len(data) // 2])
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    half = len(stamps) // 2
    modes = [harness.send(joint_state(s, names, row)) for s, row in zip(stamps[:half], positions[:half], strict=True)]

    [result] = harness.set_parameters(model_path=str(bad))

    assert not result.successful
    assert str(bad) in result.reason
    assert harness.node.get_parameter("model_path").value == str(dev_model_path)
    modes += [harness.send(joint_state(s, names, row)) for s, row in zip(stamps[half:], positions[half:], strict=True)]
    assert modes == _expected_modes(dev_model, stamps, positions)  # the estimator was not even restarted


def test_mode_names_is_read_only_and_names_the_models_modes(start_node, dev_model_path, dev_model):
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)

    [result] = harness.set_parameters(mode_names=["a", "b"])

    assert not result.successful
    assert harness.node.describe_parameter("mode_names").read_only
    assert harness.node.get_parameter("mode_names").value == list(dev_model.mode_names)


def test_out_of_range_parameters_are_refused(start_node, dev_model_path):
    harness = start_node(model_path=str(dev_model_path), stale_timeout_ms=NO_STALE_MS)
    results = harness.set_parameters(stale_timeout_ms=0, min_dwell_ms=5000.0)
    assert [r.successful for r in results] == [False, False]
    [renamed] = harness.set_parameters(joint_names=["only_one"])
    assert not renamed.successful and "joint_names" in renamed.reason
    # within the declared ranges, yet unusable: between -1 (the model's value) and 0, and a gap shorter than two
    # samples, which restarted the estimator at every sample (only 255 came out)
    results = harness.set_parameters(min_dwell_ms=-0.5, max_gap_ms=0.0)
    assert [r.successful for r in results] == [False, False] and "two samples" in results[1].reason
    assert harness.node.get_parameter("max_gap_ms").value == -1.0


def test_the_params_file_sets_every_declared_parameter_and_nothing_else():
    with open(REPO / "config" / "gait_phase.yaml") as stream:
        parameters = yaml.safe_load(stream)["/**"]["ros__parameters"]
    # mode_names comes from the model, and joint_names defaults to the model's (a comment in the file says how
    # to set it): a params file naming four joints refused every model trained on other joints
    assert set(parameters) == set(DESCRIPTORS) - {"mode_names", "joint_names"}


def test_the_node_refuses_to_start_without_a_usable_model_with_one_line_and_status_2(tmp_path):
    missing = tmp_path / "no_such_model.npz"
    result = subprocess.run(
        [sys.executable, "-m", "ncd_ros.ros.gait_phase_node", "--ros-args", "-p", f"model_path:={missing}"],
        cwd=REPO, capture_output=True, text=True, timeout=60)
    assert_one_line_exit_2(result, f"gait_phase_node: error: {missing}: No such file or directory")


def _bench_node(model: Path, recording: Path, *options: str) -> tuple[dict, str]:
    """The report, and the progress lines."""
    result = subprocess.run(
        [sys.executable, "-m", "ncd_ros.cli", "bench-node", "--model", str(model), "--recording", str(recording),
         "--json", *options], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "ncd bench-node: measuring: " in result.stderr  # progress on stderr, the JSON alone on stdout
    return json.loads(result.stdout), result.stderr


@pytest.mark.parametrize("baseline", [False, True])
def test_bench_node_sends_a_real_recording_to_the_node_process_and_counts_what_comes_back(
        dev_model, walking_dir, tmp_path, baseline):
    """The node's model names its joints otherwise than the recording: ``--joint-names`` maps them (the node
    computes only on samples it accepts, so a measured compute time shows they fitted)."""
    model = tmp_path / "renamed.npz"
    replace(dev_model, joint_names=("hip_l", "knee_l", "hip_r", "knee_r")).save(model)
    report, progress = _bench_node(model, walking_dir / "moore2015_s15_pre.csv", "--joint-names", *JOINT_NAMES,
                                   "--rate", "200", "--seconds", "1", "--no-ramp",
                                   *(["--baseline"] if baseline else []))
    assert report["node"] == ("bench_relay" if baseline else "gait_phase_node")
    # the model is at 100 Hz: its modes at 200 Hz mean nothing (the relay has none)
    assert ("warning: --rate 200 Hz: the data is at 200 Hz but the model was trained at 100 Hz" in progress) != baseline
    assert (report["compute_us"] is None) == baseline  # the relay computes nothing
    assert report["callback_us"]["p50"] > 0
    assert report["sent"] == 200
    assert report["received"] + report["lost"] == report["sent"]
    assert 0 < report["node_received"] <= report["sent"]
    assert (report["latency_us"] is None) == (report["lost"] > 0)
    assert report["ramp"] == []
    text = "\n".join(bench_lines(report))
    assert not re.search(r"None|[{}\[\]]", text), text  # no Python containers or None in the text report
    assert " us" in text and " MB" in text and "no ramp run" in text


def test_bench_node_refuses_a_recording_that_does_not_fit_before_starting_any_process(dev_model_path, walking_dir,
                                                                                       tmp_path):
    """Degrees were sent and rejected by the node sample by sample (exit 0, "lost 0"); joints the recording does
    not have ended in a traceback."""
    from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv

    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    degrees = tmp_path / "degrees.csv"
    write_walking_csv(WalkingTable(degrees, replace(table.joints, positions=np.degrees(table.joints.positions)),
                                   table.force, None), degrees)
    for recording, options, words in (
            (degrees, (), ("look like degrees", "multiply by pi/180")),
            (walking_dir / "moore2015_s15_pre.csv", ("--joint-names", "hip_l", "knee_l", "hip_r", "knee_r"),
             ("no joint hip_l, knee_l, hip_r, knee_r", "its joints: left_hip")),
            (walking_dir / "moore2015_s15_pre.csv", ("--joint-names", "left_hip"), ("the model needs 4 joints",))):
        result = ncd_here("bench-node", "--model", dev_model_path, "--recording", recording, "--seconds", 1,
                          "--no-ramp", *options)
        assert_one_line_exit_2(result, *words)  # one line: not even the "starting the node" progress line


def _children(pid: int) -> list[int]:
    return [int(child) for task in Path(f"/proc/{pid}/task").iterdir()
            for child in (task / "children").read_text().split()]


def test_ctrl_c_in_bench_node_is_one_line_and_no_traceback_from_any_of_its_processes(dev_model_path, walking_dir):
    """Ctrl-C reaches the whole process group: bench, node and publisher. Sent while the publisher waits for
    the node (or sends), it used to print a KeyboardInterrupt traceback from the publisher process."""
    bench = subprocess.Popen(
        [sys.executable, "-m", "ncd_ros.cli", "bench-node", "--model", str(dev_model_path), "--recording",
         str(walking_dir / "moore2015_s15_pre.csv"), "--seconds", "20", "--no-ramp"],
        cwd=REPO, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while len(_children(bench.pid)) < 3 and time.monotonic() < deadline:  # node, spawn tracker, publisher
        time.sleep(0.05)
    time.sleep(0.5)
    os.killpg(bench.pid, signal.SIGINT)
    _, stderr = bench.communicate(timeout=60)
    assert bench.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == "ncd bench-node: interrupted"


@pytest.mark.benchmark
def test_bench_node_at_500_hz_for_20_s_with_the_rate_ramp(dev_model_path, walking_dir):
    report, _ = _bench_node(dev_model_path, walking_dir / "moore2015_s15_pre.csv", "--rate", "500", "--seconds", "20")
    print(json.dumps(report, indent=2))
    assert report["sent"] == 500 * 20


@pytest.mark.parametrize("count", [1, 2, 7, 500, 8192])
def test_diagnostics_percentiles_are_numpys_over_the_most_recent_durations(count):
    from ncd_ros.ros.runtime import recent_percentiles_us

    durations = np.random.default_rng(count).integers(1_000, 5_000_000, size=count + 100).tolist()
    expected = np.percentile(durations[-count:], [50, 99]) / 1000.0
    np.testing.assert_allclose(recent_percentiles_us(durations, count), expected, rtol=1e-12)
    assert all(math.isnan(value) for value in recent_percentiles_us(durations, 0))


def test_the_node_spin_freezes_the_start_up_objects_out_of_the_collectors_way():
    """A full collection over the node's start-up objects blocked the executor for 15-23 ms."""
    import gc

    from ncd_ros.ros.runtime import freeze_startup_objects

    try:
        freeze_startup_objects()
        assert gc.get_freeze_count() > 1000
    finally:
        gc.unfreeze()
