"""EventForecaster: exact on periodic gait, closer than the stride-period forecast when the stride drifts,
announced events and resets handled; forecast_errors scores what a controller would have seen."""

from __future__ import annotations

import numpy as np
import pytest

from ncd_ros.gait.forecast import EventForecaster, forecast_errors
from ncd_ros.vocabulary import Event

# one stride of a walking pattern: event -> phase within the stride (fraction of the period)
PHASES = {"left_heel_strike": 0.0, "right_toe_off": 0.1, "right_heel_strike": 0.5, "left_toe_off": 0.6}


def _gait_events(periods: np.ndarray) -> list[Event]:
    """Events of consecutive strides with the given periods, each at its phase of its stride."""
    starts = np.concatenate([[0.0], np.cumsum(periods)[:-1]])
    events = [Event(name, start + phase * period, start + phase * period)
              for start, period in zip(starts, periods, strict=True) for name, phase in PHASES.items()]
    return sorted(events, key=lambda event: event.time)


def test_periodic_gait_is_forecast_exactly_once_each_delay_was_seen_min_count_times():
    period = 1.3
    events = _gait_events(np.full(8, period))
    forecaster = EventForecaster(tuple(PHASES), min_count=2)
    for event in events[: 4 * 3]:  # three strides: every anchor -> target delay seen at least twice
        forecaster.observe(event.name, event.time)
    last = events[4 * 3 - 1]
    forecasts = forecaster.forecast(last.time)
    assert set(forecasts) == set(PHASES)
    for event in events[4 * 3: 4 * 4]:  # the next occurrence of each name
        assert forecasts[event.name] == pytest.approx(event.time, abs=1e-9)


def test_no_forecast_before_a_delay_was_seen_and_unknown_names_are_ignored():
    forecaster = EventForecaster(("left_heel_strike",))
    forecaster.observe("left_heel_strike", 0.0)
    forecaster.observe("something_else", 0.5)
    assert forecaster.forecast(0.6) == {}


def test_anchoring_on_the_latest_event_beats_the_stride_period_forecast_when_the_stride_drifts():
    rng = np.random.default_rng(0)
    periods = 1.3 + np.cumsum(rng.normal(0.0, 0.02, 200))  # a slowly wandering walking speed
    events = _gait_events(periods)
    truth = {name: np.array([e.time for e in events if e.name == name]) for name in PHASES}
    lead = 0.1

    anchored = forecast_errors(events, truth, [lead], anchors="latest")
    period_only = forecast_errors(events, truth, [lead], anchors="same_kind")

    anchored_mae = np.mean(np.abs(np.concatenate([anchored[name][lead] for name in PHASES])))
    period_mae = np.mean(np.abs(np.concatenate([period_only[name][lead] for name in PHASES])))
    assert anchored_mae < period_mae


def test_an_event_announced_ahead_is_its_own_forecast_until_it_is_due():
    forecaster = EventForecaster(("left_heel_strike",), min_count=1)
    for time in (0.0, 1.0):
        forecaster.observe("left_heel_strike", time)
    forecaster.observe("left_heel_strike", 2.05)  # emitted at about 2.0 s, for 2.05 s
    assert forecaster.forecast(2.0)["left_heel_strike"] == pytest.approx(2.05)
    assert forecaster.forecast(2.06)["left_heel_strike"] == pytest.approx(2.05 + np.median([1.0, 1.05]))


def test_reset_forgets_the_last_occurrences_but_keeps_the_learned_delays():
    forecaster = EventForecaster(("left_heel_strike",), min_count=2)
    for time in (0.0, 1.0, 2.0):
        forecaster.observe("left_heel_strike", time)
    forecaster.reset()
    assert forecaster.forecast(2.5) == {}
    forecaster.observe("left_heel_strike", 10.0)  # first event after the gap
    assert forecaster.forecast(10.0) == {"left_heel_strike": pytest.approx(11.0)}


def test_forecast_errors_use_only_events_emitted_before_the_forecast_time():
    # events emitted (stamp) 40 ms after they happened: at 50 ms before the next one, the previous one is known
    period = 1.0
    events = [Event("left_heel_strike", k * period, k * period + 0.04) for k in range(6)]
    truth = {"left_heel_strike": np.array([k * period for k in range(6)])}
    errors = forecast_errors(events, truth, [0.05, 0.98], min_count=1)
    assert np.allclose(errors["left_heel_strike"][0.05], 0.0)  # forecasts for strikes 2..5
    assert errors["left_heel_strike"][0.05].size == 4
    # 0.98 s ahead the previous strike has not been emitted yet (stamp +0.04): one stride fewer scored
    assert errors["left_heel_strike"][0.98].size == 3


def test_bad_options_are_refused():
    with pytest.raises(ValueError):
        EventForecaster(("a",), history=2, min_count=3)
    with pytest.raises(ValueError):
        EventForecaster(("a",), anchors="nearest")


def test_an_anchor_out_of_its_usual_order_does_not_forecast_the_next_stride_within_it():
    """An unnamed transition 20 ms before every heel strike comes 6 ms after it once (as on Moore post with the
    8-mode model): anchored on it, the next heel strike would be forecast 20 ms later, and the published phase
    would rush to 1 and hold there for the whole stride. The forecast stays a stride ahead instead."""
    period = 1.3
    names = ("left_heel_strike", "all1->all2")
    forecaster = EventForecaster(names)
    for stride in range(6):
        forecaster.observe("all1->all2", stride * period - 0.02)
        forecaster.observe("left_heel_strike", stride * period)
    heel_strike = 6 * period
    forecaster.observe("left_heel_strike", heel_strike)
    forecaster.observe("all1->all2", heel_strike + 0.006)
    assert forecaster.forecast(heel_strike + 0.01)["left_heel_strike"] == pytest.approx(heel_strike + period)
