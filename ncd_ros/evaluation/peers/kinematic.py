"""Kinematic rules of the kind exoskeleton controllers use: threshold crossings of hip and knee signals.

Per leg, two rules (each a crossing between the previous and the current sample, so causal by construction):

- heel strike: the knee stops extending (knee velocity crosses zero upward, the knee-extension minimum of
  terminal swing) while the hip is still near its flexion maximum (hip angle above a threshold; the other knee
  minimum, in mid-stance, comes with an extended hip). Gating the hip-velocity zero crossing on an extended
  knee instead fires ~170 ms early on the dev data, where the knee is still flexed ~30 deg at the hip maximum;
- toe-off: the knee flexion velocity crosses a threshold upward (the knee flexes fast as the foot leaves).

After a trigger the rule is blind for ``refractory_fraction`` of the training stride, so a wobble around the
crossing cannot fire twice. On the training window each threshold is chosen among quantiles of its signal (the
hip angle at knee-extension minima, the positive knee velocities) by the same cost NCD's search uses,
and each event gets a fixed time offset (median truth - trigger), as NCD's transitions do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ncd_ros.data.recording import Recording
from ncd_ros.evaluation.peers.base import (
    TOLERANCE_S,
    CausalState,
    PeerDetector,
    Triggers,
    calibrate,
    causal_state,
    median_stride_s,
    refractory,
    side_events,
    sides_of,
    training_truth,
)
from ncd_ros.vocabulary import Event


@dataclass(frozen=True)
class Rule:
    """One fitted rule: the event it names, its threshold and its time offset."""

    event: str
    threshold: float
    offset_s: float


def upward_crossings(signal: np.ndarray, level: float) -> np.ndarray:
    """Indices k with ``signal[k-1] < level <= signal[k]`` (NaN never crosses)."""
    return np.flatnonzero((signal[:-1] < level) & (signal[1:] >= level)) + 1


def heel_strike_rows(state: CausalState, side: str, hip_min: float) -> np.ndarray:
    """Knee-extension minima (knee velocity - -> +) with the hip flexed above ``hip_min``."""
    hip, knee = state.leg(side)
    rows = upward_crossings(state.velocities[:, knee], 0.0)
    return rows[state.positions[rows, hip] >= hip_min]


def toe_off_rows(state: CausalState, side: str, knee_velocity: float) -> np.ndarray:
    """Knee flexion velocity crossing ``knee_velocity`` upward."""
    _, knee = state.leg(side)
    return upward_crossings(state.velocities[:, knee], knee_velocity)


RULES = {"heel_strike": heel_strike_rows, "toe_off": toe_off_rows}


class KinematicRules(PeerDetector):
    """Heel strike at knee extension with the hip flexed, toe-off at fast knee flexion.

    ``n_thresholds``: quantiles tried per threshold on the training window; ``refractory_fraction``: dead time
    after a trigger, as a fraction of the training stride.
    """

    def __init__(self, velocity_window_s: float = 0.02, n_thresholds: int = 9, refractory_fraction: float = 0.5,
                 tolerance_s: float = TOLERANCE_S) -> None:
        self.velocity_window_s = velocity_window_s
        self.n_thresholds = n_thresholds
        self.refractory_fraction = refractory_fraction
        self.tolerance_s = tolerance_s

    def fit(self, recording: Recording) -> KinematicRules:
        truth = training_truth(recording)
        state = causal_state(recording, self.velocity_window_s)
        self.refractory_s_ = self.refractory_fraction * median_stride_s(truth)
        quantiles = np.linspace(0.1, 0.9, self.n_thresholds)
        self.rules_: dict[str, list[Rule]] = {}
        for side in sides_of(state):
            hip, knee = state.leg(side)
            at_knee_minima = state.positions[heel_strike_rows(state, side, -np.inf), hip]
            knee_velocity = state.velocities[:, knee]
            flexing = knee_velocity[np.isfinite(knee_velocity) & (knee_velocity > 0)]
            thresholds = {"heel_strike": np.quantile(at_knee_minima, np.append(0.0, quantiles)),
                          "toe_off": np.quantile(flexing, quantiles)}
            rules = []
            for name, times in side_events(truth, side).items():
                kind = name.split("_", 1)[1]
                fitted = [(*calibrate(self._triggers(state, RULES[kind](state, side, level)), name, times,
                                      self.tolerance_s), level) for level in thresholds[kind]]
                best = min(cost for _, cost, _ in fitted)
                tied = [(offset, level) for offset, cost, level in fitted if cost <= best + 1e-9]
                offset, level = tied[len(tied) // 2]  # the middle of a tie keeps the widest margin both ways
                rules.append(Rule(name, float(level), offset))
            self.rules_[side] = rules
        self.event_names_ = tuple(rule.event for rules in self.rules_.values() for rule in rules)
        return self

    def _triggers(self, state: CausalState, rows: np.ndarray) -> Triggers:
        return Triggers.at(refractory(state.stamps[rows], self.refractory_s_))

    def detect(self, recording: Recording) -> list[Event]:
        state = causal_state(recording, self.velocity_window_s)
        events = []
        for side, rules in self.rules_.items():
            for rule in rules:
                rows = RULES[rule.event.split("_", 1)[1]](state, side, rule.threshold)
                events.extend(self._triggers(state, rows).events(rule.event, rule.offset_s))
        return sorted(events, key=lambda event: event.stamp)
