"""Learning the SLIP hopper's hybrid model from expert data (:func:`train`).

NCD clusters 80 ms windows of (state, control) into modes and gives first labels; clusters that one model
explains as well as their own are merged; samples are then relabelled by which mode's model explains their
step best (a few rounds, since cleaner labels give cleaner models); the linear SVM indicator and the per-mode
models are fitted on those labels. The result is a :class:`ncd_ros.slip.model.HybridKoopmanModel`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import chi2
from sklearn.preprocessing import StandardScaler
from sklearn.svm import LinearSVC

from ncd_ros.errors import InputDataError
from ncd_ros.method.indicator import LinearIndicator
from ncd_ros.method.koopman import fit_operator
from ncd_ros.method.ncd import NCD
from ncd_ros.slip.dynamics import STANCE, observation
from ncd_ros.slip.expert import Trajectory
from ncd_ros.slip.model import HybridKoopmanModel, control_features

DEFAULT_NCD = {
    "basis": "constant+linear",
    "window": 8,
    "step": 1,
    "ridge": 1e-4,
    "n_components": 6,
    "min_cluster_size": 30,
    "min_samples": None,
    "svm_c": 100.0,
    "random_state": 0,
    "model_basis": "constant+linear+quadratic",
}
"""NCD design choices for the hopper. Windows see an affine lift: flight is exactly affine in the body-frame
state and control, so flight windows share one operator, while stance windows (a nonlinear spring) differ; a
quadratic lift would give 17 regressors against 8 pairs per window and split the modes into many clusters.
The indicator and per-mode models use the quadratic lift, which holds the guard (``l_s^2 = dx^2 + z^2``) as a
linear function. Windows of 8 pairs (80 ms) are well inside the shortest mode (stance, ~0.3 s); the ridge
keeps window fits consistent where the controller's feedback makes the control collinear with the state;
``svm_c`` is high because the labels the SVM finally sees have been cleaned by dynamics (see :func:`train`)."""


def fit_mode_models(regressors: np.ndarray, standard: np.ndarray, labels: np.ndarray, n_modes: int,
                    ridge: float) -> np.ndarray:
    """Per-mode operators [A | B] from the snapshot pairs whose both samples carry that mode's label (a pair
    spanning a switch mixes two vector fields); they predict the next standardised state."""
    operators = []
    for mode in range(n_modes):
        inside = _within_mode(labels, mode)
        operators.append(fit_operator(regressors[:-1][inside], standard[1:][inside], ridge))
    return np.stack(operators)


def _within_mode(labels: np.ndarray, mode: int) -> np.ndarray:
    """The snapshot pairs whose both samples carry ``mode``; with fewer than two the mode has no dynamics (nor a
    residual spread) to learn, and the operator fit, or the division by its spread, would fail on it."""
    inside = (labels[:-1] == mode) & (labels[1:] == mode)
    if inside.sum() < 2:
        raise InputDataError(f"learned mode {mode} holds fewer than two pairs of consecutive samples to fit its "
                             "dynamics on: the data do not separate the modes (more data helps)")
    return inside


def relabel_by_dynamics(residuals: np.ndarray, labels: np.ndarray, n_modes: int) -> np.ndarray:
    """Sample labels from which mode's model explains each snapshot pair best.

    Window labels blur every switch over a window, and near the SLIP guard both vector fields agree (the spring
    force vanishes at rest length), so only the controls' effects tell the modes apart: a pair is given the mode
    whose one-step residual, scaled by that mode's residual spread, is smallest. Where consecutive pairs
    disagree, the switch happened inside one of them (the worse explained, if it is worse than pure pairs get),
    and a sample belongs to the mode in force at its own time: the mode of the pair before it if the pair
    leaving it is the mixed one.
    ``residuals`` is (pairs, modes, n); ``labels`` the current sample labels (for the spreads).
    """
    spread = np.stack([residuals[_within_mode(labels, m), m].std(axis=0) for m in range(n_modes)])
    misfit = np.sqrt(((residuals / spread[None]) ** 2).sum(axis=2))
    pair_mode, pair_misfit = misfit.argmin(axis=1), misfit.min(axis=1)
    relabelled = np.append(pair_mode, pair_mode[-1])
    switch = np.flatnonzero(pair_mode[1:] != pair_mode[:-1]) + 1
    # a pure pair's misfit is the norm of n unit residuals: beyond its 99th percentile the pair is mixed
    mixed = pair_misfit > np.sqrt(chi2.ppf(0.99, residuals.shape[2]))
    leaving_is_mixed = switch[mixed[switch] & (pair_misfit[switch] > pair_misfit[switch - 1])]
    relabelled[leaving_is_mixed] = pair_mode[leaving_is_mixed - 1]
    return relabelled


def merge_equivalent_modes(regressors: np.ndarray, standard: np.ndarray, labels: np.ndarray, ridge: float,
                           ratio: float) -> np.ndarray:
    """Merge clusters that one model explains about as well as their own models do: HDBSCAN can split one
    vector field into several clusters where the controller's feedback, not the dynamics, makes the per-window
    fits differ. Agglomerative: while a pooled fit of two clusters leaves, on each of them, a squared residual
    within ``ratio`` of its own model's, merge the closest such pair. Returns dense labels."""
    labels = labels.copy()
    inputs, targets = regressors[:-1], standard[1:]

    def errors(inside: np.ndarray, parts: list[np.ndarray]) -> list[float]:
        operator = fit_operator(inputs[inside], targets[inside], ridge)
        return [float(np.sum((targets[part] - inputs[part] @ operator.T) ** 2)) for part in parts]

    while labels.max() > 0:
        own = [_within_mode(labels, m) for m in range(int(labels.max()) + 1)]
        alone = [errors(inside, [inside])[0] for inside in own]
        best, pair = ratio, None
        for i in range(len(own)):
            for j in range(i + 1, len(own)):
                pooled = errors(own[i] | own[j], [own[i], own[j]])
                worst = max(pooled[0] / alone[i], pooled[1] / alone[j])
                if worst < best:
                    best, pair = worst, (i, j)
        if pair is None:
            break
        labels[labels == pair[1]] = pair[0]
        labels[labels > pair[1]] -= 1
    return labels


