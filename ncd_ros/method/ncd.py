"""NCD, Nonparametric Clustering of Dynamics: modes of a hybrid system from data, with no labels and no mode count.

Fit a local Koopman operator on each short window of a trajectory, cluster the operators with HDBSCAN, give
each sample the label of the windows that cover it, then train a linear SVM on the lifted state: that SVM is
the learned guard (indicator) and alone gives the mode at run time. Per-mode operators, fitted on each mode's
samples, complete the hybrid model (``mode_operators_``; the SLIP MPC fits its own per-mode models on the
controlled state, ``slip.learn``).
"""

from __future__ import annotations

import re

import hdbscan
import numpy as np
import sklearn
from sklearn.base import BaseEstimator
from sklearn.decomposition import PCA
from sklearn.preprocessing import StandardScaler
from sklearn.svm import LinearSVC

from ncd_ros.errors import InputDataError, NcdError
from ncd_ros.method.basis import Basis
from ncd_ros.method.indicator import LinearIndicator
from ncd_ros.method.koopman import fit_operator, window_operators, window_starts

NOISE = -1
# PCA's covariance_eigh solver, which the clustering uses (the fastest on its tall summaries), came with
# scikit-learn 1.5; Ubuntu 24.04's python3-sklearn is 1.4.
MIN_SKLEARN = (1, 5)
SKLEARN_VERSION = sklearn.__version__


def check_sklearn() -> None:
    """NcdError with the fix when the installed scikit-learn is too old, instead of its parameter error."""
    if tuple(int(part) for part in re.findall(r"\d+", SKLEARN_VERSION)[:2]) < MIN_SKLEARN:
        raise NcdError(f"scikit-learn {SKLEARN_VERSION} is older than {'.'.join(map(str, MIN_SKLEARN))}, which "
                       "ncd_ros needs to cluster: install the pins of requirements.txt (requirements-robot.txt on "
                       "a robot)")


def pair_mask(segments: np.ndarray | None, n_samples: int) -> np.ndarray:
    """True where samples k and k+1 belong to the same continuous segment (a snapshot pair may be formed)."""
    if segments is None:
        return np.ones(n_samples - 1, dtype=bool)
    return segments[1:] == segments[:-1]


