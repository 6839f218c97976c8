"""The causal state the gait model sees: joint positions and velocities estimated from past samples only.

Encoders give positions; the paper's state also held velocities. They are estimated as the least-squares
slope over the last ``n`` samples (a causal, low-delay differentiator that tolerates encoder noise better than a
two-point difference). ``slope`` is the vectorised form (training, ``ncd evaluate``), ``window_slope`` the same
formula on one window in plain floats (the node, one sample at a time); both take times relative to the window's
first stamp, so epoch stamps (1.7e9 s, 0.2 us resolution) cost no precision and both give the same numbers up
to rounding. The positions the model sees have their slow offset drift removed (``OffsetTracker``); the
velocities come from the angles as measured (a drift has no slope to speak of).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from operator import mul

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

# The differentiator's history: 40 ms, the best of 20, 30 and 40 ms over all dev recordings (at 20 ms the
# velocities of unfiltered 120 Hz marker angles jitter the indicator by a sample or more; 60 ms, and a choice
# among 40-80 ms by the search, helped some cases and hurt others, docs/results.md). Its lag is constant, so the
# calibrated offsets absorb it.
VELOCITY_WINDOW_S = 0.04

# The joint-offset tracker's time constant (``OffsetTracker``): about three strides of walking. Its two stages
# leave a ripple at the stride frequency f of 1 / (1 + (pi f tau)^2) of the joint's swing (1.4 % at a 1.5 s
# stride), and it follows an offset change to 5 % within 2.4 tau = 9.5 s. Chosen against one stage of 4 or 8 s
# and two stages of 4 s each, on every dev recording and the stress table (docs/results.md).
OFFSET_TIME_CONSTANT_S = 4.0


def velocity_taps(sample_rate_hz: float, window_s: float) -> int:
    """Samples in the differentiator window: at least two, about ``window_s`` of history."""
    return max(2, round(window_s * sample_rate_hz) + 1)


def slope(stamps: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Least-squares slope of ``values`` (..., n, J) against ``stamps`` (..., n), over the window axis.

    Written as weights on the values, sum_i w_i v_i with w = (t - mean t) / sum (t - mean t)^2: one small
    matrix product per window.
    """
    shifted = stamps - stamps[..., :1]
    centred = shifted - shifted.mean(axis=-1, keepdims=True)
    weights = centred / np.sum(centred * centred, axis=-1, keepdims=True)
    return np.matmul(weights[..., None, :], values)[..., 0, :]


def window_slope(stamps: Sequence[float], rows: Sequence[Sequence[float]]) -> list[float]:
    """``slope`` of one window (n stamps, n rows of J values) in plain floats, oldest sample first.

    One sample's worth of work is a few dozen multiplications: as numpy calls it costs several times more,
    most of all on a core that idled since the last sample (see ``Channel.mode``).
    """
    first = stamps[0]
    shifted = [stamp - first for stamp in stamps]
    mean = sum(shifted) / len(shifted)
    centred = [value - mean for value in shifted]
    norm = sum(map(mul, centred, centred))
    weights = [value / norm for value in centred]
    return [sum(map(mul, weights, column)) for column in zip(*rows, strict=True)]


def causal_velocities(stamps: np.ndarray, positions: np.ndarray, taps: int) -> np.ndarray:
    """Velocity at every sample from that sample and the ``taps - 1`` before it; NaN where history is short."""
    velocities = np.full(positions.shape, np.nan)
    if len(stamps) >= taps:
        stamp_windows = sliding_window_view(stamps, taps)
        position_windows = np.swapaxes(sliding_window_view(positions, taps, axis=0), -1, -2)
        velocities[taps - 1 :] = slope(stamp_windows, position_windows)
    return velocities


