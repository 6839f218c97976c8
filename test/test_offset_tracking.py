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
    """A gap and a stretch at ten times the rate inside: those samples are corrected but not learned from."""
    joints = dev_recordings[1].window(0, 20).joints
    stamps, positions = joints.stamps.copy(), joints.positions
    stamps[700:] += 0.5
    stamps[1200:1300] = stamps[1200] + np.arange(100) * 0.001
    stamps[1300:] += stamps[1299] + 0.01 - stamps[1300]
    steps = np.diff(stamps, prepend=np.nan)
    reference = positions[:500].mean(axis=0).tolist()
    one_by_one, chunked = OffsetTracker(reference, 100.0, 4.0), OffsetTracker(reference, 100.0, 4.0)
    stepped = np.array([one_by_one.step(row, None if i == 0 else float(steps[i]))
                        for i, row in enumerate(positions.tolist())])
    cuts = [1, 333, 334, 700, 1250, 1500]
    parts = zip(np.split(positions, cuts), np.split(steps, cuts), strict=True)
    batched = np.concatenate([chunked.batch(rows, row_steps) for rows, row_steps in parts])
    np.testing.assert_array_equal(stepped, batched)
    assert one_by_one.drift == chunked.drift
    drift = positions - stepped
    np.testing.assert_allclose(drift[700], drift[699], rtol=0, atol=1e-12)  # the sample after the gap: held
    np.testing.assert_allclose(drift[1201:1300], drift[[1200] * 99], rtol=0, atol=1e-12)  # 1 kHz: held
    assert np.abs(drift[1400] - drift[1300]).max() > 1e-6  # learning again at the model's rate


def test_a_time_constant_of_zero_leaves_the_angles_as_measured(dev_recordings):
    joints = dev_recordings[1].window(0, 5).joints
    tracker = OffsetTracker([0.0] * 4, 100.0, 0.0)
    np.testing.assert_array_equal(tracker.batch(joints.positions, np.diff(joints.stamps, prepend=np.nan)),
                                  joints.positions)
    assert tracker.step(joints.positions[1].tolist(), 0.01) == joints.positions[1].tolist()
    assert tracker.drift == [0.0] * 4


def shifted(recording: Recording, radians: float) -> Recording:
    joints = recording.joints
    return replace(recording, joints=replace(joints, positions=joints.positions + radians))


def worst_miss_rate(report: dict) -> float:
    return max(event["false_negatives"] / event["truth"] for event in report["events"].values())


def test_an_offset_after_training_is_tracked_and_the_events_kept(dev_model, dev_recordings):
    """+10 degrees on every joint of the test recording: the tracker finds it within the first 25 s and the
    events of [25 s, end) are found as without it; the same model with the tracker off misses more than a quarter
    of some event (11 of 24 on an AMD EPYC machine, over half on an Intel Xeon one: the model's last bits depend on
    the CPU, docs/results.md "On another machine")."""
    offset = shifted(dev_recordings[0], TEN_DEGREES)
    tracked = evaluate(dev_model, offset, start=25).report
    assert worst_miss_rate(tracked) <= 0.05
    assert max(e["false_positives"] for e in tracked["events"].values()) <= 1
    untracked = evaluate(replace(dev_model, offset_time_constant_s=0.0), offset, start=25).report
    assert worst_miss_rate(untracked) > 0.25

    estimator = StreamingEstimator(dev_model)
    joints = offset.window(0, 25).joints
    estimator.feed(joints.stamps, joints.positions)
    np.testing.assert_allclose(estimator.offset_drift, [TEN_DEGREES] * 4, atol=np.radians(1.5))


def test_a_gap_in_the_stream_keeps_the_tracked_offsets(dev_model, dev_recordings):
    """+10 degrees after training and 0.3 s of messages lost at 30 s: the estimator restarts its filters on the
    gap but keeps the offsets it tracked (starting them again from the training window's cost the next seconds'
    events), in the batch path and sample by sample alike."""
    offset = shifted(dev_recordings[0], TEN_DEGREES)
    joints = offset.joints
    kept = ~((joints.stamps >= 30.0) & (joints.stamps < 30.3))
    gapped = replace(offset, joints=replace(joints, stamps=joints.stamps[kept], positions=joints.positions[kept]))
    before = gapped.window(0, 30).joints
    batch, stepped = StreamingEstimator(dev_model), StreamingEstimator(dev_model)
    batch.feed(before.stamps, before.positions)
    for stamp, row in zip(before.stamps.tolist(), before.positions.tolist(), strict=True):
        stepped.update(stamp, row)
    drift = batch.offset_drift
    np.testing.assert_allclose(drift, [TEN_DEGREES] * 4, atol=np.radians(1.5))
    after = gapped.window(30, 0.5).joints  # the first sample after the gap (30.3 s), which is not learned from
    batch.feed(after.stamps[:1], after.positions[:1])
    assert stepped.update(float(after.stamps[0]), after.positions[0].tolist()).reset
    for estimator in (batch, stepped):
        np.testing.assert_allclose(estimator.offset_drift, drift, rtol=0, atol=1e-12)
    report = evaluate(dev_model, gapped, start=30.3).report
    assert worst_miss_rate(report) == 0
    assert max(e["false_positives"] for e in report["events"].values()) == 0
