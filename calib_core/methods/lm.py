"""Levenberg-Marquardt identification (paper Eq. 11) with analytic Jacobian."""
from __future__ import annotations

import numpy as np

from calib_core.methods.constraints import Interval
from calib_core.methods.least_squares import covariance, levenberg_marquardt
from calib_core.methods.base import Calibrator, notify, weighted_problem


class LevenbergMarquardt(Calibrator):
    """Damped Gauss-Newton on the weighted measurement residual.

    Parameters
    ----------
    max_iter : int
        Most accepted steps.
    damping : float
        Initial damping lambda on the column-scaled normal matrix; adapted each step.
    xtol, ftol : float
        Stop when the relative step or relative cost reduction falls below.
    random_state : int or Generator
        Unused (LM is deterministic); kept for the shared contract.
    """

    key = "lm"
    kind = "geometric"
    _parameter_constraints = {
        "max_iter": [Interval(int, 1, 100000)],
        "damping": [Interval(float, 0, 1e10, closed="right")],
        "xtol": [Interval(float, 0, 1, closed="right")],
        "ftol": [Interval(float, 0, 1, closed="right")],
    }

    def __init__(self, max_iter: int = 100, damping: float = 1e-3, xtol: float = 1e-10,
                 ftol: float = 1e-12, random_state=0):
        self.max_iter = max_iter
        self.damping = damping
        self.xtol = xtol
        self.ftol = ftol
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        fun_jac = weighted_problem(model, train, weight)

        def step(nit, cost):
            rmse = np.sqrt(2.0 * cost / max(np.count_nonzero(weight) * model.dim, 1))
            notify(progress, nit / self.max_iter, f"lm: iteration {nit}, weighted RMSE {rmse:.4f} mm")

        res = levenberg_marquardt(fun_jac, model.x0, max_iter=self.max_iter, damping=self.damping,
                                  xtol=self.xtol, ftol=self.ftol, callback=step)
        dof = np.count_nonzero(weight) * model.readings_per_row - model.n
        std = np.sqrt(np.clip(np.diag(covariance(res.jac, res.fun, dof)), 0, None))
        self._geometric_result(model.with_x(res.x), std, n_iter=res.nit, history=res.history,
                               success=res.success, message=res.message, nfev=res.nfev,
                               cost=res.cost, optimality=res.optimality)
