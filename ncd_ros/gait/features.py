"""The causal state the gait model sees: joint positions and velocities estimated from past samples only.

Encoders give positions; the paper's state also held velocities. They are estimated as the least-squares
slope over the last ``n`` samples (a causal, low-delay differentiator that tolerates encoder noise better than a
two-point difference). ``slope`` is the vectorised form (training, ``ncd evaluate``), ``window_slope`` the same
formula on one window in plain floats (the node, one sample at a time); both take times relative to the window's
first stamp, so epoch stamps (1.7e9 s, 0.2 us resolution) cost no precision and both give the same numbers up
to rounding.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import mul

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view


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


def state_vector(positions: np.ndarray, velocities: np.ndarray, efforts: np.ndarray | None = None) -> np.ndarray:
    """[q, qdot(, effort)] per sample: the state the per-window dynamics are fitted on."""
    parts = [positions, velocities] if efforts is None else [positions, velocities, efforts]
    return np.concatenate(parts, axis=-1)


def channel_columns(joint_indices: tuple[int, ...] | list[int], n_joints: int) -> list[int]:
    """Columns of a channel's joints in a [q, qdot] state of ``n_joints`` joints: its positions, then velocities."""
    return [*joint_indices, *(n_joints + j for j in joint_indices)]
