"""The gait model on the real dev recordings: Protocols A and B, determinism, and clear refusals."""

import numpy as np
import pytest

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import JointSeries, Recording
from ncd_ros.data.resample import resample_table
from ncd_ros.data.walking_csv import read_walking_table
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.evaluation import evaluate, name_after_the_fact
from ncd_ros.gait.estimator import UNKNOWN_MODE
from ncd_ros.gait.metrics import calibrated_offset, match_events
from ncd_ros.gait.training import GaitNCD
from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S, EVENT_NAMES

# The acceptance figures, per event and side: rates of false positives / negatives, offset MAE, delay p95.
MAX_RATE, MAX_MAE_MS, MAX_DELAY_P95_MS = 0.02, 15.0, 20.0


def assert_meets_acceptance(report: dict) -> None:
    assert set(report["events"]) == set(EVENT_NAMES)
    for name, score in report["events"].items():
        assert score["emitted"], name
        assert score["truth"] >= 20, name
        assert score["false_positives"] / score["truth"] <= MAX_RATE, (name, score)
        assert score["false_negatives"] / score["truth"] <= MAX_RATE, (name, score)
        assert score["offset_ms_mae"] <= MAX_MAE_MS, (name, score)
        assert score["delay_ms_p95"] <= MAX_DELAY_P95_MS, (name, score)


def test_protocol_a_held_out_end_of_the_training_file(dev_model, dev_recordings):
    assert_meets_acceptance(evaluate(dev_model, dev_recordings[0], start=25.0).report)


def test_protocol_b_the_same_model_on_the_other_file(dev_model, dev_recordings):
    assert_meets_acceptance(evaluate(dev_model, dev_recordings[1]).report)


def test_the_same_method_at_150_hz(walking_dir):
    """No per-rate setting: the rate-independent search holds on the recording resampled to 150 Hz."""
    pre = resample_table(read_walking_table(walking_dir / "moore2015_s15_pre.csv"), 150.0).recording()
    model = GaitNCD().fit(pre.window(5, 20)).model_
    assert round(model.sample_rate_hz) == 150
    assert_meets_acceptance(evaluate(model, pre, start=25.0).report)


def test_training_is_deterministic_and_predict_gives_the_modes_evaluate_scores(dev_recordings, dev_model):
    estimator = GaitNCD().fit(dev_recordings[0].window(5, 20))
    assert estimator.model_.model_id == dev_model.model_id
    post = dev_recordings[1].window(0, 20)
    modes = estimator.predict(post)
    assert modes.shape == post.joints.stamps.shape
    # 255 only while the first velocity window and dwell fill, then one of the model's combined modes
    known = np.flatnonzero(modes != UNKNOWN_MODE)
    assert 0 < known[0] < 10 and np.all(modes[known[0]:] != UNKNOWN_MODE)
    assert set(modes[known].tolist()) == set(range(dev_model.n_modes))
    np.testing.assert_array_equal(modes, evaluate(dev_model, post).output.modes)


def test_training_names_every_event_once_with_its_offset(dev_model, dev_recordings):
    named = [t for t in dev_model.transitions if t.event]
    assert sorted(t.event for t in named) == sorted(EVENT_NAMES)
    strides = np.diff(dev_recordings[0].window(5, 20).truth.events["left_heel_strike"])
    assert all(abs(t.offset_s) < 0.5 * np.median(strides) for t in named)


@pytest.mark.parametrize("name", ["moore2015_s15_pre", "moore2015_s15_post", "vanderzee2022_p10_t3"])
def test_offsets_leave_no_bias_on_the_training_window(walking_dir, name):
    """Scored on its own training window, every named event's median emitted error is within a quarter of a sample
    of zero, also for a transition that anticipates its event by more than the scoring tolerance and for an event
    fused from the first votes to arrive (their mean was off by up to 2.6 ms before the fused events were
    re-centred; what is left is the warm start here against training's cold one)."""
    recording = load_recording(walking_dir / f"{name}.csv")
    model = GaitNCD().fit(recording.window(5, 20)).model_
    emitted = evaluate(model, recording, start=5.0, end=25.0).output.events
    truth = recording.window(5, 20).truth.events
    assert set(model.training["recentred_ms"]) == {event for event in model.event_names if event in truth}
    for event in model.event_names:
        if event not in truth:
            continue
        times = np.array([e.time for e in emitted if e.name == event and 5.0 <= e.time < 25.0])
        pairs = match_events(times, truth[event], DEFAULT_TOLERANCE_S)
        assert len(pairs) >= 0.9 * len(truth[event]), (event, len(pairs))
        median = np.median([times[e] - truth[event][t] for e, t in pairs])
        assert abs(median) <= 0.25 / model.sample_rate_hz, (event, median)


def test_calibrated_offset_is_not_clipped_by_the_tolerance():
    """Switches 160 ms (+- 20 ms) before their events: a median over the pairs within 150 ms of the raw switch
    times alone would come out about 17 ms short; re-centring finds the full offset."""
    rng = np.random.default_rng(0)
    truth = np.arange(40) * 1.0 + 0.5
    switches = truth - 0.16 + rng.uniform(-0.02, 0.02, truth.size)
    clipped = np.median([truth[t] - switches[e] for e, t in match_events(switches, truth, 0.15)])
    assert clipped < 0.150
    offset = calibrated_offset(switches, truth, 0.15)
    assert offset == pytest.approx(np.median(truth - switches), abs=1e-9)
    assert calibrated_offset(switches, truth + 0.5, 0.15) is None  # nothing within the tolerance: no offset


