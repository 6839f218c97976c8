"""Adaptive-oscillator gait phase (Righetti et al. 2006, Ronsse et al. 2011) with events at fixed phases.

Per leg, a pool of ``n_harmonics`` adaptive frequency oscillators learns the hip angle as a Fourier series
``theta_hat = a0 + sum_i a_i sin(phi_i)`` online, from the tracking error ``F = theta - theta_hat``:

    dphi_i/dt = i omega + nu_phi F cos(phi_i) / sum(a),   domega/dt = nu_omega F cos(phi_1) / sum(a),
    da_i/dt = eta F sin(phi_i),                            da0/dt = eta F.

These are the equations (and default gains) of the PyPI package ``adaptive-oscillator`` 0.2.1, which is not used
because it pins pytest < 9 and pulls in dash, pandas and pre-commit at run time; here they are integrated with
explicit Euler steps of at most ``max_step_s`` per sample, one sample at a time (causal). The gait phase is
``phi_1``. The oscillator learns on the training window, then replays it from the learned state; each
event gets the circular mean of the phase at its truth times; at run time it fires when the (monotone) phase
passes that value, then one offset (median truth - trigger) corrects it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ncd_ros.data.recording import Recording
from ncd_ros.evaluation.peers.base import (
    TOLERANCE_S,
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
class OscillatorState:
    """Phases of the harmonics, frequency (rad/s), offset and amplitudes of the learned hip curve."""

    phases: tuple[float, ...]
    omega: float
    offset: float
    amplitudes: tuple[float, ...]


@dataclass(frozen=True)
class AdaptiveOscillator:
    """The oscillator dynamics and their causal integration over a sampled signal."""

    eta: float = 1.0
    nu_phi: float = 10.0
    nu_omega: float = 10.0
    max_step_s: float = 0.005

    def run(self, stamps: np.ndarray, signal: np.ndarray, state: OscillatorState
            ) -> tuple[np.ndarray, OscillatorState]:
        """The unwrapped fundamental phase after each sample, and the state after the last one."""
        phases, amplitudes = list(state.phases), list(state.amplitudes)
        omega, offset = state.omega, state.offset
        orders = range(1, len(phases) + 1)
        fundamental = np.empty(len(stamps))
        previous = float(stamps[0])
        for row, (stamp, theta) in enumerate(zip(stamps.tolist(), signal.tolist(), strict=True)):
            steps = max(1, math.ceil((stamp - previous) / self.max_step_s))
            h = (stamp - previous) / steps
            for _ in range(steps):
                error = theta - offset - sum(a * math.sin(p) for a, p in zip(amplitudes, phases, strict=True))
                gain = error / (sum(amplitudes) + 1e-6)
                omega_rate = self.nu_omega * gain * math.cos(phases[0])
                phases = [p + h * (i * omega + self.nu_phi * gain * math.cos(p)) for i, p in zip(orders, phases,
                                                                                                 strict=True)]
                amplitudes = [a + h * self.eta * error * math.sin(p) for a, p in zip(amplitudes, phases,
                                                                                    strict=True)]
                offset += h * self.eta * error
                omega = max(1e-3, omega + h * omega_rate)
            fundamental[row] = phases[0]
            previous = stamp
        return fundamental, OscillatorState(tuple(phases), omega, offset, tuple(amplitudes))


def dominant_frequency(stamps: np.ndarray, signal: np.ndarray, band_hz: tuple[float, float]) -> float:
    """Angular frequency (rad/s) of the strongest spectral line of ``signal`` inside ``band_hz``."""
    step = float(np.median(np.diff(stamps)))
    spectrum = np.abs(np.fft.rfft(signal - signal.mean()))
    frequencies = np.fft.rfftfreq(len(signal), step)
    band = (frequencies >= band_hz[0]) & (frequencies <= band_hz[1])
    return float(2 * np.pi * frequencies[band][np.argmax(spectrum[band])])


def phase_crossings(stamps: np.ndarray, phase: np.ndarray, event_phase: float) -> np.ndarray:
    """Stamps where the phase first passes ``event_phase + 2 pi k`` for a new k (backward wobbles never refire)."""
    cycles = np.floor((phase - event_phase) / (2 * np.pi))
    reached = np.maximum.accumulate(cycles)
    return stamps[1:][reached[1:] > reached[:-1]]


@dataclass(frozen=True)
class PhaseEvent:
    event: str
    phase: float
    offset_s: float


class AdaptiveOscillatorPhase(PeerDetector):
    """Gait phase of each leg from its hip angle by an adaptive oscillator; events at fixed phases.

    ``n_harmonics``, ``eta``, ``nu_phi``, ``nu_omega``: the oscillator (defaults of ``adaptive-oscillator``);
    ``settle_fraction``: leading part of the training window left to the oscillator to lock before phases are
    read; ``band_hz``: where the initial stride frequency is searched in the hip spectrum.
    """

    def __init__(self, n_harmonics: int = 3, eta: float = 1.0, nu_phi: float = 10.0, nu_omega: float = 10.0,
                 settle_fraction: float = 0.25, band_hz: tuple[float, float] = (0.3, 3.0),
                 refractory_fraction: float = 0.5, tolerance_s: float = TOLERANCE_S,
                 velocity_window_s: float = 0.02) -> None:
        self.n_harmonics = n_harmonics
        self.eta = eta
        self.nu_phi = nu_phi
        self.nu_omega = nu_omega
        self.settle_fraction = settle_fraction
        self.band_hz = band_hz
        self.refractory_fraction = refractory_fraction
        self.tolerance_s = tolerance_s
        self.velocity_window_s = velocity_window_s

    def _oscillator(self) -> AdaptiveOscillator:
        return AdaptiveOscillator(self.eta, self.nu_phi, self.nu_omega)

    def fit(self, recording: Recording) -> AdaptiveOscillatorPhase:
        truth = training_truth(recording)
        state = causal_state(recording, self.velocity_window_s)
        stamps = state.stamps
        self.refractory_s_ = self.refractory_fraction * median_stride_s(truth)
        settled = stamps[0] + self.settle_fraction * (stamps[-1] - stamps[0])
        self.initial_states_: dict[str, OscillatorState] = {}
        self.events_: dict[str, list[PhaseEvent]] = {}
        for side in sides_of(state):
            hip, _ = state.leg(side)
            signal = state.positions[:, hip]
            start = OscillatorState(tuple(0.0 for _ in range(self.n_harmonics)),
                                    dominant_frequency(stamps, signal, self.band_hz), float(signal[0]),
                                    (float(np.ptp(signal)) / 2, *(0.0 for _ in range(self.n_harmonics - 1))))
            # Pass 1 learns the hip curve and frequency; pass 2 replays the window from the learned state, as
            # detection will run, so the event phases are read where the oscillator will be.
            _, learned = self._oscillator().run(stamps, signal, start)
            self.initial_states_[side] = learned
            phase, _ = self._oscillator().run(stamps, signal, learned)
            events = []
            for name, times in side_events(truth, side).items():
                times = times[times >= settled]
                at_events = np.interp(times, stamps, phase)
                event_phase = float(np.angle(np.mean(np.exp(1j * at_events))))
                triggers = self._triggers(stamps, phase, event_phase)
                keep = triggers.stamp >= settled
                offset, _ = calibrate(Triggers(triggers.basis[keep], triggers.stamp[keep]), name, times,
                                      self.tolerance_s)
                events.append(PhaseEvent(name, event_phase, offset))
            self.events_[side] = events
        self.event_names_ = tuple(e.event for events in self.events_.values() for e in events)
        return self

    def _triggers(self, stamps: np.ndarray, phase: np.ndarray, event_phase: float) -> Triggers:
        return Triggers.at(refractory(phase_crossings(stamps, phase, event_phase), self.refractory_s_))

    def gait_phase(self, recording: Recording) -> dict[str, np.ndarray]:
        """The unwrapped phase of each leg over the recording (for plots and the event triggers)."""
        state = causal_state(recording, self.velocity_window_s)
        return {side: self._oscillator().run(state.stamps, state.positions[:, state.leg(side)[0]], initial)[0]
                for side, initial in self.initial_states_.items()}

    def detect(self, recording: Recording) -> list[Event]:
        stamps = recording.joints.stamps
        events = []
        for side, phase in self.gait_phase(recording).items():
            for phase_event in self.events_[side]:
                triggers = self._triggers(stamps, phase, phase_event.phase)
                events.extend(triggers.events(phase_event.event, phase_event.offset_s))
        return sorted(events, key=lambda event: event.stamp)
