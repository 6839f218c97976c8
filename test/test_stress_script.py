"""``scripts/stress_gait.py``: every condition is the perturbation it names, on the windows the docs state."""

import importlib.util
import math
import sys

import numpy as np
import pytest
from conftest import REPO


@pytest.fixture(scope="module")
def stress():
    sys.path.insert(0, str(REPO / "scripts"))  # where a script run as one finds its neighbours (provenance)
    try:
        spec = importlib.util.spec_from_file_location("stress_gait", REPO / "scripts" / "stress_gait.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # its dataclasses look their module up there
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(REPO / "scripts"))
    return module


@pytest.fixture(scope="module")
def prepared(stress, walking_dir):
    from ncd_ros.data.walking_csv import read_walking_table

    tables = {name: read_walking_table(walking_dir / f"{name}.csv") for name in (stress.PRE, stress.POST)}
    variants = stress.degraded(tables, fast=True)
    return tables, variants, stress.training_windows(variants, stress.PRE)


def test_every_condition_perturbs_what_it_names(stress, prepared):
    tables, variants, _ = prepared
    trials = stress.trials(tables, variants, stress.PRE, stress.PRE)
    assert list(trials) == ["original", "cadence x0.8", "cadence x1.25", "noise 0.2 deg", "quantised 0.05 deg",
                            "offset +10 deg", "150 Hz", *(f"{n} strides" for n in stress.STRIDES)]
    original = trials["original"].test
    assert trials["original"].test_start == 25.0
    for factor in (0.8, 1.25):
        stretched = trials[f"cadence x{factor:g}"]
        assert stretched.train == "original" and stretched.test_start == pytest.approx(25.0 * factor)
        assert stretched.test.joints.duration == pytest.approx(original.joints.duration * factor, abs=0.02)
    shift = trials["offset +10 deg"].test.joints.positions - original.joints.positions
    assert trials["offset +10 deg"].train == "original" and np.allclose(shift, math.radians(10.0))
    noise = trials["noise 0.2 deg"].test.joints.positions - original.joints.positions
    assert np.std(noise) == pytest.approx(math.radians(0.2), rel=0.05)
    step = math.radians(0.05)
    quantised = trials["quantised 0.05 deg"].test.joints.positions / step
    assert np.allclose(quantised, np.round(quantised))
    assert round(1.0 / np.median(np.diff(trials["150 Hz"].test.joints.stamps))) == 150


def test_the_learning_curve_trains_on_n_strides_and_scores_one_window(stress, prepared):
    tables, variants, windows = prepared
    stride = stress.median_stride_s(variants["original"][stress.PRE])
    assert 1.0 < stride < 1.6  # the Moore subject's stride, about 1.3 s
    for n in stress.STRIDES:
        assert windows[f"{n} strides"].joints.duration == pytest.approx(n * stride, abs=0.02)
    curve_a = {stress.trials(tables, variants, stress.PRE, stress.PRE)[f"{n} strides"].test_start
               for n in stress.STRIDES}
    curve_b = {stress.trials(tables, variants, stress.PRE, stress.POST)[f"{n} strides"].test_start
               for n in stress.STRIDES}
    assert len(curve_a) == 1 and curve_a.pop() == pytest.approx(5.0 + 30 * stride) and curve_b == {0.0}


def test_the_table_has_one_cell_per_case(stress):
    rows = [{"case": case, "condition": "original", "method": "ncd", "fp_pct": 0.0, "fn_pct": 4.2, "mae_ms": 7.94}
            for case, _, _ in stress.CASES[:2]]
    lines = stress.markdown(rows)
    assert lines[0] == "| condition | method | Moore pre A | Moore post B | van der Zee A |"
    assert lines[2] == "| original | ncd | 0.0 / 4.2 / 7.9 | 0.0 / 4.2 / 7.9 | - |"
