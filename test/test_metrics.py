"""The scorer on hand-made event lists whose answers are worked out by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ncd_ros.gait.metrics import evaluation_report, match_events, score_events, truth_errors, worst_scores
from ncd_ros.vocabulary import Event

CONTRACT_KEYS = {"emitted", "truth", "matched", "false_positives", "false_negatives", "offset_ms_mean",
                 "offset_ms_std", "offset_ms_mae", "delay_ms_mean", "delay_ms_p95"}
HS = "left_heel_strike"


def events(times, name=HS, lag=0.0):
    return [Event(name, t, t + lag) for t in times]


def score(emitted, truth_times, start=0.0, end=100.0, tolerance_s=0.150, **kwargs):
    return score_events(emitted, {HS: np.array(truth_times)}, start=start, end=end, tolerance_s=tolerance_s,
                        **kwargs)[HS]


def test_perfect_detection_has_no_errors_and_zero_offset():
    result = score(events([1.0, 2.0, 3.0]), [1.0, 2.0, 3.0])
    assert set(result) >= CONTRACT_KEYS
    assert (result["truth"], result["matched"], result["false_positives"], result["false_negatives"]) == (3, 3, 0, 0)
    assert result["offset_ms_mean"] == 0.0
    assert result["false_positive_rate"] == 0.0


def test_offsets_and_delays_follow_time_and_stamp():
    # offsets -10, -20, 0 ms (time - truth); the sample stamps come 20 ms after the estimated times.
    emitted = [Event(HS, 0.99, 1.01), Event(HS, 1.98, 2.0), Event(HS, 3.0, 3.02)]
    result = score(emitted, [1.0, 2.0, 3.0])
    assert result["offset_ms_mean"] == pytest.approx(-10.0)
    assert result["offset_ms_std"] == pytest.approx(math.sqrt(200 / 3))
    assert result["offset_ms_mae"] == pytest.approx(10.0)
    # delays 10, 0, 20 ms: mean 10, p95 by linear interpolation between 10 and 20 at 0.9 -> 19
    assert result["delay_ms_mean"] == pytest.approx(10.0)
    assert result["delay_ms_p95"] == pytest.approx(19.0)


def test_two_candidates_for_one_truth_event_give_one_match_and_one_false_positive():
    result = score([Event(HS, 1.05, 1.05), Event(HS, 0.98, 0.98)], [1.0])
    assert (result["matched"], result["false_positives"], result["false_negatives"]) == (1, 1, 0)
    assert result["offset_ms_mean"] == pytest.approx(-20.0)  # the closer candidate is the match
    assert result["false_positive_rate"] == 1.0


def test_matching_is_optimal_where_greedy_nearest_would_lose_a_match():
    # 1.12 is nearest to truth 1.2, but only as the partner of 1.0 can both emitted events be matched.
    pairs = match_events(np.array([1.12, 1.33]), np.array([1.0, 1.2]), 0.15)
    assert sorted(pairs) == [(0, 0), (1, 1)]
    result = score(events([1.12, 1.33]), [1.0, 1.2])
    assert (result["matched"], result["false_positives"], result["false_negatives"]) == (2, 0, 0)


def test_tolerance_is_inclusive_and_beyond_it_nothing_matches():
    result = score(events([1.125, 3.25]), [1.0, 3.0], tolerance_s=0.125)
    assert (result["matched"], result["false_positives"], result["false_negatives"]) == (1, 1, 1)


def test_window_edges():
    start, end = 10.0, 20.0
    truth = [9.95, 10.0, 15.0, 19.99, 20.0]
    emitted = events([
        10.02,   # matches truth 10.0 -> a match (the least total |dt| with the next one)
        9.99,    # before the window, matches truth 9.95 (outside) -> neither
        16.0,    # in the window, no truth near -> false positive
        20.05,   # after the window but matches truth 19.99 -> a match
        20.02,   # matches truth 20.0, which is outside [start, end) -> neither
        25.0,    # outside, unmatched -> ignored
    ])
    result = score(emitted, truth, start=start, end=end)
    assert result["truth"] == 3  # 10.0, 15.0, 19.99
    assert result["matched"] == 2
    assert result["false_positives"] == 1
    assert result["false_negatives"] == 1  # 15.0
    # per truth event of the window, paired the same way: 10.0 by 10.02, 15.0 missed, 19.99 by 20.05
    errors = truth_errors(emitted, {HS: np.array(truth)}, start=start, end=end, tolerance_s=0.150)[HS]
    assert [None if e is None else round(e, 6) for e in errors] == [20.0, None, 60.0]


def test_event_type_the_model_never_names():
    truth = {HS: np.array([1.0, 2.0]), "right_toe_off": np.array([1.5])}
    result = score_events(events([1.0, 2.0]), truth, start=0.0, end=10.0)
    assert result[HS]["emitted"] is True
    toe_off = result["right_toe_off"]
    assert toe_off["emitted"] is False
    assert (toe_off["matched"], toe_off["false_negatives"], toe_off["offset_ms_mean"]) == (0, 1, None)
    named = score_events([], truth, start=0.0, end=10.0, model_events=["right_toe_off"])
    assert named["right_toe_off"]["emitted"] is True
    assert named[HS]["emitted"] is False


def test_events_of_other_names_never_count_for_this_one():
    emitted = [Event("right_heel_strike", 1.0, 1.0), Event("stance->swing", 2.0, 2.0), Event(HS, 3.0, 3.0)]
    result = score(emitted, [1.0, 3.0])
    assert (result["matched"], result["false_positives"], result["false_negatives"]) == (1, 0, 1)


def test_evaluation_report_is_the_documented_json_object():
    truth = {HS: np.array([1.0, 2.0]), "left_toe_off": np.array([1.6])}
    emitted = [*events([1.01, 2.0]), Event("a->b", 1.3, 1.3)]
    report = evaluation_report(model="m.npz", bag="walk", samples=500, duration_s=5.0, n_modes=2,
                               emitted=emitted, truth=truth, start=0.0, end=5.0, tolerance_s=0.15)
    decoded = json.loads(json.dumps(report))
    assert decoded["tolerance_ms"] == pytest.approx(150.0)
    assert set(decoded["events"]) == {HS, "left_toe_off"}
    assert decoded["events"][HS]["matched"] == 2
    assert decoded["events"]["left_toe_off"]["emitted"] is False
    assert decoded["other_events"] == 1
    assert {"model", "bag", "samples", "duration_s", "n_modes"} <= set(decoded)


@settings(max_examples=200, deadline=None)
@given(emitted=st.lists(st.floats(0, 20), max_size=40), truth=st.lists(st.floats(0, 20), max_size=40),
       tolerance=st.floats(0.01, 1.0))
def test_matching_by_stretches_is_as_good_as_one_dense_assignment(emitted, truth, tolerance):
    """The matcher solves each stretch between gaps > tolerance alone: same pair count and total |dt| as one
    assignment over every event (pairs may differ only where two matchings tie exactly)."""
    from scipy.optimize import linear_sum_assignment

    emitted, truth = np.array(emitted), np.array(truth)
    pairs = match_events(emitted, truth, tolerance)
    assert len({e for e, _ in pairs}) == len(pairs) == len({t for _, t in pairs})
    assert all(abs(emitted[e] - truth[t]) <= tolerance for e, t in pairs)
    if emitted.size and truth.size:
        distance = np.abs(emitted[:, None] - truth[None, :])
        feasible = distance <= tolerance
        bonus = (min(emitted.size, truth.size) + 1) * (tolerance + 1.0)
        rows, cols = linear_sum_assignment(np.where(feasible, distance - bonus, 0.0))
        dense = [(r, c) for r, c in zip(rows, cols, strict=True) if feasible[r, c]]
    else:
        dense = []
    assert len(pairs) == len(dense)
    assert sum(abs(emitted[e] - truth[t]) for e, t in pairs) == pytest.approx(
        sum(abs(emitted[e] - truth[t]) for e, t in dense), abs=1e-9)


@settings(max_examples=300, deadline=None)
@given(values=st.lists(st.floats(-1e4, 1e4), min_size=1, max_size=60))
def test_the_delay_p95_is_numpys_percentile_to_the_last_bit(values):
    """The scorer's own 95th percentile (numpy's costs a fifth of the training search) changes no figure."""
    from ncd_ros.gait.metrics import _percentile_95

    assert _percentile_95(np.array(values)) == float(np.percentile(values, 95))


def test_worst_scores_takes_the_worst_event_and_counts_an_unmatched_one_as_infinite():
    """A real MAE of 0.0 is 0.0 (a script's ``or inf`` made it inf); an event without truth is not a case."""
    def score(truth, fp, fn, mae, p95):
        return {"truth": truth, "false_positives": fp, "false_negatives": fn, "offset_ms_mae": mae,
                "delay_ms_p95": p95}

    figures = worst_scores([score(20, 1, 0, 0.0, -5.0), score(10, 0, 2, 4.5, 9.0), score(0, 3, 0, None, None)])
    assert figures == {"fp_pct": 5.0, "fn_pct": 20.0, "mae_ms": 4.5, "delay_p95_ms": 9.0, "errors": 3, "events": 30}
    assert worst_scores([score(20, 0, 0, 0.0, 1.0)])["mae_ms"] == 0.0
    unmatched = worst_scores([score(20, 0, 20, None, None), score(10, 0, 0, 3.0, 2.0)])
    assert math.isinf(unmatched["mae_ms"]) and math.isinf(unmatched["delay_p95_ms"])
    with pytest.raises(ValueError, match="no event with truth"):
        worst_scores([score(0, 1, 0, None, None)])


def test_an_event_at_the_window_start_whose_truth_is_just_before_it_is_not_a_false_positive():
    """The report's truth is the whole recording's, so the scorer's edge rule applies: ``ncd evaluate`` (and the
    benchmark) cut the truth to the window before, and a right event 11 ms after its truth event, which fell 6 ms
    before the window, was counted a false positive (van der Zee at 500 Hz: 1 of 25 left toe-offs)."""
    from ncd_ros.data.recording import ContactTruth, JointSeries, Recording
    from ncd_ros.evaluation.evaluation import score_window

    stamps = np.arange(0.0, 40.0, 0.01)
    truth_times = np.array([9.0, 19.994, 29.0])
    recording = Recording(JointSeries(stamps, ("left_hip",), np.zeros((stamps.size, 1))),
                          ContactTruth({}, {HS: truth_times}), "test")
    scored = recording.window(20.0)
    report = score_window(events([9.01, 20.005, 29.01, 35.0]), recording, scored)["events"][HS]
    assert (report["truth"], report["matched"], report["false_positives"], report["false_negatives"]) == (1, 1, 1, 0)
    assert report["offset_ms_mae"] == pytest.approx(10.0)  # 29.01 against 29.0; 20.005 is neither
