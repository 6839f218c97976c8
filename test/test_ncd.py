"""NCD on a switched system with known modes: it finds them without being told how many, deterministically."""

import numpy as np
import pytest

from ncd_ros.errors import InputDataError
from ncd_ros.method.ncd import NCD


def switched_oscillator(seed: int = 0, n: int = 3000):
    """A 2-D state rotating slowly in the upper half plane and fast in the lower one: the guard is y = 0."""
    rng = np.random.default_rng(seed)
    x = np.array([1.0, 0.0])
    states, modes = [], []
    for _ in range(n):
        mode = int(x[1] < 0)
        angle = 0.02 if mode == 0 else 0.08
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        states.append(x)
        modes.append(mode)
        x = rotation @ x * (1.0 + 0.001 * rng.normal())
        x /= np.linalg.norm(x)
    return np.array(states), np.array(modes)


def agreement(labels: np.ndarray, truth: np.ndarray) -> float:
    """Accuracy up to a relabelling of two modes."""
    direct = np.mean(labels == truth)
    return max(direct, 1 - direct)


def test_ncd_recovers_the_guard_of_a_switched_system():
    states, truth = switched_oscillator()
    model = NCD(basis="constant+linear", window=10, step=5, min_cluster_size=20).fit(states)
    assert model.n_modes_ == 2
    assert agreement(model.labels_, truth) > 0.97
    held_out, held_truth = switched_oscillator(seed=1)
    assert agreement(model.predict(held_out), held_truth) > 0.97
    assert len(model.mode_operators_) == 2


def test_ncd_is_deterministic():
    states, _ = switched_oscillator()
    first = NCD(window=10, step=5).fit(states)
    second = NCD(window=10, step=5).fit(states)
    np.testing.assert_array_equal(first.indicator_.weights, second.indicator_.weights)
    np.testing.assert_array_equal(first.labels_, second.labels_)


def test_ncd_says_so_when_there_are_no_modes_or_too_few_windows():
    rng = np.random.default_rng(3)
    with pytest.raises(InputDataError, match="windows"):
        NCD(window=10, step=5, min_cluster_size=10).fit(rng.normal(size=(60, 2)))
    still = np.cumsum(rng.normal(scale=1e-3, size=(2000, 2)), axis=0)
    with pytest.raises(InputDataError, match=r"single cluster|no modes|separates"):
        NCD(window=10, step=5, min_cluster_size=50).fit(still)


def test_a_scikit_learn_without_the_pca_solver_is_named_with_the_fix(monkeypatch):
    """Ubuntu 24.04's scikit-learn 1.4 ended `ncd train` in its own parameter-validation traceback."""
    import ncd_ros.method.ncd as ncd_module
    from ncd_ros.errors import NcdError

    states, _ = switched_oscillator()
    monkeypatch.setattr(ncd_module, "SKLEARN_VERSION", "1.4.1.post1")
    with pytest.raises(NcdError, match=r"scikit-learn 1\.4\.1\.post1 is older than 1\.5.*requirements-robot\.txt"):
        NCD(window=10, step=5).fit(states)
    monkeypatch.setattr(ncd_module, "SKLEARN_VERSION", "1.5.0")
    assert NCD(window=10, step=5).fit(states).n_modes_ >= 1
