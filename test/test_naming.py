"""The search's folds and the switch tracks they name transitions on (no data files needed)."""

import numpy as np
import pytest

from ncd_ros.gait.estimator import DEFAULT_MAX_GAP_S, ModeFilter, crossing_time
from ncd_ros.gait.model import Channel
from ncd_ros.gait.naming import ALL_EDGES, ModeTrack
from ncd_ros.gait.training import SEARCH_FOLDS, TrainingData

RATE_HZ = 100.0


def ramp_track(n: int = 100) -> ModeTrack:
    """One joint whose angle rises through 0 at 0.505 s; a 2-mode channel whose mode 1 wins above 0."""
    stamps = np.arange(n) / RATE_HZ
    states = np.column_stack([stamps - 0.505, np.ones(n)])
    channel = Channel("left", (0,), "constant+linear", np.zeros(2), np.ones(2),
                      np.array([[0.0, -1.0, 0.0], [0.0, 1.0, 0.0]]), np.zeros(2))
    return ModeTrack(stamps, channel.modes(states), np.ones(n, dtype=bool), channel, states)


def switch_times(track: ModeTrack) -> list[float]:
    return [s.switch for s in track.switches(ModeFilter(1, 1, ALL_EDGES))]


def test_a_held_out_fold_does_not_join_the_modes_around_it():
    """Mode 0 before a held-out stretch and mode 1 after it are two runs, not a switch at its end (which would
    have no true time); across a hole no longer than the estimator's gap limit the filter runs on, as the
    estimator does, and the crossing is interpolated between the samples on either side."""
    track = ramp_track()
    assert switch_times(track) == [pytest.approx(0.505)]
    assert switch_times(track.outside(0.40, 0.60)) == []
    short = DEFAULT_MAX_GAP_S / 2
    assert switch_times(track.outside(0.505 - short / 2, 0.505 + short / 2)) == [pytest.approx(0.505)]


def test_tracks_share_their_crossing_times_and_get_the_estimators():
    track = ramp_track()
    first = switch_times(track)
    assert len(track.crossings) == 1
    fold = track.outside(0.0, 0.2)
    assert switch_times(fold) == first and fold.crossings is track.crossings and len(track.crossings) == 1
    assert first == [crossing_time(track.channel, 0, 1, 0.50, track.states[50].tolist(), 0.51,
                                   track.states[51].tolist())]


def test_the_folds_score_every_stamp_of_the_window_once():
    stamps = 5.0 + np.arange(2000) / RATE_HZ
    data = TrainingData(source="window", joint_names=("left_hip",), stamps=stamps, states=np.zeros((2000, 2)),
                        position_reference=(0.0,), valid=np.ones(2000, dtype=bool), truth={}, sample_rate_hz=RATE_HZ,
                        velocity_taps=5, measured=False, split=19.0)
    folds = data.folds()
    assert len(folds) == SEARCH_FOLDS
    scored = sum(((stamps >= start) & (stamps < end)).astype(int) for start, end in folds)
    assert (scored == 1).all()
    lengths = [end - start for start, end in folds]
    assert np.allclose(lengths, lengths[0])