def _residuals(operators: np.ndarray, regressors: np.ndarray, standard: np.ndarray) -> np.ndarray:
    """One-step residual of every pair under every mode's model: (pairs, modes, n)."""
    return standard[1:, None, :] - np.einsum("mij,tj->tmi", operators, regressors[:-1])


def fit_indicator(lifted: np.ndarray, labels: np.ndarray, ncd: NCD) -> LinearIndicator:
    """The same linear SVM as NCD's (its C and seed), on the refined labels."""
    scaler = StandardScaler().fit(lifted)
    svm = LinearSVC(C=ncd.svm_c, random_state=ncd.random_state, max_iter=20000)
    svm.fit(scaler.transform(lifted), labels)
    return LinearIndicator.from_svm(svm, scaler, len(svm.classes_))


def train(
    trajectory: Trajectory,
    merge_ratio: float = 2.0,
    model_ridge: float = 1e-6,
    relabel_rounds: int = 6,
    **ncd_params: object,
) -> HybridKoopmanModel:
    """NCD on the body-frame observations with the control appended -> the learned hybrid model.

    NCD gives the modes and a first indicator; per-mode models with the bilinear control features (see
    :func:`control_features`) then relabel the samples by dynamics (:func:`relabel_by_dynamics`), the
    indicator is refitted on those labels and the per-mode models on the indicator's modes. The analytic modes
    are used only to name which learned modes are stance (for scoring and plots), never to fit anything.
    """
    params: dict[str, Any] = {**DEFAULT_NCD, **ncd_params}
    observations = observation(trajectory.states)
    ncd = NCD(**params).fit(observations, U=trajectory.controls)
    standard = ncd.scaler_.transform(observations)
    lifted = ncd.lift(observations)
    regressors = np.hstack([lifted, control_features(standard, trajectory.controls)])
    labels = merge_equivalent_modes(regressors, standard, ncd.labels_, model_ridge, merge_ratio)
    n_modes = int(labels.max()) + 1
    for _ in range(relabel_rounds):  # each round's labels give cleaner models for the next
        operators = fit_mode_models(regressors, standard, labels, n_modes, model_ridge)
        labels = relabel_by_dynamics(_residuals(operators, regressors, standard), labels, n_modes)
    indicator = fit_indicator(lifted, labels, ncd)
    labels = indicator.predict(lifted)
    n_modes = len(indicator.bias)
    if len(np.unique(labels)) != n_modes:
        raise InputDataError("after relabelling by dynamics a mode vanished: the data do not separate the modes")
    stance_fraction = np.array([np.mean(trajectory.modes[labels == mode] == STANCE) for mode in range(n_modes)])
    return HybridKoopmanModel(
        basis_spec=ncd.model_lift_.spec,
        mean=ncd.scaler_.mean_.copy(),
        scale=ncd.scaler_.scale_.copy(),
        indicator_weights=indicator.weights,
        indicator_bias=indicator.bias,
        operators=fit_mode_models(regressors, standard, labels, n_modes, model_ridge),
        dt=trajectory.dt,
        stance_modes=stance_fraction > 0.5,
        observation_low=np.percentile(observations, 2, axis=0),
        observation_high=np.percentile(observations, 98, axis=0),
    )


def indicator_accuracy(model: HybridKoopmanModel, trajectory: Trajectory) -> float:
    """Fraction of samples whose learned mode (stance or flight) matches the analytic guard."""
    predicted = model.predict_stance(observation(trajectory.states))
    return float(np.mean(predicted == (trajectory.modes == STANCE)))
