"""The learned guard at run time: a linear indicator on the lifted state, mode = argmax(W @ psi + b).

The one evaluation of an indicator that NCD, the gait model and the SLIP model share. Numpy only, so the node
loads it without scikit-learn (an SVM is folded into it by :meth:`LinearIndicator.from_svm`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import LinearSVC


@dataclass(frozen=True)
class LinearIndicator:
    """Mode = argmax(W @ psi + b): the SVM folded with its input scaling, cheap enough for every sample."""

    weights: np.ndarray  # (n_modes, N)
    bias: np.ndarray  # (n_modes,)

    def scores(self, lifted: np.ndarray) -> np.ndarray:
        return lifted @ self.weights.T + self.bias

    def predict(self, lifted: np.ndarray) -> np.ndarray:
        """Mode of each lifted state (..., N); a NaN score wins, as in ``np.argmax``."""
        return np.argmax(self.scores(lifted), axis=-1)

    @classmethod
    def from_svm(cls, svm: LinearSVC, scaler: StandardScaler, n_modes: int) -> LinearIndicator:
        coef, intercept = svm.coef_, svm.intercept_
        if n_modes == 2:  # one-vs-rest LinearSVC keeps a single hyperplane for two classes
            coef = np.vstack([-coef[0], coef[0]])
            intercept = np.array([-intercept[0], intercept[0]])
        weights = coef / scaler.scale_
        bias = intercept - weights @ scaler.mean_
        return cls(weights, bias)
