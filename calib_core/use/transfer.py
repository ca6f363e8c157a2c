"""A calibration used with another tool point: fit the new tool's offset, predict with what transfers.

A fitted calibrator's :meth:`~calib_core.methods.base.Calibrator.predict_for_tool` gives the
measurements of another tool point from the corrections that carry over (every method says which
in ``transfer`` / ``transfer_note``: geometry and joint-angle corrections move with the tool; a
Cartesian residual network's correction does not, and is carried as the smallest joint-angle
change that makes it at the calibrated point). :func:`fit_tool` finds the new tool's offset in
the flange frame from a few measured poses with everything else held.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.optimize import least_squares


def fit_tool(predict_for_tool: Callable[[np.ndarray, np.ndarray], np.ndarray], joints: np.ndarray,
             measurements: np.ndarray, start) -> tuple[np.ndarray, float]:
    """The tool point (3,) mm in the flange frame that best explains ``measurements``.

    Parameters
    ----------
    predict_for_tool : callable
        ``(joints (N, nj) rad, tool (3,) mm) -> measurements (N, dim) mm``.
    joints : ndarray, shape (N, nj)
        Poses at which the new tool was measured, rad (a few suffice: 3 unknowns).
    measurements : ndarray, shape (N, dim)
        What the sensor read there, mm.
    start : array-like (3,)
        A guess of the offset, mm.

    Returns
    -------
    tool : ndarray, shape (3,)
    rmse : float
        Residual RMS per reading at the fitted tool, mm.
    """
    q = np.asarray(joints, dtype=float)
    y = np.asarray(measurements, dtype=float)
    if q.ndim != 2 or len(q) * y.reshape(len(q), -1).shape[1] < 3:
        raise ValueError(f"fit_tool: expected at least 3 readings to fit a tool offset, got {y.size}")
    result = least_squares(lambda t: (predict_for_tool(q, t) - y).ravel(), np.asarray(start, dtype=float),
                           x_scale=10.0)
    return result.x, float(np.sqrt(np.mean(result.fun ** 2)))
