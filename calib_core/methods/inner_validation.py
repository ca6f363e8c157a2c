"""The inner validation of a training set: every tuning decision of the residual methods
(early stopping, regularisation, feature choice) is made on parts of the TRAINING set; the test
split never enters a fit. Weighted MSE, the inner split and the cross-validation folds."""
from __future__ import annotations

import numpy as np


def weighted_mse(error: np.ndarray, weight: np.ndarray) -> float:
    """``sum_i w_i |e_i|^2 / sum_i w_i`` for errors (N, dim) and weights (N,), mm^2."""
    return float(np.sum(weight * np.sum(error ** 2, axis=1)) / np.sum(weight))



def inner_split(weight: np.ndarray, fraction: float, rng: np.random.Generator):
    """Weights of the fitting part and of the validation part of the training set.

    The samples with non-zero weight are permuted by ``rng`` and the first
    ``round(fraction * n_nonzero)`` (at least 1 when ``fraction > 0``) become the
    validation part.

    Returns
    -------
    w_fit, w_val : ndarray, shape (N,)
        ``weight`` with the other part's entries set to zero (``w_val`` all zero
        when ``fraction`` is 0).
    """
    active = np.flatnonzero(weight > 0)
    n_val = 0 if fraction <= 0 else max(1, int(round(fraction * len(active))))
    if n_val >= len(active):
        raise ValueError(f"validation_fraction={fraction} leaves no sample to fit")
    val = active[rng.permutation(len(active))[:n_val]]
    w_val = np.zeros_like(weight)
    w_val[val] = weight[val]
    return weight - w_val, w_val

def cv_folds(weight: np.ndarray, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``k`` folds (index arrays) of the samples with non-zero weight, permuted by ``rng``."""
    active = np.flatnonzero(weight > 0)
    if not 2 <= k <= len(active):
        raise ValueError(f"cv_folds: expected 2 <= cv_folds <= {len(active)} (weighted samples), got {k}")
    return np.array_split(active[rng.permutation(len(active))], k)
