"""What every peer detector shares: the causal state, leg columns, trigger calibration and the fit/detect interface.

A peer sees what NCD sees: joint positions and the same causal velocity estimate (``causal_velocities`` over
``velocity_window_s``, ``features.VELOCITY_WINDOW_S`` like ``GaitNCD``). Each peer turns that state into
*triggers*: a sample at which it commits to an event (``stamp``, what a controller learns and when) and the time
the event is taken to have happened before calibration (``basis``: the trigger sample itself, or the first sample
of a debounced mode switch). On the training window each event gets one constant offset,
``metrics.calibrated_offset`` (the median error of the scorer's pairs is zero), as NCD's transitions do; emitted
``Event.time = basis + offset``, ``Event.stamp = stamp``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator

from ncd_ros.data.recording import Recording
from ncd_ros.data.units import sample_rate_hz
from ncd_ros.errors import InputDataError
from ncd_ros.gait.estimator import filter_lengths
from ncd_ros.gait.features import causal_velocities, velocity_taps
from ncd_ros.gait.metrics import calibrated_offset, score_event_name
from ncd_ros.gait.model import Transition, channel_events
from ncd_ros.gait.naming import ModeTrack, event_cost, learn_transitions, transition_events
from ncd_ros.vocabulary import SIDES, Event


@dataclass(frozen=True)
class CausalState:
    """Joint positions and causal velocities of a recording (NaN velocities during the differentiator's warm-up)."""

    stamps: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    sample_rate_hz: float
    joint_names: tuple[str, ...]

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.positions).all(axis=1) & np.isfinite(self.velocities).all(axis=1)

    def leg(self, side: str) -> tuple[int, int]:
        """Column indices of ``{side}_hip`` and ``{side}_knee``: every peer is a per-leg hip/knee method."""
        try:
            return self.joint_names.index(f"{side}_hip"), self.joint_names.index(f"{side}_knee")
        except ValueError:
            raise InputDataError(f"peers need joints {side}_hip and {side}_knee, got {list(self.joint_names)}"
                                 ) from None

    def leg_state(self, side: str) -> np.ndarray:
        """[hip, knee, hip velocity, knee velocity] per sample."""
        hip, knee = self.leg(side)
        return np.column_stack([self.positions[:, [hip, knee]], self.velocities[:, [hip, knee]]])


def causal_state(recording: Recording, velocity_window_s: float) -> CausalState:
    """The state every method is fed; measured velocities are used where the recording has them, as NCD does."""
    joints = recording.joints
    if len(joints) < 3:
        raise InputDataError(f"{recording.source}: {len(joints)} samples is too few for a gait-event detector")
    rate = sample_rate_hz(joints.stamps)
    velocities = joints.velocities
    if velocities is None:
        velocities = causal_velocities(joints.stamps, joints.positions, velocity_taps(rate, velocity_window_s))
    return CausalState(joints.stamps, joints.positions, velocities, rate, joints.joint_names)


def training_truth(recording: Recording) -> dict[str, np.ndarray]:
    """The contact-truth events of a training window; every peer needs them to place its events."""
    events = recording.truth_events
    if not events:
        raise InputDataError(f"{recording.source}: no contact truth in the training window; the peer detectors "
                             "are calibrated on heel strikes and toe-offs")
    return events


def side_events(truth: dict[str, np.ndarray], side: str) -> dict[str, np.ndarray]:
    """The truth events of one leg, as a per-leg NCD channel of that side answers for them."""
    return {name: truth[name] for name in channel_events(side, truth)}


def contact_at(recording: Recording, side: str, stamps: np.ndarray) -> np.ndarray:
    """Contact truth of one foot at the joint stamps (the latest contact sample at or before each stamp)."""
    assert recording.truth is not None, "peers are calibrated on contact truth"
    contact_stamps, in_contact = recording.truth.contact[side]
    index = np.clip(np.searchsorted(contact_stamps, stamps, side="right") - 1, 0, len(contact_stamps) - 1)
    return np.asarray(in_contact, dtype=bool)[index]


