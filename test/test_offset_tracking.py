"""The joint-offset tracker: the same numbers sample by sample and in batches, and a model that keeps its events
when the joint angles' offsets change after training (a slipped marker, an exoskeleton put on again)."""

from dataclasses import replace

import numpy as np

from ncd_ros.data.recording import Recording
from ncd_ros.evaluation.evaluation import evaluate
from ncd_ros.gait.estimator import StreamingEstimator
from ncd_ros.gait.features import OffsetTracker

TEN_DEGREES = np.radians(10.0)


def test_step_and_batch_give_the_same_numbers_in_any_chunks(dev_recordings):
    positions = dev_recordings[1].window(0, 20).joints.positions
    reference = positions[:500].mean(axis=0).tolist()
    one_by_one = OffsetTracker.with_time_constant(reference, 100.0, 4.0)
    chunked = OffsetTracker.with_time_constant(reference, 100.0, 4.0)
    stepped = np.array([one_by_one.step(row) for row in positions.tolist()])
    batched = np.concatenate([chunked.batch(part) for part in np.split(positions, [1, 333, 334, 1500])])
    np.testing.assert_array_equal(stepped, batched)
    assert one_by_one.drift == chunked.drift
    assert not np.array_equal(stepped, positions)  # it does change the angles


def test_a_time_constant_of_zero_leaves_the_angles_as_measured(dev_recordings):
    positions = dev_recordings[1].window(0, 5).joints.positions
    tracker = OffsetTracker.with_time_constant([0.0] * 4, 100.0, 0.0)
    np.testing.assert_array_equal(tracker.batch(positions), positions)
    assert tracker.step(positions[0].tolist()) == positions[0].tolist() and tracker.drift == [0.0] * 4


def shifted(recording: Recording, radians: float) -> Recording:
    joints = recording.joints
    return replace(recording, joints=replace(joints, positions=joints.positions + radians))


def worst_miss_rate(report: dict) -> float:
    return max(event["false_negatives"] / event["truth"] for event in report["events"].values())


def test_an_offset_after_training_is_tracked_and_the_events_kept(dev_model, dev_recordings):
    """+10 degrees on every joint of the test recording: the tracker finds it within the first 25 s and the
    events of [25 s, end) are found as without it; the same model with the tracker off misses most of them."""
    offset = shifted(dev_recordings[0], TEN_DEGREES)
    tracked = evaluate(dev_model, offset, start=25).report
    assert worst_miss_rate(tracked) <= 0.05
    assert max(e["false_positives"] for e in tracked["events"].values()) <= 1
    untracked = evaluate(replace(dev_model, offset_time_constant_s=0.0), offset, start=25).report
    assert worst_miss_rate(untracked) > 0.5

    estimator = StreamingEstimator(dev_model)
    joints = offset.window(0, 25).joints
    estimator.feed(joints.stamps, joints.positions)
    np.testing.assert_allclose(estimator.offset_drift, [TEN_DEGREES] * 4, atol=np.radians(1.5))