def test_without_truth_transitions_keep_generic_names_or_configured_ones(dev_recordings):
    window = dev_recordings[0].window(5, 20)
    blind = Recording(window.joints, None, "no-truth")
    model = GaitNCD(bases=("constant+linear",), windows_s=(0.08,), cluster_fractions=(0.02,)).fit(blind).model_
    assert not any(t.event for t in model.transitions)
    assert all("->" in name for name in model.event_names)
    first = model.event_names[0]
    named = GaitNCD(bases=("constant+linear",), windows_s=(0.08,), cluster_fractions=(0.02,),
                    transition_names={first: "left_heel_strike"}).fit(blind).model_
    assert "left_heel_strike" in named.event_names


def test_presets_fix_the_decomposition(dev_recordings):
    model = GaitNCD(preset="2-mode").fit(dev_recordings[0].window(5, 20)).model_
    assert [c.name for c in model.channels] == ["left", "right"]
    assert all(c.n_modes == 2 for c in model.channels)


def test_a_robots_own_joint_names_give_the_same_per_leg_channels(dev_recordings):
    """Only ``left_*`` / ``right_*`` names made per-leg channels: a robot's ``l_hip_flexion`` gave an all-joint model
    without a word, and ``--preset 2-mode`` an error, though the names say the leg as plainly."""
    from dataclasses import replace

    window = dev_recordings[0].window(5, 20)
    robot = ("l_hip_flexion", "L-Knee", "hip_r", "RIGHT_knee")
    renamed = Recording(replace(window.joints, joint_names=robot), window.truth, "robot")
    own, theirs = (GaitNCD(preset="2-mode").fit(recording) for recording in (window, renamed))
    assert [c.name for c in theirs.model_.channels] == ["left", "right"] and theirs.scopes_ == ("legs",)
    assert theirs.model_.joint_names == robot
    assert [c.joint_indices for c in theirs.model_.channels] == [c.joint_indices for c in own.model_.channels]
    assert theirs.model_.transitions == own.model_.transitions
    unsided = Recording(replace(window.joints, joint_names=("j1", "j2", "j3", "j4")), window.truth, "numbered")
    with pytest.raises(InputDataError, match=r"needs both legs' joints, each name saying its leg"):
        GaitNCD(preset="2-mode").fit(unsided)
    assert GaitNCD(bases=("constant+linear",), windows_s=(0.08,), cluster_fractions=(0.02,)).fit(
        unsided).scopes_ == ("joint",)


def test_joint_names_no_model_file_can_hold_are_refused_before_training(dev_recordings):
    """A bag naming its joints with 300 characters trained, exit 0, into a model file every loader refused."""
    from dataclasses import replace

    window = dev_recordings[0].window(5, 20)
    long_names = tuple(f"{name}_{'x' * 300}" for name in window.joints.joint_names)
    renamed = Recording(replace(window.joints, joint_names=long_names), window.truth, "long")
    with pytest.raises(InputDataError, match=r"long: a model holds at most 64 joints with printable names of up to "
                                             r"256 characters, got 4 joints, 'left_hip_xxx.* among them too long"):
        GaitNCD().fit(renamed)


@pytest.mark.parametrize(("name", "side"), [("left_hip", "left"), ("l_hip_flexion", "left"), ("hip_R", "right"),
                                            ("right-knee", "right"), ("LeftHip", None), ("lr_hip", None),
                                            ("l_r_knee", None), ("knee", None), ("hipl", None)])
def test_the_leg_a_joint_name_says(name, side):
    from ncd_ros.vocabulary import joint_side

    assert joint_side(name) == side


def test_clear_errors_for_short_standing_and_dead_joint_windows(dev_recordings):
    pre = dev_recordings[0]
    with pytest.raises(InputDataError, match="shorter than one analysis window"):
        GaitNCD().fit(pre.window(5, 0.05))
    joints = pre.window(5, 20).joints
    rng = np.random.default_rng(0)
    standing = JointSeries(joints.stamps, joints.joint_names,
                           joints.positions[:1] + rng.normal(scale=1e-4, size=joints.positions.shape))
    with pytest.raises(InputDataError, match="barely move"):
        GaitNCD().fit(Recording(standing, None, "standing"))
    dead = joints.positions.copy()
    dead[:, 2] = np.nan
    with pytest.raises(InputDataError, match=r"right_hip.*no finite"):
        GaitNCD().fit(Recording(JointSeries(joints.stamps, joints.joint_names, dead), None, "dead"))


@pytest.mark.parametrize("name", ["moore2015_s15_pre", "vanderzee2022_p10_t3"])
def test_without_truth_the_cycle_chooses_a_decomposition_that_marks_every_event(walking_dir, name):
    """Trained blind, named after the fact from the training window's truth: every event has its transition."""
    recording = load_recording(walking_dir / f"{name}.csv")
    window = recording.window(5, 20)
    model = GaitNCD().fit(Recording(window.joints, None, "blind")).model_
    assert model.training["criterion"] == "cycle regularity (no contact truth)"
    assert "recentred_ms" not in model.training  # nothing to centre on
    assert [c.name for c in model.channels] == ["left", "right"]  # a leg's own channel names its events
    report = evaluate(name_after_the_fact(model, window), recording, start=25.0).report
    for event, score in report["events"].items():
        assert score["emitted"], event
        assert score["false_positives"] <= 0.05 * score["truth"], (event, score)
        assert score["false_negatives"] <= 0.05 * score["truth"], (event, score)
        assert score["offset_ms_mae"] <= 20.0, (event, score)


def test_naming_after_the_fact_needs_truth(dev_model, dev_recordings):
    with pytest.raises(InputDataError, match="no contact truth"):
        name_after_the_fact(dev_model, Recording(dev_recordings[0].joints, None, "blind"))
