"""The continuous gait phase (ncd_ros.gait.phase): exact on periodic gait, never jumping within a stride, unknown until
it can be known, scored around the circle, and within a few percent of the contact-truth phase on real walking."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ncd_ros.evaluation.evaluation import evaluate, score_phase
from ncd_ros.evaluation.peers.oscillator import AdaptiveOscillatorPhase
from ncd_ros.gait.forecast import EventForecaster
from ncd_ros.gait.phase import GaitPhase, PhaseError, StridePhases, phase_error, stride_phases, truth_phase
from ncd_ros.vocabulary import Event

NAMES = ("left_heel_strike", "left_toe_off", "right_heel_strike", "right_toe_off")
DELAYS = {"left_heel_strike": 0.0, "right_toe_off": 0.1, "left_toe_off": 0.62, "right_heel_strike": 0.5}


def periodic_events(stride_s: float = 1.0, strides: int = 8, commit_delay_s: float = 0.03) -> list[Event]:
    """Both legs' events of a perfectly periodic gait, each committed ``commit_delay_s`` after it happened."""
    events = [Event(name, k * stride_s + delay * stride_s, k * stride_s + delay * stride_s + commit_delay_s)
              for k in range(strides) for name, delay in DELAYS.items()]
    return sorted(events, key=lambda event: event.stamp)


@pytest.mark.parametrize("commit_delay_s", [-0.02, 0.03])
def test_periodic_gait_gives_the_truth_phase_once_the_stride_is_known(commit_delay_s: float):
    """Exact when heel strikes are announced ahead (as NCD's are); a heel strike committed late holds the phase
    at 1 until it comes, so the error is at most that delay as a share of the stride, around the circle."""
    stamps = np.arange(0.0, 8.0, 0.01)
    phases = stride_phases(stamps, periodic_events(commit_delay_s=commit_delay_s), NAMES)
    known = stamps >= 3.0  # two strides of delays seen
    for side, first in (("left", 0.0), ("right", 0.5)):
        truth = truth_phase(stamps, np.arange(8.0) + first)
        scored = known & np.isfinite(truth)
        error = (phases[side][scored] - truth[scored] + 0.5) % 1.0 - 0.5
        assert np.abs(error).max() <= max(0.0, commit_delay_s) + 1e-9
    assert np.isnan(phases["left"][stamps < 0.9]).all()  # no stride estimate yet: unknown, not a guess


def test_a_forecast_change_within_a_stride_bends_the_ramp_instead_of_jumping():
    """The stride slows down: each new event moves the forecast of the next heel strike; the phase stays
    continuous and rising within each stride and reaches 1 at the heel strike."""
    events, t = [], 0.0
    for k in range(10):
        stride = 1.0 + 0.04 * k
        # announced 20 ms ahead, as NCD's heel strikes are: each stride's wrap is at its true heel strike
        events += [Event(name, t + delay * stride, t + delay * stride - 0.02) for name, delay in DELAYS.items()]
        t += stride
    stamps = np.arange(0.0, t, 0.005)
    left = stride_phases(stamps, events, NAMES)["left"]
    heel_strikes = np.array(sorted(e.time for e in events if e.name == "left_heel_strike"))
    stride_index = np.searchsorted(heel_strikes, stamps, side="right")
    for k in range(3, 9):
        inside = (stride_index == k) & np.isfinite(left)
        steps = np.diff(left[inside])
        assert (steps >= 0).all() and steps.max() < 0.02  # rising, and no step larger than the ramp's own
    truth = truth_phase(stamps, heel_strikes)
    later = stamps > 4.0
    assert phase_error(left[later], truth[later])["rmse_pct"] < 5.0


def test_a_heel_strike_announced_ahead_starts_the_stride_at_its_time_not_at_its_announcement():
    phase = GaitPhase()
    forecasts = {"left_heel_strike": 2.0}
    for name, time in (("left_heel_strike", 0.0), ("left_heel_strike", 1.0)):
        phase.observe(name, time)
    assert phase.update(1.5, forecasts)[0] == pytest.approx(0.5)
    phase.observe("left_heel_strike", 2.0)  # announced at 1.9 for 2.0
    assert phase.update(1.9, forecasts)[0] == pytest.approx(0.9)
    assert phase.update(2.1, {"left_heel_strike": 3.0})[0] == pytest.approx(0.1)


def test_an_overdue_heel_strike_holds_the_phase_at_one_and_reset_makes_it_unknown():
    phase = GaitPhase()
    phase.observe("left_heel_strike", 0.0)
    assert phase.update(0.5, {"left_heel_strike": 1.0})[0] == pytest.approx(0.5)
    assert phase.update(1.3, {"left_heel_strike": 1.0})[0] == 1.0
    assert math.isnan(phase.update(1.3, {"left_heel_strike": 1.0})[1])  # no right heel strike seen
    phase.reset()
    assert math.isnan(phase.update(1.4, {"left_heel_strike": 2.0})[0])


def test_a_gap_resets_the_phase_like_the_nodes_estimator_restart():
    stamps = np.concatenate([np.arange(0.0, 4.0, 0.01), np.arange(6.0, 7.0, 0.01)])
    events = [e for e in periodic_events() if e.stamp < 4.0]
    left = stride_phases(stamps, events, NAMES, max_gap_s=0.1)["left"]
    assert np.isfinite(left[(stamps > 3.0) & (stamps < 4.0)]).all()
    assert np.isnan(left[stamps >= 6.0]).all()


