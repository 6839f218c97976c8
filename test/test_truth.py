"""Contact truth: edges, hysteresis, minimum duration, on hand-made signals and the dev recordings."""

from __future__ import annotations

import numpy as np
import pytest

from ncd_ros.data.truth import (
    FORCE_THRESHOLD_N,
    contact_events,
    contact_from_force,
    truth_from_contact,
    truth_from_force,
)
from ncd_ros.data.walking_csv import read_walking_table

RATE_HZ = 100.0


def plain_threshold_events(stamps, force, threshold=FORCE_THRESHOLD_N):
    """The paper's rule without any guard: edges of force > threshold, timed where the force crosses it."""
    contact = force > threshold
    change = np.flatnonzero(np.diff(contact.astype(int)))
    times = np.array([np.interp(threshold, sorted(force[[i, i + 1]]), stamps[[i, i + 1]] if force[i] < force[i + 1]
                                else stamps[[i + 1, i]]) for i in change])
    return times[contact[change + 1]], times[~contact[change + 1]]


def stance_force(n_strides=6, stride_s=1.2, stance_fraction=0.6, peak=800.0):
    """A half-sine stance load per stride, zero in swing."""
    stamps = np.arange(0.0, n_strides * stride_s, 1 / RATE_HZ)
    phase = (stamps % stride_s) / (stance_fraction * stride_s)
    force = np.where(phase < 1.0, peak * np.sin(np.pi * np.clip(phase, 0, 1)), 0.0)
    return stamps, force


def test_edges_are_timed_at_the_first_sample_past_them():
    stamps = np.arange(8) * 0.01
    contact = np.array([1, 1, 0, 0, 1, 1, 1, 0], dtype=bool)
    heel_strikes, toe_offs = contact_events(stamps, contact)
    np.testing.assert_array_equal(heel_strikes, [0.04])  # starting in contact is no heel strike
    np.testing.assert_array_equal(toe_offs, [0.02, 0.07])


def test_clean_signal_gives_exactly_the_plain_threshold_events():
    stamps, force = stance_force()
    truth = truth_from_force({"left": (stamps, force)})
    heel_strikes, toe_offs = plain_threshold_events(stamps, force)
    np.testing.assert_allclose(truth.events["left_heel_strike"], heel_strikes, rtol=0, atol=1e-9)
    np.testing.assert_allclose(truth.events["left_toe_off"], toe_offs, rtol=0, atol=1e-9)
    assert heel_strikes.size == toe_offs.size == 6  # one stance per stride


def test_chatter_inside_the_hysteresis_band_invents_no_event():
    stamps = np.arange(300) / RATE_HZ
    force = np.full(stamps.size, 0.0)
    force[100:200] = 600.0
    force[50:60] = [45, 55, 45, 55, 52, 48, 56, 44, 51, 49]  # hovering at 50 N in swing
    force[150:156] = [600, 44, 600, 45, 600, 600]  # brief dips to just under 50 N in stance
    contact = contact_from_force(stamps, force, min_duration=0.0)  # hysteresis alone
    heel_strikes, toe_offs = contact_events(stamps, contact)
    np.testing.assert_array_equal(heel_strikes, [1.0])
    np.testing.assert_array_equal(toe_offs, [2.0])
    assert plain_threshold_events(stamps, force)[0].size > 1  # the plain rule would have invented some


def test_a_change_is_dated_at_the_threshold_crossing_not_at_the_band():
    stamps = np.arange(10) / RATE_HZ
    force = np.array([0, 10, 55, 60, 65, 200, 400, 400, 400, 400], dtype=float)
    contact = contact_from_force(stamps, force)
    heel_strikes, _ = contact_events(stamps, contact)
    np.testing.assert_array_equal(heel_strikes, [0.02])  # 55 N passes 50 N; the 70 N band only confirms it
    # With the force, between the samples: 10 -> 55 N crosses 50 N at 40/45 of the step after 0.01 s.
    heel_strikes, _ = contact_events(stamps, contact, force)
    np.testing.assert_allclose(heel_strikes, [0.01 + 0.01 * 40 / 45])


