"""Ground-truth foot contact and gait events from force or contact signals (pure numpy).

As in the paper's validation, contact is ``force > threshold`` and a heel strike / toe-off is a rising /
falling edge of contact. Two guards keep sensor chatter from inventing events:

* hysteresis: a change of state only counts once the force has gone past ``threshold ± hysteresis``;
  the edge is then dated back to where the force crossed ``threshold`` itself, so a clean signal gives
  exactly the events of the plain threshold and the guard never delays an event;
* minimum duration: an interior contact or no-contact phase shorter than ``min_duration`` is merged into
  its neighbours (the first and last phases are cut by the recording, so their length says nothing).

Defaults, from the signal rather than from event counts: the vertical force of the dev recordings has a
sample-to-sample noise of 4-6 N (std of the residual from a 9-sample Savitzky-Golay fit, in swing and in
stance), so a 20 N half-band (about 4 sigma; 30-70 N around the 50 N threshold) is never crossed by noise
alone yet far inside the 0 -> ~800 N loading swing. Real stance and swing phases last 0.2 s or more even in
running, chatter lasts a few samples, so 0.1 s separates them at any sampling rate.

Event time: from a force signal, where the force crosses ``threshold`` between the last sample before the edge
and the first past it (linear interpolation, a sub-sample time); from a binary contact signal, which says nothing
between samples, the stamp of the first sample past the edge (the first contact sample for a heel strike, the
first no-contact sample for a toe-off). A sample is 7-10 ms at 100-150 Hz, the size of the timing errors being
scored: with the first-sample time every truth event lies on the sample grid, 0-1 sample after the crossing, so a
detector that fires on samples too scores exact hits by construction, and one that times its events between
samples is charged the truth's own quantisation (docs/decisions.md). On the dev recordings decimated by two, the
interpolated events stay within 0.6-1.9 ms (mean absolute) of the full-rate ones; first-sample events move by
half a sample (4.2-5 ms).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ncd_ros.data.recording import ContactTruth
from ncd_ros.vocabulary import SIDES

FORCE_THRESHOLD_N = 50.0
HYSTERESIS_N = 20.0
MIN_DURATION_S = 0.1


def _run_bounds(flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and (exclusive) end indices of the runs of equal values in ``flags``."""
    starts = np.flatnonzero(np.r_[True, flags[1:] != flags[:-1]])
    ends = np.r_[starts[1:], flags.size]
    return starts, ends


def _schmitt(force: np.ndarray, threshold: float, hysteresis: float) -> np.ndarray:
    """``force > threshold``, where a run only changes the state if it passes ``threshold ± hysteresis``."""
    raw = force > threshold
    on = force > threshold + hysteresis
    off = force < threshold - hysteresis
    index = np.arange(force.size, dtype=np.int32 if force.size < 2**31 else np.int64)  # half the memory of an hour
    decisive = np.where(on | off, index, -1)
    last_decisive = np.maximum.accumulate(decisive)
    state = np.where(last_decisive >= 0, on[np.maximum(last_decisive, 0)], raw[0])
    # Date each state change back to the start of its raw run: every sample takes the state reached at the
    # end of the raw run it belongs to.
    starts, ends = _run_bounds(raw)
    return np.repeat(state[ends - 1], ends - starts)


def debounce(stamps: np.ndarray, contact: np.ndarray, min_duration: float = MIN_DURATION_S) -> np.ndarray:
    """Merge interior contact / no-contact phases shorter than ``min_duration`` seconds into their neighbours.

    The shortest phase goes first, so two chattering edges collapse into one phase rather than
    cascading through their neighbours.
    """
    contact = np.asarray(contact, dtype=bool).copy()
    stamps = np.asarray(stamps, dtype=np.float64)
    while contact.size:
        starts, ends = _run_bounds(contact)
        if starts.size < 3:
            break
        interior = slice(1, -1)
        lengths = stamps[ends[interior]] - stamps[starts[interior]]
        shortest = int(np.argmin(lengths))
        if lengths[shortest] >= min_duration:
            break
        run = shortest + 1
        contact[starts[run]:ends[run]] = not contact[starts[run]]
    return contact


