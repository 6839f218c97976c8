"""The gait model on the real dev recordings: the issue's Protocols A and B, determinism, and clear refusals."""

import numpy as np
import pytest

from ncd_ros.data.recording import JointSeries, Recording
from ncd_ros.data.resample import resample_table
from ncd_ros.data.walking_csv import read_walking_table
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.evaluation import evaluate
from ncd_ros.gait.training import GaitNCD
from ncd_ros.vocabulary import EVENT_NAMES

# The acceptance, per event and side: rates of false positives / negatives, offset MAE, delay p95.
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


def test_training_is_deterministic(dev_recordings, dev_model):
    again = GaitNCD().fit(dev_recordings[0].window(5, 20)).model_
    assert again.model_id == dev_model.model_id


def test_training_names_every_event_once_with_its_offset(dev_model):
    named = [t for t in dev_model.transitions if t.event]
    assert sorted(t.event for t in named) == sorted(EVENT_NAMES)
    assert all(abs(t.offset_s) < 0.15 for t in named)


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