class NCD(BaseEstimator):
    """Unsupervised hybrid-mode segmentation of a trajectory (time-ordered samples ``X``, optional control ``U``).

    Parameters are the method's design space (the paper fixes none of them): the lift ``basis`` (a spec for
    ``ncd_ros.method.basis.Basis``), ``window`` and ``step`` in samples, the ``ridge`` of the per-window fits,
    ``n_components`` of the PCA summary that HDBSCAN clusters, HDBSCAN's ``min_cluster_size`` /
    ``min_samples`` (None: HDBSCAN's default), and the SVM's ``svm_c``. The SVM trains on at most
    ``max_svm_samples`` evenly spaced labelled samples: at 500 Hz neighbouring samples add little but time.
    ``model_basis`` (None: ``basis``) is the lift of the indicator and the per-mode operators: a short window
    supports only a few regressors, while the guard and the per-mode dynamics may need a richer lift.
    """

    def __init__(
        self,
        basis: str = "constant+linear",
        window: int = 10,
        step: int = 5,
        ridge: float = 1e-3,
        n_components: int = 6,
        min_cluster_size: int = 10,
        min_samples: int | None = None,
        svm_c: float = 1.0,
        max_svm_samples: int | None = 4000,
        random_state: int = 0,
        model_basis: str | None = None,
    ) -> None:
        self.basis = basis
        self.window = window
        self.step = step
        self.ridge = ridge
        self.n_components = n_components
        self.min_cluster_size = min_cluster_size
        self.min_samples = min_samples
        self.svm_c = svm_c
        self.max_svm_samples = max_svm_samples
        self.random_state = random_state
        self.model_basis = model_basis

    # --- fitting -------------------------------------------------------------------------------------------
    def fit(self, X: np.ndarray, U: np.ndarray | None = None, segments: np.ndarray | None = None) -> NCD:
        """Segment ``X`` (T, n); ``segments`` (T,) ids keep windows and pairs from crossing gaps."""
        check_sklearn()
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or not np.isfinite(X).all():
            raise InputDataError("NCD needs a finite 2-D array of samples (time x state)")
        self.scaler_ = StandardScaler().fit(X)
        self.lift_ = Basis.from_spec(self.basis, X.shape[1])
        self.model_lift_ = Basis.from_spec(self.model_basis or self.basis, X.shape[1])
        lifted = self.lift_.transform(self.scaler_.transform(X))
        pairs = pair_mask(segments, len(X))
        starts = self._valid_window_starts(pairs)
        if len(starts) < 2 * self.min_cluster_size:
            raise InputDataError(
                f"only {len(starts)} windows of {self.window} samples in {len(X)} samples: need at least "
                f"{2 * self.min_cluster_size} (a longer recording, or a shorter window)"
            )
        z0, z1 = self._snapshot_pairs(lifted, U)
        operators = window_operators(z0, z1, starts, self.window, self.ridge)
        self.window_starts_ = starts
        self.window_labels_, self.window_probabilities_ = self._cluster(operators)
        sample_labels = self._propagate(len(X), starts)
        labelled = np.flatnonzero(sample_labels != NOISE)
        if self.max_svm_samples is not None and len(labelled) > self.max_svm_samples:
            labelled = labelled[np.linspace(0, len(labelled) - 1, self.max_svm_samples).astype(int)]
        classes = np.unique(sample_labels[labelled])
        if self.model_basis is not None:
            lifted = self.model_lift_.transform(self.scaler_.transform(X))
            z0, z1 = self._snapshot_pairs(lifted, U)
        if len(classes) < 2:
            raise InputDataError(
                "the windows' dynamics form a single cluster: no distinct modes to learn "
                "(is the subject moving in this window?)"
            )
        svm_scaler = StandardScaler().fit(lifted[labelled])
        svm = LinearSVC(C=self.svm_c, random_state=self.random_state, max_iter=20000)
        svm.fit(svm_scaler.transform(lifted[labelled]), sample_labels[labelled])
        indicator = LinearIndicator.from_svm(svm, svm_scaler, len(classes))  # row i is cluster classes[i]
        # A cluster the SVM never predicts has no samples to give it dynamics: drop its row, keep the ids dense.
        rows = np.unique(indicator.predict(lifted))
        if len(rows) < 2:
            raise InputDataError("the learned indicator separates no modes (is the subject moving in this window?)")
        self.indicator_ = LinearIndicator(indicator.weights[rows], indicator.bias[rows])
        self.n_modes_ = len(rows)
        self.labels_ = self.indicator_.predict(lifted)
        self.mode_operators_ = self._mode_operators(z0, z1, pairs, self.labels_, classes[rows])
        return self

    def _valid_window_starts(self, pairs: np.ndarray) -> np.ndarray:
        """Window starts whose ``window`` pairs all lie inside one segment."""
        starts = window_starts(len(pairs), self.window, self.step)
        broken = np.concatenate([[0], np.cumsum(~pairs)])
        return starts[broken[starts + self.window] == broken[starts]]

    @staticmethod
    def _snapshot_pairs(lifted: np.ndarray, U: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        z0 = lifted[:-1]
        if U is not None:
            z0 = np.hstack([z0, np.asarray(U, dtype=float)[:-1]])
        return z0, lifted[1:]

    def _cluster(self, operators: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """HDBSCAN on a standardised PCA summary of the flattened operators (raw matrices cluster poorly)."""
        flat = operators.reshape(len(operators), -1)
        summary = StandardScaler().fit_transform(flat)
        n_components = min(self.n_components, *summary.shape)
        summary = PCA(n_components=n_components, svd_solver="covariance_eigh").fit_transform(summary)
        clusterer = hdbscan.HDBSCAN(min_cluster_size=self.min_cluster_size, min_samples=self.min_samples)
        labels = clusterer.fit_predict(summary)
        return self._order_by_first_appearance(labels), clusterer.probabilities_

    @staticmethod
    def _order_by_first_appearance(labels: np.ndarray) -> np.ndarray:
        """Renumber clusters 0, 1, ... in order of first appearance, so ids do not depend on HDBSCAN's order."""
        order = [label for label in dict.fromkeys(labels.tolist()) if label != NOISE]
        mapping = {old: new for new, old in enumerate(order)}
        return np.array([mapping.get(label, NOISE) for label in labels], dtype=int)

    def _propagate(self, n_samples: int, starts: np.ndarray) -> np.ndarray:
        """Each sample takes the label with the most membership among the windows covering it (noise if none).

        Keeps the normalised votes as ``memberships_`` (samples x clusters): the per-mode fits weight by them.
        """
        n_clusters = int(self.window_labels_.max()) + 1
        votes = np.zeros((n_samples, max(n_clusters, 1)))
        for start, label, weight in zip(starts, self.window_labels_, self.window_probabilities_, strict=True):
            if label != NOISE:
                votes[start : start + self.window + 1, label] += weight
        total = votes.sum(axis=1, keepdims=True)
        self.memberships_ = np.divide(votes, total, out=np.zeros_like(votes), where=total > 0)
        labels = np.argmax(votes, axis=1)
        labels[total[:, 0] <= 0] = NOISE
        return labels

    def _mode_operators(
        self, z0: np.ndarray, z1: np.ndarray, pairs: np.ndarray, labels: np.ndarray, clusters: np.ndarray
    ) -> list[np.ndarray]:
        """One operator per mode (with control: columns [A | B]), each pair weighted by its start sample's
        membership of that mode; samples no window labelled count fully for the mode the indicator gives them."""
        operators = []
        for mode, cluster in enumerate(clusters):
            weights = np.where(self.memberships_[:-1].sum(axis=1) > 0, self.memberships_[:-1, cluster],
                               (labels[:-1] == mode).astype(float)) * pairs
            operators.append(fit_operator(z0, z1, self.ridge, weights=weights))
        return operators

    # --- prediction ----------------------------------------------------------------------------------------
    def lift(self, X: np.ndarray) -> np.ndarray:
        """Psi of standardised states, as the indicator and the mode operators see them."""
        return self.model_lift_.transform(self.scaler_.transform(np.atleast_2d(X)))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Mode of each state by the learned indicator."""
        return self.indicator_.predict(self.lift(X))
