"""The causal estimator: streaming == batch (also its plain-float arithmetic), no look-ahead, typed rejection of bad
samples, resets on gaps."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ncd_ros.data.resample import stretch_table
from ncd_ros.data.walking_csv import read_walking_table
from ncd_ros.evaluation.evaluation import evaluate
from ncd_ros.gait.estimator import (
    UNKNOWN_MODE,
    VOTE_WINDOW_S,
    Ballot,
    InvalidSample,
    ModeFilter,
    StreamingEstimator,
    crossing_time,
)
from ncd_ros.gait.features import causal_velocities, state_vector, window_slope
from ncd_ros.gait.model import Channel, PowerIndicator, Transition
from ncd_ros.gait.training import GaitNCD
from ncd_ros.method.basis import Basis
from ncd_ros.vocabulary import Event


def stream(estimator: StreamingEstimator, stamps, positions):
    modes, events = [], []
    for stamp, row in zip(stamps, positions, strict=True):
        out = estimator.update(float(stamp), row)
        modes.append(out.mode)
        events.extend(out.events)
    return np.array(modes), events


def assert_same_events(a, b, atol=1e-9):
    """The same events from the two paths: names and stamps exactly, times up to rounding (the sub-sample
    switch times come from plain-float and numpy velocities, which differ in the last bits)."""
    assert [(e.name, e.stamp) for e in a] == [(e.name, e.stamp) for e in b]
    np.testing.assert_allclose([e.time for e in a], [e.time for e in b], rtol=0, atol=atol)


def test_streaming_and_batch_give_identical_modes_and_events(dev_model, dev_recordings):
    joints = dev_recordings[1].window(0, 20).joints
    batch = StreamingEstimator(dev_model).run(joints.stamps, joints.positions)
    modes, events = stream(StreamingEstimator(dev_model), joints.stamps, joints.positions)
    np.testing.assert_array_equal(modes, batch.modes)
    assert_same_events(events, batch.events)
    assert len(events) > 40 and (modes != UNKNOWN_MODE).mean() > 0.99


@pytest.mark.parametrize("chunk", [1, 7, 250, 4096])
def test_feeding_chunks_gives_exactly_the_whole_run(dev_model, dev_recordings, chunk):
    """Long recordings are estimated chunk by chunk: same modes and events whatever the chunk size, gaps included."""
    joints = dev_recordings[0].window(0, 60).joints
    stamps = joints.stamps.copy()
    stamps[2000:] += 0.5  # a gap: the estimator restarts there, in mid-chunk or at a chunk boundary
    whole = StreamingEstimator(dev_model).run(stamps, joints.positions)
    estimator = StreamingEstimator(dev_model)
    parts = [estimator.feed(stamps[i:i + chunk], joints.positions[i:i + chunk]) for i in range(0, len(stamps), chunk)]
    np.testing.assert_array_equal(np.concatenate([part.modes for part in parts]), whole.modes)
    assert [event for part in parts for event in part.events] == whole.events
    assert len(whole.events) > 100


def test_feeding_rejects_a_chunk_that_goes_back_in_time(dev_model, dev_recordings):
    joints = dev_recordings[0].window(0, 5).joints
    estimator = StreamingEstimator(dev_model)
    estimator.feed(joints.stamps[:100], joints.positions[:100])
    with pytest.raises(InvalidSample, match="row 100 "):
        estimator.feed(joints.stamps[50:150], joints.positions[50:150])


def test_no_look_ahead_output_up_to_t_ignores_the_future(dev_model, dev_recordings):
    joints = dev_recordings[0].window(0, 15).joints
    full = StreamingEstimator(dev_model).run(joints.stamps, joints.positions)
    cut = 900
    altered = joints.positions.copy()
    altered[cut:] = altered[cut:][::-1]  # a different future
    other = StreamingEstimator(dev_model).run(joints.stamps, altered)
    np.testing.assert_array_equal(full.modes[:cut], other.modes[:cut])
    before = joints.stamps[cut]
    assert [e for e in full.events if e.stamp < before] == [e for e in other.events if e.stamp < before]


@pytest.mark.parametrize("bad, reason", [
    ((0.0, "nan"), "non_finite"),
    ((0.0, "inf"), "non_finite"),
    ((0.0, "short"), "wrong_length"),
    ((0.0, "glitch"), "out_of_range"),
    ((-0.005, "ok"), "stamp_not_increasing"),
])
def test_bad_samples_are_rejected_with_a_reason_and_leave_the_estimator_untouched(
        dev_model, dev_recordings, bad, reason):
    joints = dev_recordings[1].window(0, 6).joints
    half = len(joints) // 2
    clean = StreamingEstimator(dev_model)
    clean_modes, clean_events = stream(clean, joints.stamps, joints.positions)
    estimator = StreamingEstimator(dev_model)
    stream(estimator, joints.stamps[:half], joints.positions[:half])
    stamp_shift, kind = bad
    row = joints.positions[half].copy()
    row = {"nan": np.where(np.arange(4) == 1, np.nan, row), "inf": np.where(np.arange(4) == 2, np.inf, row),
           "short": row[:3], "glitch": np.where(np.arange(4) == 0, 1e300, row), "ok": row}[kind]
    with pytest.raises(InvalidSample) as raised:
        estimator.update(float(joints.stamps[half - 1] + stamp_shift), row)
    assert raised.value.reason == reason
    modes, events = stream(estimator, joints.stamps[half:], joints.positions[half:])
    np.testing.assert_array_equal(modes, clean_modes[half:])
    assert events == [e for e in clean_events if e.stamp >= joints.stamps[half]]


def test_a_gap_resets_the_estimator_and_it_recovers(dev_model, dev_recordings):
    joints = dev_recordings[1].window(0, 10).joints
    stamps = joints.stamps.copy()
    stamps[500:] += 1.0  # one second without samples
    estimator = StreamingEstimator(dev_model, max_gap_s=0.1)
    outputs = [estimator.update(float(t), q) for t, q in zip(stamps, joints.positions, strict=True)]
    assert outputs[500].reset and outputs[500].mode == UNKNOWN_MODE
    batch = StreamingEstimator(dev_model, max_gap_s=0.1).run(stamps, joints.positions)
    np.testing.assert_array_equal([o.mode for o in outputs], batch.modes)
    assert_same_events([event for o in outputs for event in o.events], batch.events)  # the clock restarts too
    assert all(o.mode != UNKNOWN_MODE for o in outputs[500 + dev_model.velocity_taps:])


def test_one_stray_stamp_far_ahead_costs_a_restart_not_the_samples_after_it(dev_model, dev_recordings):
    """The samples after a stray stamp (+1000 s) were all rejected as not increasing until the old time base had
    run on for max_gap_s (0.1 s: 10 samples here), then the estimator restarted again; now the first of them is
    that time base at once. A real jump that the stream goes on from is unchanged (a restart, then on)."""
    joints = dev_recordings[1].window(0, 10).joints
    stamps = joints.stamps.copy()
    stray = 500
    stamps[stray] += 1000.0
    estimator = StreamingEstimator(dev_model, max_gap_s=0.1)
    outputs = []
    for stamp, row in zip(stamps, joints.positions, strict=True):
        outputs.append(estimator.update(float(stamp), row))  # nothing is rejected: InvalidSample would raise
    assert outputs[stray].reset and outputs[stray + 1].reset
    back = stray + 1 + dev_model.velocity_taps - 1  # the first sample with a full velocity window again
    assert all(o.mode == UNKNOWN_MODE for o in outputs[stray:back])
    assert all(o.mode != UNKNOWN_MODE for o in outputs[back:])
    # as if the stray sample were a gap of a second: the same modes after it
    gap = np.concatenate([joints.stamps[:stray], joints.stamps[stray + 1:] + 1.0])
    positions = np.delete(joints.positions, stray, axis=0)
    clean = StreamingEstimator(dev_model, max_gap_s=0.1)
    modes = [clean.update(float(t), q).mode for t, q in zip(gap, positions, strict=True)]
    assert [o.mode for o in outputs[stray + 1:]] == modes[stray:]


def test_an_offset_follows_the_stride_within_a_factor_of_one_and_a_half():
    transition = Transition(0, 0, 1, "left_heel_strike", offset_s=0.1, period_s=1.0)
    assert transition.event_time(5.0, None) == pytest.approx(5.1)  # no previous switch: the training offset
    assert transition.event_time(5.0, 0.8) == pytest.approx(5.08)
    assert transition.event_time(5.0, 1.25) == pytest.approx(5.125)
    assert transition.event_time(5.0, 2.0) == pytest.approx(5.1)  # a missed switch in between: training offset
    assert transition.event_time(5.0, 0.5) == pytest.approx(5.1)  # a spurious one
    assert Transition(0, 0, 1, "x", offset_s=0.1).event_time(5.0, 0.8) == pytest.approx(5.1)  # no period: constant


def test_stride_scaled_offsets_keep_the_timing_when_the_cadence_changes(walking_dir):
    """Trained at the recorded cadence, tested on the same walk 25 % slower: where transitions anticipate their
    events by tens of ms (van der Zee: 30-90 ms), offsets that follow each transition's recurrence keep the events
    on time; constant ones arrive early by a quarter of the anticipation."""
    table = read_walking_table(walking_dir / "vanderzee2022_p10_t3.csv")
    model = GaitNCD().fit(table.recording().window(5, 20)).model_
    slow = stretch_table(table, 1.25).recording()
    constant = replace(model, transitions=tuple(replace(t, period_s=0.0) for t in model.transitions),
                       voter_transitions=tuple(replace(t, period_s=0.0) for t in model.voter_transitions))
    maes = []
    for candidate in (model, constant):
        report = evaluate(candidate, slow, start=25.0 * 1.25).report
        maes.append(np.mean([score["offset_ms_mae"] for score in report["events"].values()]))
    assert maes[0] < maes[1] - 5.0, maes


@settings(max_examples=200, deadline=None)
@given(raw=st.lists(st.integers(0, 3), min_size=1, max_size=80), dwell=st.integers(1, 4),
       extra=st.integers(0, 4), edges=st.sets(st.tuples(st.integers(0, 3), st.integers(0, 3))))
def test_mode_filter_by_runs_equals_the_sample_by_sample_filter(raw, dwell, extra, edges):
    sample_filter = ModeFilter(dwell, dwell + extra, edges)
    committed, switches = [], []
    for index, mode in enumerate(raw):
        switch = sample_filter.step(index, mode)
        if switch is not None:
            switches.append(switch)
        committed.append(sample_filter.mode)
    run_committed, run_switches = ModeFilter(dwell, dwell + extra, edges).run(np.array(raw))
    assert run_committed.tolist() == committed
    assert run_switches == switches


# --- the per-sample arithmetic: plain floats, the same numbers as the vectorised path ---------------------------
def real_states(recording, taps: int) -> np.ndarray:
    joints = recording.joints
    velocities = causal_velocities(joints.stamps, joints.positions, taps)
    return state_vector(joints.positions, velocities)[taps - 1:]


@pytest.mark.parametrize("spec", ["constant+linear", "constant+linear+quadratic:squares", "linear+cubic:squares"])
def test_the_power_indicator_scores_equal_the_standardised_lift(spec):
    rng = np.random.default_rng(3)
    lift = Basis.from_spec(spec, 4)
    mean, scale = rng.normal(size=4), rng.uniform(0.2, 3.0, size=4)
    weights, bias = rng.normal(size=(5, lift.n_features)), rng.normal(size=5)
    folded = PowerIndicator.fold(lift.powers(), mean, scale, weights, bias)
    x = rng.normal(size=(200, 4)) * 2
    expected = lift.transform((x - mean) / scale) @ weights.T + bias
    np.testing.assert_allclose(folded.features(x) @ folded.matrix + folded.offset, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("spec", ["constant+linear+quadratic", "linear+trig"])
def test_lifts_that_are_not_powers_of_single_inputs_keep_the_standardised_path(spec):
    assert Basis.from_spec(spec, 3).powers() is None


@pytest.mark.parametrize("spec", ["constant+linear+quadratic:squares", "linear+cubic:squares"])
def test_one_sample_mode_equals_the_batch_modes_on_real_states(dev_model, dev_recordings, spec):
    """Every sample of 20 s of walking, and states so large that their powers overflow (NaN scores)."""
    states = real_states(dev_recordings[1].window(0, 20), dev_model.velocity_taps)
    lift = Basis.from_spec(spec, states.shape[1])
    rng = np.random.default_rng(4)
    channel = Channel("all", (0, 1, 2, 3), spec, states.mean(axis=0), states.std(axis=0),
                      rng.normal(size=(6, lift.n_features)), rng.normal(size=6))
    states[100:110, :3] = 1e200
    with np.errstate(over="ignore", invalid="ignore"):
        batch = channel.modes(states)
    assert len(set(batch.tolist())) > 2  # the states visit several modes
    assert [channel.mode(row) for row in states.tolist()] == batch.tolist()


@pytest.mark.parametrize("positions", [[[0.1, 0.2]] * 4, [None, 0.1, 0.2, 0.3], 0.5, ["a", "b", "c", "d"]])
def test_values_that_are_not_joint_numbers_are_rejected_as_wrong_length(dev_model, positions):
    with pytest.raises(InvalidSample) as raised:
        StreamingEstimator(dev_model).update(1.0, positions)
    assert raised.value.reason == "wrong_length"


@pytest.mark.parametrize("stamp", [None, "abc", 1j, np.array([1.0, 2.0])])
def test_a_stamp_that_is_not_a_number_is_rejected_as_non_finite(dev_model, stamp):
    with pytest.raises(InvalidSample) as raised:
        StreamingEstimator(dev_model).update(stamp, [0.1, 0.2, 0.3, 0.4])
    assert raised.value.reason == "non_finite"


def test_the_batch_path_rejects_a_position_no_joint_reaches_naming_its_row(dev_model, dev_recordings):
    joints = dev_recordings[0].window(0, 5).joints
    positions = joints.positions.copy()
    positions[120, 2] = 7.0  # beyond a full turn
    with pytest.raises(InvalidSample, match="row 120:") as raised:
        StreamingEstimator(dev_model).run(joints.stamps, positions)
    assert raised.value.reason == "out_of_range"


def test_velocities_a_model_does_not_read_are_not_checked_on_either_path(dev_model, dev_recordings):
    """ros2_control's joint_state_broadcaster sends NaN for a joint without a velocity interface: a model that
    estimates its velocities from the positions gives the modes it gives without them, on both paths."""
    assert dev_model.velocity_source != "measured"
    joints = dev_recordings[0].window(0, 5).joints
    unread = np.full_like(joints.positions, np.nan)
    without = StreamingEstimator(dev_model).run(joints.stamps, joints.positions).modes
    np.testing.assert_array_equal(StreamingEstimator(dev_model).run(joints.stamps, joints.positions, unread).modes,
                                  without)
    estimator = StreamingEstimator(dev_model)
    streamed = [estimator.update(float(stamp), row, velocity).mode
                for stamp, row, velocity in zip(joints.stamps, joints.positions, unread, strict=True)]
    np.testing.assert_array_equal(streamed, without)


def test_window_slope_equals_the_vectorised_slope_even_on_epoch_stamps(dev_recordings):
    joints = dev_recordings[0].window(0, 5).joints
    taps = 5
    for offset in (0.0, 1.7e9):
        stamps = joints.stamps + offset
        windows = causal_velocities(stamps, joints.positions, taps)[taps - 1:]
        one_by_one = [window_slope(stamps[i - taps:i].tolist(), joints.positions[i - taps:i].tolist())
                      for i in range(taps, len(stamps) + 1)]
        np.testing.assert_allclose(one_by_one, windows, rtol=1e-9, atol=1e-9)


def test_streaming_and_batch_agree_on_epoch_stamps(dev_model, dev_recordings):
    """ROS stamps are seconds since 1970: the velocity windows must not lose their precision to the offset."""
    joints = dev_recordings[1].window(0, 20).joints
    stamps = joints.stamps + 1.7e9
    batch = StreamingEstimator(dev_model).run(stamps, joints.positions)
    modes, events = stream(StreamingEstimator(dev_model), stamps, joints.positions)
    np.testing.assert_array_equal(modes, batch.modes)
    assert_same_events(events, batch.events, atol=1e-6)
    np.testing.assert_array_equal(modes, StreamingEstimator(dev_model).run(joints.stamps, joints.positions).modes)


def test_a_switch_is_timed_where_the_indicator_margin_crosses_zero():
    """Mode 1 scores the joint angle, mode 0 scores zero: from -1 to +3 between two samples 10 ms apart, the
    margin crosses a quarter of the way, 2.5 ms after the first."""
    channel = Channel("c", (0,), "constant+linear", np.zeros(2), np.ones(2), np.array([[0.0, 0.0, 0.0],
                                                                                        [0.0, 1.0, 0.0]]), np.zeros(2))
    assert channel.mode([-1.0, 0.0]) == 0 and channel.mode([3.0, 0.0]) == 1
    assert crossing_time(channel, 0, 1, 1.0, [-1.0, 0.0], 1.01, [3.0, 0.0]) == pytest.approx(1.0025)
    assert crossing_time(channel, 0, 1, 1.0, [1.0, 0.0], 1.01, [3.0, 0.0]) == 1.01  # no crossing in between


def test_a_majority_of_votes_emits_one_event_at_the_mean_of_its_votes():
    ballot = Ballot({"left_heel_strike": 3})
    votes = [((0, 0, 1), 1.000, 1.01), ((1, 0, 1), 1.020, 1.02), ((2, 2, 0), 0.990, 1.03), ((3, 0, 1), 1.010, 1.04),
             ((4, 1, 2), 1.005, 1.05)]
    out = [ballot.vote(voter, Event("left_heel_strike", time, stamp)) for voter, time, stamp in votes]
    assert [event is None for event in out] == [True, True, False, True, True]  # the third decides, the rest join
    assert out[2].name == "left_heel_strike" and out[2].stamp == 1.03  # emitted at the deciding vote
    assert out[2].time == pytest.approx((1.000 + 1.020 + 0.990) / 3)


def test_votes_apart_or_from_the_same_transition_do_not_make_a_majority():
    ballot = Ballot({"left_toe_off": 2})
    first = ballot.vote((0, 0, 1), Event("left_toe_off", 2.0, 2.0))
    repeated = ballot.vote((0, 0, 1), Event("left_toe_off", 2.01, 2.01))  # one transition counts once per event
    apart = ballot.vote((1, 0, 1), Event("left_toe_off", 2.0 + 1.5 * VOTE_WINDOW_S, 2.1))  # another event's time
    assert first is None and repeated is None and apart is None
    decided = ballot.vote((1, 0, 1), Event("left_toe_off", 2.005, 2.2))
    assert decided is not None and decided.time == pytest.approx(2.0025)
    ballot.reset()
    assert ballot.vote((2, 0, 1), Event("left_toe_off", 2.006, 2.3)) is None  # reset: the group is gone


def test_an_event_one_transition_names_passes_straight_through():
    ballot = Ballot({"left_heel_strike": 3})
    event = Event("left1->left2", 1.0, 1.0)
    assert ballot.vote((0, 1, 2), event) is event
    assert Ballot({"left_heel_strike": 1}).vote((0, 0, 1), Event("left_heel_strike", 1.0, 1.0)) is not None


def test_the_default_model_votes_on_each_event_and_the_node_path_agrees(dev_model, dev_recordings):
    """Trained with truth, each event is named by five transitions (the chosen channel's and four voters'), and a
    majority decides; streaming and batch emit the same events (the Ballot counts in the same order)."""
    assert dev_model.voters and set(dev_model.votes_needed.values()) == {3}
    joints = dev_recordings[1].joints  # Moore post
    stamps, positions = joints.stamps[:2000], joints.positions[:2000]
    _, streamed = stream(StreamingEstimator(dev_model), stamps, positions)
    batch = StreamingEstimator(dev_model).run(stamps, positions)
    assert_same_events(streamed, batch.events)
    named = [e for e in batch.events if e.name in dev_model.votes_needed]
    assert len(named) > 40  # about 15 strides of four events
    lone = replace(dev_model, voters=(), voter_transitions=())
    assert {e.name for e in named} == {e.name for e in StreamingEstimator(lone).run(stamps, positions).events
                                       if e.name in dev_model.votes_needed}
