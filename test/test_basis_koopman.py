"""Lifts and Koopman fits: shapes, names, one-sample == batch, and recovery of known linear dynamics."""

import numpy as np
import pytest

from ncd_ros.method.basis import Basis
from ncd_ros.method.koopman import fit_operator, window_operators, window_starts


def test_spec_round_trip_feature_count_and_names():
    basis = Basis.from_spec("constant+linear+quadratic+trig:2", 3)
    assert Basis.from_spec(basis.spec, 3) == basis
    # 1 + 3 + 6 (all degree-2 monomials of 3 inputs) + 2 * 3
    assert basis.n_features == 16
    names = basis.feature_names(["a", "b", "c"])
    assert names[:4] == ["1", "a", "b", "c"] and "a*b" in names and "sin(2*c)" in names
    assert Basis.from_spec("quadratic:squares", 3).n_features == 3
    assert Basis.from_spec("cubic", 2).n_features == 4


def test_one_sample_lift_equals_the_batch_row():
    basis = Basis.from_spec("constant+linear+quadratic:squares+cubic+trig", 4)
    x = np.random.default_rng(0).normal(size=(50, 4))
    batch = basis.transform(x)
    np.testing.assert_array_equal(np.vstack([basis.transform(row) for row in x]), batch)
    np.testing.assert_allclose(batch[:, 5:9], x**2)


@pytest.mark.parametrize("spec", ["linear+bogus", "quadratic:cross", ""])
def test_bad_specs_are_rejected_with_the_term_named(spec):
    with pytest.raises(ValueError, match=r"basis|empty"):
        Basis.from_spec(spec, 2)


def test_fit_operator_recovers_a_linear_map_and_control_columns():
    rng = np.random.default_rng(1)
    a = np.array([[0.9, 0.2], [-0.1, 0.95]])
    b = np.array([[0.0], [0.5]])
    x = rng.normal(size=(200, 2))
    u = rng.normal(size=(200, 1))
    k = fit_operator(np.hstack([x, u]), x @ a.T + u @ b.T)
    np.testing.assert_allclose(k, np.hstack([a, b]), atol=1e-10)


def test_window_operators_equal_separate_fits_and_ridge_shrinks():
    rng = np.random.default_rng(2)
    z = rng.normal(size=(120, 3))
    starts = window_starts(len(z) - 1, window=20, step=7)
    batched = window_operators(z[:-1], z[1:], starts, 20, ridge=1e-3)
    for start, k in zip(starts, batched, strict=True):
        np.testing.assert_allclose(k, fit_operator(z[start:start + 20], z[start + 1:start + 21], 1e-3), atol=1e-10)
    loose = fit_operator(z[:-1], z[1:], 0.0)
    tight = fit_operator(z[:-1], z[1:], 10.0)
    assert np.linalg.norm(tight) < np.linalg.norm(loose)
    assert window_starts(5, 10, 2).size == 0
