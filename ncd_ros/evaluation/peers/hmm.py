"""Unsupervised Gaussian HMM per leg (``hmmlearn``) on NCD's state, decoded causally, states named like NCD's.

Per leg, a full-covariance ``GaussianHMM`` is fitted by EM on the standardised [hip, knee, hip velocity, knee
velocity] of the training window, with no labels. At run time the state is the argmax of the *forward-filtered*
posterior p(s_t | x_1..x_t) (Viterbi and ``predict`` use the future, which a controller does not have). The
filtered states go through NCD's dwell and transition-graph filter, and each truth event is named after the state
switch that recurs with it most consistently, with its median offset (``gait.name_transitions``). The number of
states and the dwell are chosen on the training window by the same event cost NCD's search uses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from hmmlearn.hmm import GaussianHMM
from scipy.stats import multivariate_normal
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from ncd_ros.data.recording import Recording
from ncd_ros.errors import InputDataError
from ncd_ros.evaluation.peers.base import (
    TOLERANCE_S,
    CausalState,
    PeerDetector,
    causal_state,
    events_cost,
    mode_switch_events,
    name_mode_switches,
    side_events,
    sides_of,
    training_truth,
)
from ncd_ros.gait.model import Transition
from ncd_ros.vocabulary import Event


def forward_filter(hmm: GaussianHMM, features: np.ndarray) -> np.ndarray:
    """Most probable state at each sample given the samples up to it (normalised forward recursion)."""
    log_emission = np.column_stack([multivariate_normal(mean, cov, allow_singular=True).logpdf(features)
                                    for mean, cov in zip(hmm.means_, hmm.covars_, strict=True)])
    emission = np.exp(log_emission - log_emission.max(axis=1, keepdims=True))
    transition = hmm.transmat_
    belief = hmm.startprob_
    states = np.empty(len(features), dtype=np.int64)
    for row, likelihood in enumerate(emission):
        belief = likelihood * (belief @ transition)
        total = belief.sum()
        belief = belief / total if total > 0 else np.full(len(belief), 1.0 / len(belief))
        states[row] = int(np.argmax(belief))
    return states


@dataclass(frozen=True)
class LegHMM:
    """One leg's fitted HMM, its feature scaling and its named state transitions."""

    scaler: StandardScaler
    hmm: GaussianHMM
    transitions: tuple[Transition, ...]

    def modes(self, state: CausalState, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Filtered state per sample (-1 where the causal velocity is still warming up) and the valid mask."""
        valid = state.valid
        modes = np.full(len(state.stamps), -1, dtype=np.int64)
        modes[valid] = forward_filter(self.hmm, self.scaler.transform(state.leg_state(side)[valid]))
        return modes, valid


class GaussianHMMEvents(PeerDetector):
    """Heel strikes and toe-offs from the state switches of an unsupervised per-leg HMM, filtered forward.

    ``n_states_options`` and ``dwell_options_s`` are searched on the training window; ``n_iter``: EM iterations.
    """

    def __init__(self, n_states_options: Sequence[int] = (2, 4, 6), dwell_options_s: Sequence[float] = (0.0, 0.01,
                                                                                                          0.02),
                 n_iter: int = 50, random_state: int = 0, tolerance_s: float = TOLERANCE_S,
                 velocity_window_s: float = 0.02) -> None:
        self.n_states_options = n_states_options
        self.dwell_options_s = dwell_options_s
        self.n_iter = n_iter
        self.random_state = random_state
        self.tolerance_s = tolerance_s
        self.velocity_window_s = velocity_window_s

    def fit(self, recording: Recording) -> GaussianHMMEvents:
        # EM and its k-means start on a few thousand 4-D samples: BLAS and OpenMP threads cost more than they give.
        with threadpool_limits(limits=1):
            return self._fit(recording)

    def _fit(self, recording: Recording) -> GaussianHMMEvents:
        truth = training_truth(recording)
        state = causal_state(recording, self.velocity_window_s)
        self.legs_: dict[str, LegHMM] = {}
        self.min_dwell_s_: dict[str, float] = {}
        for side in sides_of(state):
            leg_truth = side_events(truth, side)
            features = state.leg_state(side)[state.valid]
            scaler = StandardScaler().fit(features)
            options = []
            for n_states in self.n_states_options:
                hmm = GaussianHMM(n_states, covariance_type="full", n_iter=self.n_iter,
                                  random_state=self.random_state).fit(scaler.transform(features))
                modes, valid = LegHMM(scaler, hmm, ()).modes(state, side)
                for dwell_s in self.dwell_options_s:
                    transitions = tuple(name_mode_switches(state.stamps, modes, valid, leg_truth, dwell_s,
                                                           state.sample_rate_hz, self.tolerance_s))
                    events = mode_switch_events(state.stamps, modes, valid, transitions, dwell_s,
                                                state.sample_rate_hz)
                    options.append((events_cost(events, leg_truth, self.tolerance_s), n_states, dwell_s,
                                    LegHMM(scaler, hmm, transitions)))
            if not options:
                raise InputDataError(f"{recording.source}: no HMM state count to try (n_states_options is empty)")
            _, _, self.min_dwell_s_[side], self.legs_[side] = min(options, key=lambda option: option[:3])
        self.event_names_ = tuple(t.event for leg in self.legs_.values() for t in leg.transitions if t.event)
        self.sample_rate_hz_ = state.sample_rate_hz
        return self

    def detect(self, recording: Recording) -> list[Event]:
        state = causal_state(recording, self.velocity_window_s)
        events = []
        for side, leg in self.legs_.items():
            modes, valid = leg.modes(state, side)
            events.extend(mode_switch_events(state.stamps, modes, valid, leg.transitions, self.min_dwell_s_[side],
                                             self.sample_rate_hz_))
        return sorted(events, key=lambda event: event.stamp)
