"""Unscented Kalman filter over the kinematic parameters (comparison model).

The identified parameters are a static state (``fx`` = identity) with a
random-walk process noise; the measurement function ``hx`` is the measurement
model. The training set is processed in mini-batches: one update per batch with
``dim_z = batch * dim``, all 2n+1 sigma points evaluated in ONE batched
``model.predict(sigmas, joints_batch)`` call.

Why not filterpy's ``UnscentedKalmanFilter`` object itself: its ``update``
calls ``hx`` once per sigma point in a Python loop and fixes ``dim_z`` in the
constructor, whereas the batched model evaluates all sigma points at once and
the last mini-batch is shorter. The update below is filterpy's unscented
transform written out (same sigma points and weights from filterpy's
``MerweScaledSigmaPoints``, same gain and covariance update), which keeps the
one-batched-call-per-batch design without depending on the order in which
filterpy happens to call ``hx``.
"""
from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

from calib_core.methods.constraints import Interval
from calib_core.methods.base import Calibrator, notify
from calib_core.methods.ekf import kept_samples, rescaled_covariance, weighted_rmse


class UnscentedKalmanFilter(Calibrator):
    """UKF with the identified parameters as a static state, mini-batch updates.

    The filter works on the scaled error ``z = (x - model.x0) / model.scale``.

    Parameters
    ----------
    n_passes : int
        Passes over the training set, shuffled with the method's generator in each.
    batch_size : int
        Samples per measurement update (``dim_z = batch_size * dim``).
    noise_sd : float
        Measurement noise standard deviation per component in mm; sample i uses
        ``noise_sd^2 / w_i``.
    prior_scale : float
        Initial covariance ``P0 = (prior_scale * model.scale)^2`` (diagonal).
    process_noise : float
        Random-walk standard deviation added per update (Q), in multiples of
        ``model.scale``.
    alpha, beta, kappa : float
        Merwe scaled sigma point parameters (spread, prior-distribution term,
        secondary scaling).
    random_state : int or Generator
        Seed of the per-pass shuffles.

    Notes
    -----
    ``result_.std`` is ``sqrt(diag(P))`` rescaled to a least-squares-like standard
    error, as for the EKF (:func:`calib_core.methods.ekf.rescaled_covariance`).
    """

    key = "ukf"
    kind = "geometric"
    _parameter_constraints = {
        "n_passes": [Interval(int, 1, 1000)],
        "batch_size": [Interval(int, 1, 100000)],
        "noise_sd": [Interval(float, 0, 1e3, closed="right")],
        "prior_scale": [Interval(float, 0, 1e6, closed="right")],
        "process_noise": [Interval(float, 0, 1e3)],
        "alpha": [Interval(float, 0, 1, closed="right")],
        "beta": [Interval(float, 0, 10)],
        "kappa": [Interval(float, 0, 100)],
    }

    def __init__(self, n_passes: int = 4, batch_size: int = 16, noise_sd: float = 0.3,
                 prior_scale: float = 10.0, process_noise: float = 1e-3, alpha: float = 0.1,
                 beta: float = 2.0, kappa: float = 0.0, random_state=0):
        self.n_passes = n_passes
        self.batch_size = batch_size
        self.noise_sd = noise_sd
        self.prior_scale = prior_scale
        self.process_noise = process_noise
        self.alpha = alpha
        self.beta = beta
        self.kappa = kappa
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        joints, y, w = kept_samples(train, weight)
        n, dim, M = model.n, model.dim, len(joints)
        x0, scale = model.x0, model.scale
        points = MerweScaledSigmaPoints(n, alpha=self.alpha, beta=self.beta, kappa=self.kappa)
        z, P = np.zeros(n), np.eye(n) * self.prior_scale ** 2
        Q = np.eye(n) * self.process_noise ** 2
        batch = max(int(self.batch_size), 1)
        history, nfev = [], 0
        for p in range(self.n_passes):
            order = rng.permutation(M)
            for start in range(0, M, batch):
                idx = order[start:start + batch]
                P = P + Q                                    # predict: fx = identity
                sigmas = points.sigma_points(z, P)           # (2n+1, n)
                Z = model.predict(x0 + scale * sigmas, joints[idx]).reshape(len(sigmas), -1)
                nfev += 1
                z_mean = points.Wm @ Z
                dZ, dX = Z - z_mean, sigmas - z
                R = np.repeat(self.noise_sd ** 2 / w[idx], dim)
                S = (dZ.T * points.Wc) @ dZ + np.diag(R)
                Pxz = (dX.T * points.Wc) @ dZ
                K = np.linalg.solve(S, Pxz.T).T
                z = z + K @ (y[idx].ravel() - z_mean)
                P = P - K @ S @ K.T
                P = 0.5 * (P + P.T)
            rmse = weighted_rmse(model, x0 + scale * z, joints, y, w)
            history.append({"iteration": p + 1, "rmse": rmse})
            notify(progress, (p + 1) / self.n_passes,
                   f"ukf: pass {p + 1}/{self.n_passes}, weighted RMSE {rmse:.4f} mm")
        x = x0 + scale * z
        _, std = rescaled_covariance(model, x, P, joints, y, w, self.n_passes, self.noise_sd)
        self._geometric_result(model.with_x(x), std, n_iter=self.n_passes, history=history,
                               success=bool(np.all(np.isfinite(x))),
                               message=f"{nfev} batch updates in {self.n_passes} passes", nfev=nfev)
