"""The peer detectors: causal, better than chance on the real walking data, and clear about bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import JointSeries, Recording
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.benchmark import score
from ncd_ros.evaluation.peers.hmm import GaussianHMMEvents
from ncd_ros.evaluation.peers.kinematic import KinematicRules
from ncd_ros.evaluation.peers.oscillator import AdaptiveOscillator, AdaptiveOscillatorPhase, OscillatorState
from ncd_ros.evaluation.peers.supervised import SupervisedContact
from ncd_ros.vocabulary import EVENT_NAMES

PEERS = (KinematicRules, AdaptiveOscillatorPhase, GaussianHMMEvents, SupervisedContact)


@pytest.fixture(scope="module")
def pre(walking_dir) -> Recording:
    return load_recording(walking_dir / "moore2015_s15_pre.csv")


@pytest.fixture(scope="module")
def fitted(pre) -> dict[type, object]:
    """Every peer fitted once on protocol A's training window [5, 25) s."""
    return {peer: peer().fit(pre.window(5.0, 20.0)) for peer in PEERS}


def with_future_replaced(recording: Recording, cut_s: float) -> Recording:
    """The same recording whose joint samples after ``cut_s`` (relative) are replaced by a time-reversed copy."""
    joints = recording.joints
    positions = joints.positions.copy()
    future = joints.stamps >= joints.stamps[0] + cut_s
    positions[future] = positions[future][::-1] + 0.1
    return Recording(JointSeries(joints.stamps, joints.joint_names, positions), recording.truth, recording.source)


@pytest.mark.parametrize("peer", PEERS, ids=lambda peer: peer.__name__)
def test_output_up_to_a_time_does_not_depend_on_later_samples(peer, pre, fitted):
    recording = pre.window(0.0, 35.0)
    cut = recording.start_time + 30.0
    original = fitted[peer].detect(recording)
    altered = fitted[peer].detect(with_future_replaced(recording, 30.0))
    before = [event for event in original if event.stamp < cut]
    assert before, "the peer emitted nothing before the cut: the test would prove nothing"
    assert [event for event in altered if event.stamp < cut] == before
    assert [event for event in altered if event.stamp >= cut] != [event for event in original if event.stamp >= cut]


@pytest.mark.parametrize("peer", PEERS, ids=lambda peer: peer.__name__)
def test_peer_finds_every_event_far_better_than_chance_on_held_out_walking(peer, pre, fitted):
    """A detector firing once a stride at random would match ~2 x 150 ms / 1.3 s ~ 23 % with ~75 ms MAE."""
    detector = fitted[peer]
    assert set(detector.event_names_) == set(EVENT_NAMES)
    report = score(detector.detect(pre), pre, 25.0, detector.event_names_, 0.150)
    for name, figures in report["events"].items():
        assert figures["truth"] >= 20, name
        assert figures["matched"] >= 0.8 * figures["truth"], (name, figures)
        assert figures["false_positives"] <= 0.2 * figures["truth"], (name, figures)
        assert figures["offset_ms_mae"] < 40.0, (name, figures)


@pytest.mark.parametrize("peer", PEERS, ids=lambda peer: peer.__name__)
def test_training_window_without_contact_truth_is_a_clear_error(peer, pre):
    blind = Recording(pre.joints, None, "blind.csv")
    with pytest.raises(InputDataError, match=r"blind\.csv: no contact truth"):
        peer().fit(blind.window(5.0, 20.0))


def test_missing_joint_is_named(pre):
    joints = pre.joints
    renamed = JointSeries(joints.stamps, ("left_hip", "left_knee", "right_hip", "r_knee"), joints.positions)
    with pytest.raises(InputDataError, match="right_knee"):
        KinematicRules().fit(Recording(renamed, pre.truth, pre.source).window(5.0, 20.0))


def test_adaptive_oscillator_locks_onto_the_frequency_of_a_periodic_signal():
    """Started 30 % off, the oscillator's frequency converges to that of a two-harmonic 'hip angle'."""
    stamps = np.arange(0.0, 40.0, 0.01)
    omega = 2 * np.pi / 1.2
    signal = 0.3 + 0.25 * np.sin(omega * stamps) + 0.05 * np.sin(2 * omega * stamps + 0.7)
    start = OscillatorState((0.0, 0.0, 0.0), 0.7 * omega, 0.0, (0.1, 0.0, 0.0))
    phase, state = AdaptiveOscillator().run(stamps, signal, start)
    assert state.omega == pytest.approx(omega, rel=0.02)
    assert state.offset == pytest.approx(0.3, abs=0.02)
    late = stamps > 30.0
    assert np.median(np.diff(phase[late]) / np.diff(stamps[late])) == pytest.approx(omega, rel=0.02)