@dataclass(frozen=True)
class Triggers:
    """Candidate detections of one event: ``basis`` (uncalibrated event time) and ``stamp`` (commit sample)."""

    basis: np.ndarray
    stamp: np.ndarray

    @classmethod
    def at(cls, stamps: np.ndarray) -> Triggers:
        """Triggers whose event time basis is the commit sample itself."""
        stamps = np.asarray(stamps, dtype=float)
        return cls(stamps, stamps)

    def events(self, name: str, offset_s: float) -> list[Event]:
        return [Event(name, float(b) + offset_s, float(s)) for b, s in zip(self.basis, self.stamp, strict=True)]


def calibrate(triggers: Triggers, name: str, truth_times: np.ndarray, tolerance_s: float) -> tuple[float, float]:
    """(offset, cost) of one trigger set on the training truth: the cost is ``gait.naming.event_cost`` after
    calibration.

    The offset is ``metrics.calibrated_offset``, first searched within half a stride, not within the scoring
    tolerance, so a rule that fires a constant 150 ms early (the hip-flexion maximum before heel strike) gets its
    full offset, not one clipped at the tolerance.
    """
    reach = max(tolerance_s, 0.5 * float(np.median(np.diff(truth_times)))) if len(truth_times) > 1 else tolerance_s
    offset = calibrated_offset(triggers.basis, truth_times, tolerance_s, reach_s=reach)
    if offset is None:
        return 0.0, np.inf
    score = score_event_name(triggers.events(name, offset), truth_times, start=-np.inf, end=np.inf,
                             tolerance_s=tolerance_s)
    return offset, event_cost(score)


def refractory(triggers: np.ndarray, min_interval_s: float) -> np.ndarray:
    """Causal debounce: keep a trigger only if ``min_interval_s`` has passed since the last kept one."""
    kept: list[float] = []
    for stamp in np.asarray(triggers, dtype=float):
        if not kept or stamp - kept[-1] >= min_interval_s:
            kept.append(float(stamp))
    return np.array(kept)


def median_stride_s(truth: dict[str, np.ndarray]) -> float:
    """Median interval between successive events of one name, over all names: the stride period."""
    intervals = np.concatenate([np.diff(times) for times in truth.values() if len(times) > 1] or [np.array([])])
    if intervals.size == 0:
        raise InputDataError("the training window holds fewer than two strides; use a longer window")
    return float(np.median(intervals))


def name_mode_switches(stamps: np.ndarray, modes: np.ndarray, valid: np.ndarray, truth: dict[str, np.ndarray],
                       min_dwell_s: float, sample_rate_hz: float, tolerance_s: float) -> list[Transition]:
    """NCD's naming applied to any per-sample mode sequence: each event goes to the switch that recurs with it."""
    return learn_transitions(0, ModeTrack(stamps, modes, valid), truth, filter_lengths(min_dwell_s, sample_rate_hz),
                             tolerance_s)


def mode_switch_events(stamps: np.ndarray, modes: np.ndarray, valid: np.ndarray, transitions: Sequence[Transition],
                       min_dwell_s: float, sample_rate_hz: float) -> list[Event]:
    """Events of the named transitions in a mode sequence, filtered like NCD's estimator (dwell, learned graph)."""
    return transition_events(ModeTrack(stamps, modes, valid), transitions, filter_lengths(min_dwell_s, sample_rate_hz))


def events_cost(events: Sequence[Event], truth: dict[str, np.ndarray], tolerance_s: float) -> float:
    """Summed ``gait.naming.event_cost`` over the truth names: how a peer chooses among its own settings."""
    return sum(event_cost(score_event_name([e for e in events if e.name == name], times, start=-np.inf,
                                           end=np.inf, tolerance_s=tolerance_s))
               for name, times in truth.items())


class PeerDetector(BaseEstimator, ABC):
    """A gait-event detector to compare with NCD: ``fit`` on a training window, ``detect`` causally.

    ``detect`` must be causal: the events it returns with ``stamp <= t`` depend only on samples up to ``t``
    (the benchmark tests this by altering the future). ``event_names_`` lists what the fitted peer can emit.
    """

    @abstractmethod
    def fit(self, recording: Recording) -> PeerDetector:
        """Fit on a training window that has contact truth."""

    @abstractmethod
    def detect(self, recording: Recording) -> list[Event]:
        """Events over the whole recording, as a node fed from its first sample would emit them."""


def sides_of(state: CausalState) -> tuple[str, ...]:
    """The sides every peer models (both legs; ``leg`` raises if a joint is missing)."""
    for side in SIDES:
        state.leg(side)
    return SIDES