def test_force_events_are_timed_between_samples_at_the_threshold_crossing():
    """A linear load and unload with known 50 N crossings: the events land on them, not on the next sample."""
    stamps = np.arange(0.0, 2.0, 1 / RATE_HZ)
    rise, fall = 0.5034, 1.4567  # crossings off the 10 ms grid
    force = np.clip(np.minimum(50.0 + 4000.0 * (stamps - rise), 50.0 - 4000.0 * (stamps - fall)), 0.0, 800.0)
    truth = truth_from_force({"left": (stamps, force)})
    np.testing.assert_allclose(truth.events["left_heel_strike"], [rise], atol=1e-9)
    np.testing.assert_allclose(truth.events["left_toe_off"], [fall], atol=1e-9)
    contact_only = truth_from_contact({"left": (stamps, force > FORCE_THRESHOLD_N)})
    np.testing.assert_allclose(contact_only.events["left_heel_strike"], [0.51])  # a Bool says nothing in between
    np.testing.assert_allclose(contact_only.events["left_toe_off"], [1.46])


def test_phases_shorter_than_min_duration_are_merged():
    stamps = np.arange(300) / RATE_HZ
    force = np.zeros(stamps.size)
    force[100:200] = 600.0
    force[40:45] = 500.0    # a 50 ms knock in swing
    force[150:153] = 0.0    # a 30 ms unloading in stance
    contact = contact_from_force(stamps, force, min_duration=0.1)
    heel_strikes, toe_offs = contact_events(stamps, contact)
    np.testing.assert_array_equal(heel_strikes, [1.0])
    np.testing.assert_array_equal(toe_offs, [2.0])
    kept = contact_from_force(stamps, force, min_duration=0.02)
    np.testing.assert_array_equal(contact_events(stamps, kept)[0], [0.4, 1.0, 1.53])  # both blips kept


def test_bool_contact_is_debounced_too():
    stamps = np.arange(200) / RATE_HZ
    contact = (stamps >= 0.5) & (stamps < 1.5)
    contact[120] = False  # a one-sample dropout of the switch
    truth = truth_from_contact({"right": (stamps, contact)})
    np.testing.assert_array_equal(truth.events["right_heel_strike"], [0.5])
    np.testing.assert_array_equal(truth.events["right_toe_off"], [1.5])
    assert set(truth.events) == {"right_heel_strike", "right_toe_off"}


@pytest.mark.parametrize("name", ["moore2015_s15_pre", "moore2015_s15_post"])
def test_dev_recordings_give_the_plain_50N_events(walking_dir, name):
    table = read_walking_table(walking_dir / f"{name}.csv")
    truth = table.truth()
    stamps = table.joints.stamps
    for side, force in table.force.items():
        heel_strikes, toe_offs = plain_threshold_events(stamps, force)
        np.testing.assert_allclose(truth.events[f"{side}_heel_strike"], heel_strikes, rtol=0, atol=1e-9)
        np.testing.assert_allclose(truth.events[f"{side}_toe_off"], toe_offs, rtol=0, atol=1e-9)
        duration = stamps[-1] - stamps[0]
        assert 0.8 < heel_strikes.size * 1.3 / duration < 1.2  # one per ~1.3 s stride (data README)


def test_extra_force_noise_changes_no_event_on_real_data(walking_dir):
    """Noise three times the recorded one makes the plain rule chatter; the guarded rule keeps the events."""
    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    stamps = table.joints.stamps
    force = table.force["left"]
    noisy = force + np.random.default_rng(0).normal(0.0, 15.0, force.size)
    clean_events = contact_events(stamps, contact_from_force(stamps, force))
    noisy_events = contact_events(stamps, contact_from_force(stamps, noisy))
    assert plain_threshold_events(stamps, noisy)[0].size > clean_events[0].size
    for clean, guarded in zip(clean_events, noisy_events, strict=True):
        assert guarded.size == clean.size
        assert np.max(np.abs(guarded - clean)) <= 0.03  # the noise may move a crossing by a few samples
