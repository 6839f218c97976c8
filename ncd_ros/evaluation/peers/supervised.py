"""Supervised contact classifier per leg: the upper bound of a method that needs foot sensors to train.

Per leg, a gradient-boosted tree classifier (``sklearn.ensemble.HistGradientBoostingClassifier``) learns foot
contact from that leg's [hip, knee, hip velocity, knee velocity] on the training window's contact labels. At run
time each sample is classified on its own (causal); the contact sequence goes through NCD's dwell filter, and
its rising edges are heel strikes, its falling edges toe-offs. The dwell and each event's offset are chosen on
*cross-validated* predictions over contiguous folds of the training window: in-sample predictions of a tree
ensemble are nearly perfect and would calibrate nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.model_selection import KFold, cross_val_predict
from threadpoolctl import threadpool_limits

from ncd_ros.data.recording import Recording
from ncd_ros.evaluation.peers.base import (
    TOLERANCE_S,
    PeerDetector,
    Triggers,
    calibrate,
    causal_state,
    contact_at,
    events_cost,
    mode_switch_events,
    side_events,
    sides_of,
    training_truth,
)
from ncd_ros.gait.model import Transition
from ncd_ros.vocabulary import Event

SWING, STANCE = 0, 1


class SupervisedContact(PeerDetector):
    """Contact edges of a per-leg classifier trained on contact labels (heel strike = swing -> stance).

    ``dwell_options_s``: debounce candidates; ``n_folds``: contiguous cross-validation folds for calibration;
    ``max_iter``: boosting rounds.
    """

    def __init__(self, dwell_options_s: Sequence[float] = (0.0, 0.01, 0.02, 0.04), n_folds: int = 5,
                 max_iter: int = 100, random_state: int = 0, tolerance_s: float = TOLERANCE_S,
                 velocity_window_s: float = 0.02) -> None:
        self.dwell_options_s = dwell_options_s
        self.n_folds = n_folds
        self.max_iter = max_iter
        self.random_state = random_state
        self.tolerance_s = tolerance_s
        self.velocity_window_s = velocity_window_s

    def _classifier(self) -> HistGradientBoostingClassifier:
        return HistGradientBoostingClassifier(max_iter=self.max_iter, random_state=self.random_state)

    def fit(self, recording: Recording) -> SupervisedContact:
        # Boosting threads (OpenMP) cost more than they give on a few thousand samples and shared cores.
        with threadpool_limits(limits=1):
            return self._fit(recording)

    def _fit(self, recording: Recording) -> SupervisedContact:
        truth = training_truth(recording)
        state = causal_state(recording, self.velocity_window_s)
        valid = state.valid
        rate = state.sample_rate_hz
        self.classifiers_: dict[str, HistGradientBoostingClassifier] = {}
        self.transitions_: dict[str, tuple[Transition, ...]] = {}
        self.min_dwell_s_: dict[str, float] = {}
        for side in sides_of(state):
            features = state.leg_state(side)[valid]
            labels = contact_at(recording, side, state.stamps[valid]).astype(int)
            predicted = np.full(len(state.stamps), -1, dtype=np.int64)
            predicted[valid] = cross_val_predict(self._classifier(), features, labels,
                                                 cv=KFold(self.n_folds, shuffle=False))
            leg_truth = side_events(truth, side)
            options = []
            for dwell_s in self.dwell_options_s:
                transitions = self._calibrated(state.stamps, predicted, valid, leg_truth, side, dwell_s, rate)
                events = mode_switch_events(state.stamps, predicted, valid, transitions, dwell_s, rate)
                options.append((events_cost(events, leg_truth, self.tolerance_s), dwell_s, transitions))
            # On a tie the longer debounce wins: it costs nothing on the training window and guards unseen data.
            _, self.min_dwell_s_[side], self.transitions_[side] = min(options, key=lambda o: (o[0], -o[1]))
            self.classifiers_[side] = self._classifier().fit(features, labels)
        self.event_names_ = tuple(t.event for transitions in self.transitions_.values() for t in transitions)
        self.sample_rate_hz_ = rate
        return self

    def _calibrated(self, stamps: np.ndarray, contact: np.ndarray, valid: np.ndarray, truth: dict[str, np.ndarray],
                    side: str, dwell_s: float, rate: float) -> tuple[Transition, ...]:
        """Swing->stance and stance->swing named by definition, each with its median offset to the truth."""
        uncalibrated = (Transition(0, SWING, STANCE, f"{side}_heel_strike"),
                        Transition(0, STANCE, SWING, f"{side}_toe_off"))
        raw = mode_switch_events(stamps, contact, valid, uncalibrated, dwell_s, rate)
        transitions = []
        for transition in uncalibrated:
            if transition.event not in truth:
                continue
            mine = [e for e in raw if e.name == transition.event]
            triggers = Triggers(np.array([e.time for e in mine]), np.array([e.stamp for e in mine]))
            offset, _ = calibrate(triggers, transition.event, truth[transition.event], self.tolerance_s)
            transitions.append(Transition(0, transition.source, transition.target, transition.event, offset,
                                          len(mine)))
        return tuple(transitions)

    def detect(self, recording: Recording) -> list[Event]:
        state = causal_state(recording, self.velocity_window_s)
        valid = state.valid
        events = []
        with threadpool_limits(limits=1):
            for side, classifier in self.classifiers_.items():
                contact = np.full(len(state.stamps), -1, dtype=np.int64)
                contact[valid] = classifier.predict(state.leg_state(side)[valid])
                events.extend(mode_switch_events(state.stamps, contact, valid, self.transitions_[side],
                                                 self.min_dwell_s_[side], self.sample_rate_hz_))
        return sorted(events, key=lambda event: event.stamp)