def contact_from_force(stamps: np.ndarray, force: np.ndarray, threshold: float = FORCE_THRESHOLD_N,
                       hysteresis: float = HYSTERESIS_N, min_duration: float = MIN_DURATION_S) -> np.ndarray:
    """Binary foot contact from vertical ground reaction force (N), with hysteresis and debouncing."""
    force = np.asarray(force, dtype=np.float64)
    if force.size == 0:
        return np.zeros(0, dtype=bool)
    return debounce(stamps, _schmitt(force, threshold, hysteresis), min_duration)


def contact_events(stamps: np.ndarray, contact: np.ndarray, force: np.ndarray | None = None,
                   threshold: float = FORCE_THRESHOLD_N) -> tuple[np.ndarray, np.ndarray]:
    """Heel strikes (rising edges) and toe-offs (falling edges) of ``contact``.

    Without ``force``: the stamps of the first sample past each edge. With the force the contact came from: where
    it crosses ``threshold`` between the samples either side of each edge (the first sample past it where those
    two do not straddle the threshold: an edge the debouncing moved, a non-finite force).
    """
    stamps = np.asarray(stamps, dtype=np.float64)
    contact = np.asarray(contact, dtype=bool)
    change = np.flatnonzero(contact[1:] != contact[:-1]) + 1
    times = stamps[change] if force is None else _threshold_crossings(stamps, np.asarray(force, np.float64), change,
                                                                      threshold)
    rising = contact[change]
    return times[rising], times[~rising]


def _threshold_crossings(stamps: np.ndarray, force: np.ndarray, edges: np.ndarray, threshold: float) -> np.ndarray:
    """Where ``force`` crosses ``threshold`` between rows ``edges - 1`` and ``edges``, linearly."""
    before, after = force[edges - 1], force[edges]
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = (threshold - before) / (after - before)
    fraction = np.where(np.isfinite(fraction) & (fraction >= 0.0) & (fraction <= 1.0), fraction, 1.0)
    return stamps[edges - 1] + fraction * (stamps[edges] - stamps[edges - 1])


def truth_from_contact(contact: Mapping[str, tuple[np.ndarray, np.ndarray]], min_duration: float = MIN_DURATION_S,
                       force: Mapping[str, np.ndarray] | None = None,
                       threshold: float = FORCE_THRESHOLD_N) -> ContactTruth:
    """Contact truth from per-side binary contact signals (e.g. ``std_msgs/Bool`` topics), debounced.

    ``force[side]``, when given, is the force at that side's contact stamps that the contact was thresholded from
    (at ``threshold``): its events are then timed between samples (``contact_events``).
    """
    cleaned = {}
    events = {}
    for side in SIDES:
        if side not in contact:
            continue
        stamps, in_contact = contact[side]
        stamps = np.asarray(stamps, dtype=np.float64)
        in_contact = debounce(stamps, in_contact, min_duration)
        cleaned[side] = (stamps, in_contact)
        events[f"{side}_heel_strike"], events[f"{side}_toe_off"] = contact_events(
            stamps, in_contact, None if force is None else force.get(side), threshold)
    return ContactTruth(cleaned, events)


def truth_from_force(force: Mapping[str, tuple[np.ndarray, np.ndarray]], threshold: float = FORCE_THRESHOLD_N,
                     hysteresis: float = HYSTERESIS_N, min_duration: float = MIN_DURATION_S) -> ContactTruth:
    """Contact truth from per-side vertical force signals ``side -> (stamps, force_N)``."""
    contact = {side: (np.asarray(stamps, dtype=np.float64),
                      contact_from_force(stamps, values, threshold, hysteresis, min_duration=0.0))
               for side, (stamps, values) in force.items()}
    return truth_from_contact(contact, min_duration, {side: values for side, (_, values) in force.items()},
                              threshold)
