"""Accuracy metrics of the paper's Eq. 21, and per-point errors (mm).

For cable data the per-point error is the signed residual ``measured -
predicted``; for 3-D data it is the Euclidean distance. ``mean_abs`` is what
the paper calls "Std"; ``sd`` is the true standard deviation of the errors.
"""
from __future__ import annotations

import numpy as np


def point_errors(measured: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """measured, predicted (N, dim) -> errors (N,), mm."""
    diff = np.asarray(measured, float) - np.asarray(predicted, float)
    if diff.ndim == 1 or diff.shape[-1] == 1:
        return diff.reshape(len(diff))
    return np.linalg.norm(diff, axis=-1)


def summarize(errors: np.ndarray) -> dict:
    """errors (N,) -> ``{"rmse", "mean_abs", "max", "sd"}`` in mm (NaN when empty)."""
    e = np.asarray(errors, dtype=float)
    if e.size == 0:
        return {"rmse": float("nan"), "mean_abs": float("nan"), "max": float("nan"), "sd": float("nan")}
    a = np.abs(e)
    return {"rmse": float(np.sqrt(np.mean(e ** 2))), "mean_abs": float(a.mean()),
            "max": float(a.max()), "sd": float(np.std(e))}


def rmse(measured: np.ndarray, predicted: np.ndarray) -> float:
    return summarize(point_errors(measured, predicted))["rmse"]
