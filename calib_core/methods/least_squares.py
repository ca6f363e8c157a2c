"""Levenberg-Marquardt for weighted nonlinear least squares (scipy-like result).

Minimises ``0.5 * sum(r(x)**2)`` with an analytic Jacobian, Marquardt scaling
(damping on the diagonal of the column-scaled normal matrix) and Nielsen's
adaptive damping update.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class LeastSquaresResult:
    """Mirrors scipy.optimize.OptimizeResult of ``least_squares``."""

    x: np.ndarray
    cost: float
    fun: np.ndarray
    jac: np.ndarray
    nfev: int
    njev: int
    nit: int
    success: bool
    message: str
    optimality: float
    history: list = field(default_factory=list)


def levenberg_marquardt(fun_jac: Callable, x0: np.ndarray, *, max_iter: int = 100,
                        xtol: float = 1e-10, ftol: float = 1e-12, gtol: float = 1e-10,
                        damping: float = 1e-3, callback: Callable | None = None) -> LeastSquaresResult:
    """Solve ``min 0.5 |r(x)|^2``.

    Parameters
    ----------
    fun_jac : callable
        ``fun_jac(x) -> (r, J)`` with r shape (m,) and J shape (m, n).
    x0 : ndarray, shape (n,)
    damping : float
        Initial lambda relative to the scaled normal matrix's unit diagonal.
    callback : callable, optional
        ``callback(nit, cost)`` after each accepted step.
    """
    x = np.asarray(x0, dtype=float).copy()
    r, J = fun_jac(x)
    nfev = njev = 1
    cost = 0.5 * float(r @ r)
    lam, nu = damping, 2.0
    history = [{"iteration": 0, "cost": cost, "damping": lam}]
    message, success, nit = "maximum number of iterations reached", False, 0
    if x.size == 0:
        return LeastSquaresResult(x, cost, r, J, nfev, njev, 0, True, "nothing to fit", 0.0, history)
    for nit in range(1, max_iter + 1):
        g = J.T @ r
        if np.max(np.abs(g)) < gtol:
            message, success = "gradient below gtol", True
            break
        d = np.linalg.norm(J, axis=0)
        d[d == 0] = 1.0
        Js = J / d
        A = Js.T @ Js
        gs = g / d
        while True:
            try:
                step_s = -np.linalg.solve(A + lam * np.eye(len(x)), gs)
            except np.linalg.LinAlgError:
                step_s = -np.linalg.lstsq(A + lam * np.eye(len(x)), gs, rcond=None)[0]
            step = step_s / d
            x_new = x + step
            r_new, J_new = fun_jac(x_new)
            nfev += 1
            njev += 1
            cost_new = 0.5 * float(r_new @ r_new)
            predicted = -(gs @ step_s) - 0.5 * step_s @ (A @ step_s)
            rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
            if rho > 0:
                break
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                break
        if rho <= 0:
            message, success = "no further reduction possible", True
            break
        lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
        nu = 2.0
        reduction = cost - cost_new
        x, r, J, cost = x_new, r_new, J_new, cost_new
        history.append({"iteration": nit, "cost": cost, "damping": lam})
        if callback is not None:
            callback(nit, cost)
        if np.linalg.norm(step) < xtol * (np.linalg.norm(x) + xtol):
            message, success = "step below xtol", True
            break
        if reduction < ftol * max(cost, 1e-300):
            message, success = "cost reduction below ftol", True
            break
    optimality = float(np.max(np.abs(J.T @ r)))
    return LeastSquaresResult(x, cost, r, J, nfev, njev, nit, success, message, optimality, history)


def covariance(J: np.ndarray, r: np.ndarray, dof: int) -> np.ndarray:
    """Parameter covariance ``s^2 (J^T J)^-1`` with ``s^2 = |r|^2 / dof``; J (m, n)."""
    if J.shape[1] == 0:
        return np.zeros((0, 0))
    s2 = float(r @ r) / max(dof, 1)
    d = np.linalg.norm(J, axis=0)
    d[d == 0] = 1.0
    Js = J / d
    inv = np.linalg.pinv(Js.T @ Js)
    return s2 * inv / np.outer(d, d)
