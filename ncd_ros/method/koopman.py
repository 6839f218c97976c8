"""Least-squares Koopman operators (EDMD): K = A G^+ on lifted snapshot pairs, for one window or many at once.

Rows are samples: ``z0[k] = Psi(x_k)`` and ``z1[k] = Psi(x_{k+1})``; the operator maps column vectors,
``Psi(x_{k+1}) ~= K @ Psi(x_k)``. With a control ``u_k`` appended to the lift the operator splits as
``[A | B]``: ``Psi(x_{k+1}) ~= A Psi(x_k) + B u_k`` (the form the SLIP MPC rolls forward).
"""

from __future__ import annotations

import numpy as np


def fit_operator(z0: np.ndarray, z1: np.ndarray, ridge: float = 0.0, weights: np.ndarray | None = None) -> np.ndarray:
    """K minimising sum_k w_k ||z1_k - K z0_k||^2 + ridge ||K||^2 (per sample); shape (N1, N0)."""
    w = np.ones(len(z0)) if weights is None else np.asarray(weights, dtype=float)
    total = w.sum()
    if total <= 0:
        raise ValueError("no samples (or zero total weight) to fit a Koopman operator on")
    g = (z0 * w[:, None]).T @ z0 / total
    a = (z1 * w[:, None]).T @ z0 / total
    return _solve(a, g, ridge)


def _solve(a: np.ndarray, g: np.ndarray, ridge: float) -> np.ndarray:
    """A (G + ridge I)^+, batched over leading axes; pinv keeps rank-deficient windows finite."""
    n = g.shape[-1]
    regularised = g + ridge * np.eye(n)
    if ridge > 0:
        # G + ridge I is symmetric positive definite: solve (G + rI) K^T = A^T.
        return np.swapaxes(np.linalg.solve(regularised, np.swapaxes(a, -1, -2)), -1, -2)
    return a @ np.linalg.pinv(regularised, hermitian=True)


def window_starts(n_pairs: int, window: int, step: int) -> np.ndarray:
    """First pair index of every complete window of ``window`` snapshot pairs, ``step`` apart."""
    if window < 1 or step < 1:
        raise ValueError("window and step must be at least one sample")
    if n_pairs < window:
        return np.zeros(0, dtype=np.intp)
    return np.arange(0, n_pairs - window + 1, step, dtype=np.intp)


def window_operators(
    z0: np.ndarray, z1: np.ndarray, starts: np.ndarray, window: int, ridge: float = 0.0
) -> np.ndarray:
    """One operator per window [s, s + window) of snapshot pairs, all at once; shape (S, N1, N0).

    Cumulative sums of the per-pair outer products make every window's G and A a difference of two
    prefix sums, so the cost is one pass over the data plus one batched solve, whatever the overlap.
    """
    outer_g = np.einsum("ti,tj->tij", z0, z0)
    outer_a = np.einsum("ti,tj->tij", z1, z0)
    prefix_g = np.concatenate([np.zeros((1, *outer_g.shape[1:])), np.cumsum(outer_g, axis=0)])
    prefix_a = np.concatenate([np.zeros((1, *outer_a.shape[1:])), np.cumsum(outer_a, axis=0)])
    g = (prefix_g[starts + window] - prefix_g[starts]) / window
    a = (prefix_a[starts + window] - prefix_a[starts]) / window
    return _solve(a, g, ridge)
