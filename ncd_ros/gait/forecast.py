"""Forecasts of the next time of each gait event from the events emitted so far (pure numpy, no ROS).

Walking is nearly periodic, and the events of one stride keep nearly fixed delays between each other (right
toe-off a few tenths of a stride after left heel strike, and so on). So the next occurrence of event ``k`` is
forecast as ``t_a + median(recent delays a -> k)``, anchored on the most recent event ``a`` after which ``k``
has not happened yet: the closer the anchor, the less stride-to-stride variability accumulates. With
``anchors="same_kind"`` only ``k`` itself anchors (``last k + median period``), the plain stride-period
forecast, kept as the baseline the anchored forecast is measured against (:func:`forecast_errors`).

The delays are learned online from the emitted events, so nothing here depends on a sampling rate, a subject
or a model: a forecast exists once an anchor -> target delay has been seen ``min_count`` times.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Literal

import numpy as np

from ncd_ros.vocabulary import Event

Anchors = Literal["latest", "same_kind"]


class EventForecaster:
    """Online next-event forecaster over a fixed set of event names.

    ``history``: how many recent delays per (anchor, target) pair the median is taken over (a few strides,
    so it follows a change of walking speed within seconds yet ignores one missed or spurious event).
    """

    def __init__(self, event_names: Sequence[str], *, history: int = 8, min_count: int = 2,
                 anchors: Anchors = "latest") -> None:
        if history < 1 or not 1 <= min_count <= history:
            raise ValueError("need history >= 1 and 1 <= min_count <= history")
        if anchors not in ("latest", "same_kind"):
            raise ValueError(f"anchors must be 'latest' or 'same_kind', not {anchors!r}")
        self.event_names = tuple(event_names)
        self.history = history
        self.min_count = min_count
        self.anchors = anchors
        self._delays: dict[tuple[str, str], deque[float]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the last occurrences (after a gap in the input); the learned delays are kept."""
        self._last: dict[str, float] = {}
        # _pending[k]: anchors whose last occurrence has not been followed by k yet, in order of time.
        self._pending: dict[str, dict[str, float]] = {name: {} for name in self.event_names}
        self._predicted: dict[str, float] = {}

    def observe(self, name: str, time: float) -> None:
        """Record an emitted event (in emission order); names outside ``event_names`` are ignored."""
        if name not in self._pending:
            return
        for anchor, anchor_time in self._pending[name].items():
            if time > anchor_time:
                delays = self._delays.setdefault((anchor, name), deque(maxlen=self.history))
                delays.append(time - anchor_time)
        self._pending[name] = {}
        self._last[name] = time
        for pending in self._pending.values():
            pending.pop(name, None)  # re-insert so the dict stays ordered by anchor time
            pending[name] = time
        self._predicted = {target: when for target in self.event_names
                           if (when := self._predict(target)) is not None}

    def _predict(self, target: str) -> float | None:
        pending = self._pending[target]
        candidates = [target] if self.anchors == "same_kind" else reversed(pending)
        earliest = self._earliest(target)
        for anchor in candidates:
            delays = self._delays.get((anchor, target))
            if anchor in pending and delays is not None and len(delays) >= self.min_count:
                when = pending[anchor] + statistics.median(delays)
                if when >= earliest:
                    return when
        return None

    def _earliest(self, target: str) -> float:
        """Half of ``target``'s median period after its last occurrence: an event recurs once a stride, so an
        anchor that forecasts it sooner came out of its usual order (an event that precedes it by a few ms in
        most strides came just after it in this one), and an older anchor forecasts it instead."""
        periods = self._delays.get((target, target))
        if target not in self._last or periods is None or len(periods) < self.min_count:
            return -math.inf
        return self._last[target] + 0.5 * statistics.median(periods)

    def forecast(self, now: float) -> dict[str, float]:
        """Expected time of the next occurrence of each event name that has a forecast, as of ``now``.

        An event already announced for a time after ``now`` is its own forecast. A late event keeps its
        (past) expected time until it is observed: the forecast says "overdue" rather than guess again.
        """
        forecasts = dict(self._predicted)
        for name, time in self._last.items():
            if time > now:
                forecasts[name] = time
        return forecasts

    def next_change(self, now: float) -> float:
        """Until when ``forecast(now)`` holds without a new event: the earliest announced event time after ``now``
        (its forecast then falls back to the prediction), inf if none."""
        return min((time for time in self._last.values() if time > now), default=float("inf"))


def forecast_errors(emitted: Iterable[Event], truth: Mapping[str, np.ndarray], leads_s: Sequence[float],
                    **forecaster_options) -> dict[str, dict[float, np.ndarray]]:
    """Forecast minus truth time (s), per truth event name and lead, for every truth event with a forecast.

    For a truth event at ``T`` and a lead ``L`` the forecaster has seen the events emitted up to ``T - L``
    (by their stamps, as on the node) and its forecast of that event name at ``now = T - L`` is scored.
    Only names the emitted events or ``truth`` share are scored.
    """
    events = sorted(emitted, key=lambda event: event.stamp)
    names = sorted({event.name for event in events} & set(truth))
    forecaster = EventForecaster(names, **forecaster_options)
    queries = sorted((float(t) - lead, name, float(t), lead)
                     for name in names for t in truth[name] for lead in leads_s)
    errors: dict[str, dict[float, list[float]]] = {name: {lead: [] for lead in leads_s} for name in names}
    next_event = 0
    for now, name, truth_time, lead in queries:
        while next_event < len(events) and events[next_event].stamp <= now:
            forecaster.observe(events[next_event].name, events[next_event].time)
            next_event += 1
        expected = forecaster.forecast(now).get(name)
        if expected is not None:
            errors[name][lead].append(expected - truth_time)
    return {name: {lead: np.asarray(values) for lead, values in by_lead.items()}
            for name, by_lead in errors.items()}