class OffsetTracker:
    """Removes a slow drift of the joint angles' offsets, causally: positions minus (running mean - reference).

    Angle offsets move while a subject walks (markers slide on the skin, an exoskeleton shifts on the limb or is
    put on again, an encoder is re-zeroed), and the indicator's guards are linear in the absolute angles: a drift
    of a few degrees moves every switch by 10 ms or more, an offset of 10 degrees misses most events. Each joint's
    running mean (two exponential averages in series, starting at the training window's mean ``reference``)
    follows the drift but hardly the stride, so the corrected angles keep their training-time offsets.

    The averages count samples, like the rest of the estimator, so they learn only from a sample that follows the
    previous one by about the model's sample period (half to twice it); the others, such as the first after a gap
    or a stream at another rate, are corrected by the drift found so far. ``step`` (one sample, plain floats) and
    ``batch`` (rows, vectorised, continuing where the last call ended) compute each stage the same way, ``gain *
    input + (1 - gain) * mean``, so they give the same numbers.
    """

    def __init__(self, reference: Sequence[float], sample_rate_hz: float, time_constant_s: float) -> None:
        self.reference = [float(value) for value in reference]
        stage_s = time_constant_s / 2
        self.gain = -math.expm1(-1.0 / (sample_rate_hz * stage_s)) if stage_s > 0 else 0.0
        self._keep = 1.0 - self.gain
        self._steps = (0.5 / sample_rate_hz, 2.0 / sample_rate_hz)
        self.restart()

    def restart(self) -> None:
        self._first = list(self.reference)
        self._mean = list(self.reference)

    @property
    def drift(self) -> list[float]:
        """The offset removed now, per joint (rad)."""
        return [mean - reference for mean, reference in zip(self._mean, self.reference, strict=True)]

    def step(self, positions: list[float], step_s: float | None) -> list[float]:
        """One sample, ``step_s`` after the previous one (None: the first)."""
        if not self.gain:
            return positions
        shortest, longest = self._steps
        if step_s is not None and shortest <= step_s <= longest:
            gain, keep = self.gain, self._keep
            self._first = [gain * value + keep * mean for value, mean in zip(positions, self._first, strict=True)]
            self._mean = [gain * value + keep * mean for value, mean in zip(self._first, self._mean, strict=True)]
        return [value - (mean - reference)
                for value, mean, reference in zip(positions, self._mean, self.reference, strict=True)]

    def batch(self, positions: np.ndarray, steps_s: np.ndarray) -> np.ndarray:
        """Rows of samples, each ``steps_s[i]`` after the previous one (NaN: the first)."""
        if not self.gain or len(positions) == 0:
            return positions
        from scipy.signal import lfilter  # 0.6 s of import that the node, which only calls ``step``, does not pay

        def stage(values: np.ndarray, mean: list[float]) -> np.ndarray:
            return lfilter([self.gain], [1.0, -self._keep], values, axis=0,
                           zi=(self._keep * np.asarray(mean))[None, :])[0]

        shortest, longest = self._steps
        learning = np.flatnonzero((steps_s >= shortest) & (steps_s <= longest))
        means = np.repeat(np.asarray(self._mean)[None, :], len(positions), axis=0)
        if learning.size:
            first = stage(positions[learning], self._first)
            learned = stage(first, self._mean)
            self._first, self._mean = first[-1].tolist(), learned[-1].tolist()
            last_learned = np.searchsorted(learning, np.arange(len(positions)), side="right") - 1
            held = last_learned >= 0
            means[held] = learned[last_learned[held]]
        return positions - (means - np.asarray(self.reference))


def tracked_state(tracker: OffsetTracker, stamps: np.ndarray, positions: np.ndarray,
                  velocities: np.ndarray) -> np.ndarray:
    """[q, qdot] per sample of a whole recording, as the estimator sees it: the positions offset-tracked from its
    first sample (training, and naming a model's transitions after the fact)."""
    return state_vector(tracker.batch(positions, np.diff(stamps, prepend=np.nan)), velocities)


def state_vector(positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
    """[q, qdot] per sample: the state the per-window dynamics are fitted on."""
    return np.concatenate([positions, velocities], axis=-1)


def channel_columns(joint_indices: tuple[int, ...] | list[int], n_joints: int) -> list[int]:
    """Columns of a channel's joints in a [q, qdot] state of ``n_joints`` joints: its positions, then velocities."""
    return [*joint_indices, *(n_joints + j for j in joint_indices)]