def test_the_error_is_taken_around_the_circle_and_counts_coverage():
    truth = np.array([0.01, 0.5, 0.99, np.nan])
    estimate = np.array([0.99, 0.5, np.nan, 0.3])
    score = phase_error(estimate, truth)
    assert score["rmse_pct"] == pytest.approx(100 * math.sqrt(0.02 ** 2 / 2), abs=0.01)
    assert score["samples"] == 2 and score["coverage"] == pytest.approx(2 / 3, abs=1e-4)


def test_truth_phase_is_defined_only_between_two_true_heel_strikes():
    phase = truth_phase(np.array([0.5, 1.0, 1.5, 3.5, 4.5]), np.array([1.0, 2.0, 4.0]))
    np.testing.assert_allclose(phase, [np.nan, 0.0, 0.5, 0.75, np.nan])


def test_on_real_walking_the_phase_is_within_two_percent_of_the_truth_phase_and_beats_the_oscillator(
        dev_model, dev_recordings):
    """Protocol A on the pre recording: the node's phase, as ``ncd evaluate`` reports it, against the truth
    phase; the benchmark's adaptive oscillator, fitted on the same window, as the reference."""
    pre = dev_recordings[0]
    report = evaluate(dev_model, pre, start=25.0).report["phase"]
    oscillator = AdaptiveOscillatorPhase().fit(pre.window(5, 20))
    peer = score_phase(oscillator.stride_phase(pre), pre.joints.stamps, pre, pre.window(25.0))
    for side in ("left", "right"):
        assert report[side]["coverage"] == 1.0 and report[side]["samples"] > 2500
        assert report[side]["rmse_pct"] < 2.0
        assert report[side]["rmse_pct"] < peer[side]["rmse_pct"]


def node_phases(stamps: np.ndarray, events: list[Event], max_gap_s: float = math.inf) -> np.ndarray:
    """The node's callback, sample by sample: reset on a gap, observe the events committed at the sample, then
    ``GaitPhase.update`` with that sample's forecasts."""
    forecaster, phase = EventForecaster(NAMES), GaitPhase()
    ordered = sorted(events, key=lambda event: event.stamp)
    rows, next_event, previous = [], 0, None
    for stamp in stamps.tolist():
        if previous is not None and stamp - previous > max_gap_s:
            forecaster.reset()
            phase.reset()
        previous = stamp
        while next_event < len(ordered) and ordered[next_event].stamp <= stamp:
            forecaster.observe(ordered[next_event].name, ordered[next_event].time)
            phase.observe(ordered[next_event].name, ordered[next_event].time)
            next_event += 1
        rows.append(phase.update(stamp, forecaster.forecast(stamp)))
    return np.array(rows)


def slowing_events(strides: int = 10, ahead_s: float = 0.02) -> list[Event]:
    events, t = [], 0.0
    for k in range(strides):
        stride = 1.0 + 0.04 * k
        events += [Event(name, t + delay * stride, t + delay * stride - ahead_s) for name, delay in DELAYS.items()]
        t += stride
    return events


@pytest.mark.parametrize("case", ["late", "ahead", "slowing", "gap", "jittered"])
@pytest.mark.parametrize("chunk", [None, 1, 37, 1000])
def test_the_batch_phase_equals_the_nodes_sample_by_sample_phase_bit_for_bit(case: str, chunk: int | None):
    """``StridePhases.feed`` computes the runs between changes at once: it must give exactly the floats of the
    node's per-sample ``GaitPhase.update``, whole or fed in chunks of any size."""
    rng = np.random.default_rng(0)
    stamps, max_gap_s = np.arange(0.0, 12.0, 0.002), math.inf
    events = {"late": periodic_events(strides=12, commit_delay_s=0.03),
              "ahead": periodic_events(strides=12, commit_delay_s=-0.02),
              "slowing": slowing_events(), "gap": periodic_events(strides=12),
              "jittered": periodic_events(strides=12)}[case]
    if case == "gap":
        stamps, max_gap_s = stamps[(stamps < 4.0) | (stamps > 6.0)], 0.1
        events = [event for event in events if not 4.0 <= event.stamp <= 6.0]
    if case == "jittered":  # stamps off the grid, events committed at some sample's stamp
        stamps = np.sort(stamps + rng.uniform(0.0, 0.0019, stamps.size))
        events = [Event(e.name, e.time, float(stamps[np.searchsorted(stamps, e.stamp)])) for e in events]
    expected = node_phases(stamps, events, max_gap_s)
    phaser = StridePhases(NAMES, max_gap_s=max_gap_s)
    size = len(stamps) if chunk is None else chunk
    pieces = []
    committed_at = np.searchsorted(stamps, [event.stamp for event in events])  # the sample that observes it
    for begin in range(0, len(stamps), size):
        part = stamps[begin:begin + size]
        pieces.append(phaser.feed(part, [event for event, row in zip(events, committed_at, strict=True)
                                         if begin <= row < begin + size]))
    phases = np.concatenate(pieces)
    assert np.isfinite(phases).sum() > len(stamps)  # both sides known most of the time: the test has teeth
    np.testing.assert_array_equal(phases, expected)


def test_the_phase_error_summed_piece_by_piece_equals_the_whole_array_score(dev_model, dev_recordings):
    """``PhaseError`` over chunks of a real recording's phase gives the report of ``phase_error`` over it whole."""
    pre = dev_recordings[0]
    estimate = evaluate(dev_model, pre).phases["left"]
    truth = truth_phase(pre.joints.stamps, pre.truth.events["left_heel_strike"])
    whole = phase_error(estimate, truth)
    for size in (1, 97, 5000):
        error = PhaseError()
        for begin in range(0, len(truth), size):
            error.add(estimate[begin:begin + size], truth[begin:begin + size])
        assert error.result() == whole
    assert whole["samples"] > 2500 and whole["rmse_pct"] > 0.0
