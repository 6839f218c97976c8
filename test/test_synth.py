"""The synthetic walker: deterministic, physiological, contact truth consistent with its own leg geometry."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from ncd_ros.data.bag_io import load_recording
from ncd_ros.data.recording import Recording
from ncd_ros.data.synth import (
    HIP_FOURIER,
    KNEE_FOURIER,
    WALKER_PRESETS,
    fourier_curve,
    gait_statistics,
    synthesize_walk,
    walker_params,
)
from ncd_ros.data.truth import contact_events, truth_from_force
from ncd_ros.vocabulary import SIDES


def _recording(walk) -> Recording:
    return Recording(walk.joints, truth_from_force(walk.force), "synthetic")


def test_same_seed_same_walk_other_seed_other_walk() -> None:
    first, again, other = (synthesize_walk(20, 100, seed) for seed in (3, 3, 4))
    np.testing.assert_array_equal(first.joints.positions, again.joints.positions)
    np.testing.assert_array_equal(first.force["left"][1], again.force["left"][1])
    assert not np.allclose(first.joints.positions, other.joints.positions)


def test_normative_curves_hit_the_documented_key_points() -> None:
    phase = np.linspace(0, 1, 1001)
    hip, knee = fourier_curve(HIP_FOURIER, phase), fourier_curve(KNEE_FOURIER, phase)
    assert hip[0] == pytest.approx(30, abs=1.5) and hip.min() == pytest.approx(-10, abs=1.5)
    assert knee[0] == pytest.approx(5, abs=1.5)
    assert 58 <= knee.max() <= 65 and 0.68 <= phase[np.argmax(knee)] <= 0.78
    loading = knee[phase < 0.3]
    assert 15 <= loading.max() <= 20


@pytest.mark.parametrize("preset", list(WALKER_PRESETS))
def test_every_preset_walks_with_one_stance_per_stride(preset: str) -> None:
    walk = synthesize_walk(40, 100, 1, walker_params(preset))
    recording = _recording(walk)
    stats = gait_statistics(recording)
    for side in SIDES:
        strikes, toe_offs = contact_events(walk.joints.stamps, walk.contact[side])
        # The force-based truth sees exactly the geometric contacts: no scuffing or chatter to debounce away.
        assert len(strikes) == len(recording.truth.events[f"{side}_heel_strike"])
        assert len(toe_offs) == len(recording.truth.events[f"{side}_toe_off"])
        assert 0.9 <= stats[side]["stride_s"] <= 1.7
        assert 45 <= stats[side]["stance_pct"] <= 70
        assert stats[side]["strides"] >= 40 / 1.7 - 3


def test_contact_edges_are_where_heel_and_ball_reach_and_leave_the_ground() -> None:
    walk = synthesize_walk(30, 200, 2)
    threshold = walk.params.contact_height_m
    stamps = walk.joints.stamps
    for side in SIDES:
        heel, ball = walk.heel_height[side], walk.ball_height[side]
        strikes, toe_offs = contact_events(stamps, walk.contact[side])
        strike_rows, toe_off_rows = np.searchsorted(stamps, strikes), np.searchsorted(stamps, toe_offs)
        # Heel strike: the heel comes down first, crossing the contact height between two samples.
        assert np.all(heel[strike_rows] < ball[strike_rows])
        assert np.all(heel[strike_rows] < threshold) and np.all(heel[strike_rows - 1] >= threshold)
        # Toe-off: the ball of the foot is the last point to leave.
        assert np.all(ball[toe_off_rows - 1] < heel[toe_off_rows - 1])
        assert np.all(ball[toe_off_rows] >= threshold) and np.all(ball[toe_off_rows - 1] < threshold)
        # The force rises at heel strike and falls at toe-off: the 50 N truth is within 15 ms of the geometry.
        truth = truth_from_force(walk.force)
        for name, geometric in ((f"{side}_heel_strike", strikes), (f"{side}_toe_off", toe_offs)):
            assert truth.events[name].size == geometric.size
            assert np.max(np.abs(truth.events[name] - geometric)) <= 0.015


def test_measurement_is_quantised_encoder_angles_with_offsets() -> None:
    walk = synthesize_walk(10, 100, 5)
    counts = walk.joints.positions / (2 * np.pi / walk.params.encoder_counts)
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    error = np.degrees(walk.joints.positions - walk.true_angles)
    offsets = np.median(error, axis=0)
    assert np.all(np.abs(offsets) <= walk.params.offset_deg + 0.1)
    assert np.all(np.std(error - offsets, axis=0) < 0.1)


def test_cli_bag_reads_back_with_truth_events_per_side(tmp_path) -> None:
    bag = tmp_path / "walk"
    done = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "synth-walk", str(bag), "--seconds", "12",
                           "--rate", "120", "--seed", "7", "--preset", "asymmetric", "--storage", "sqlite3"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    recording = load_recording(bag)
    walk = synthesize_walk(12, 120, 7, walker_params("asymmetric"))
    np.testing.assert_array_equal(recording.joints.positions, walk.joints.positions)
    assert len(recording.joints) == 12 * 120
    for name, times in recording.truth.events.items():
        assert times.size >= 8, name


def test_cli_rejects_bad_arguments_in_one_line(tmp_path) -> None:
    done = subprocess.run([sys.executable, "-m", "ncd_ros.cli", "synth-walk", str(tmp_path / "b"), "--rate", "0"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "--rate" in done.stderr
    assert not (tmp_path / "b").exists()


def test_gait_statistics_of_the_real_recordings_are_physiological(walking_dir) -> None:
    for path in sorted(walking_dir.glob("*.csv")):
        stats = gait_statistics(load_recording(path))
        for side in SIDES:
            assert 55 <= stats[side]["stance_pct"] <= 72, path
            assert 0.9 <= stats[side]["stride_s"] <= 1.7, path
            assert stats[side]["strides"] >= 35, path


@pytest.mark.benchmark
def test_print_realism_and_ncd_side_by_side(walking_dir, tmp_path) -> None:
    """The README comparison: gait statistics and NCD (train [5, 25) s, score [25, end)) on real vs synthetic."""
    from ncd_ros.evaluation.evaluation import evaluate, table_rows
    from ncd_ros.gait.training import GaitNCD

    bag = REPO / "bags" / "synth_walk"
    recordings = {path.stem: load_recording(path) for path in sorted(walking_dir.glob("*.csv"))}
    recordings["synth_walk"] = load_recording(bag) if bag.exists() else _recording(synthesize_walk(45, 100, 0))
    stats = {name: gait_statistics(recording) for name, recording in recordings.items()}
    keys = list(next(iter(stats.values()))["left"])
    print("\n| statistic | " + " | ".join(f"{name} {side}" for name in stats for side in SIDES) + " |")
    for key in keys:
        print(f"| {key} | " + " | ".join(f"{stats[name][side][key]:.2f}" for name in stats for side in SIDES) + " |")
    for name, recording in recordings.items():
        model = GaitNCD().fit(recording.window(5, 20)).model_
        report = evaluate(model, recording, start=25.0).report
        print(f"\n{name}: {model.n_modes} modes")
        print("\n".join(table_rows(report)))
        assert all(score["truth"] > 0 for score in report["events"].values())
