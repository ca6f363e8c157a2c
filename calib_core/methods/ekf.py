"""Extended Kalman filter over the kinematic parameters (paper Eq. 6-10).

The identified parameters are a static state with a random-walk process noise
(Eq. 6); every training sample is one measurement update with its row(s) of the
measurement Jacobian, re-linearised at the current estimate (Eq. 7-10, Joseph
form through filterpy's ``ExtendedKalmanFilter``). The training set is passed
over several times, in a new random order per pass.

filterpy's per-update overhead was measured at about 56 us against 44 us for
the same Joseph-form equations written out (n = 26, dim = 3); the cost is
dominated by the Jacobian calls, so filterpy is kept.

The filter works on the scaled error ``z = (x - model.x0) / model.scale`` so
that millimetre and radian parameters have comparable sizes in ``P``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter as _FilterpyEKF

from calib_core.methods.constraints import Interval
from calib_core.methods.base import Calibrator, notify


def kept_samples(train, weight: np.ndarray):
    """Joints (M, nj), measurements (M, dim) and weights (M,) of the non-zero-weight samples.

    The filters only ever see these, so a zero-weight sample affects neither the
    random draws nor the estimate (it equals removing the sample).
    """
    keep = np.flatnonzero(weight > 0)
    return train.joints[keep], train.measurements[keep], weight[keep]


def weighted_rmse(model, x: np.ndarray, joints: np.ndarray, y: np.ndarray, w: np.ndarray) -> float:
    """sqrt(sum w |pred - y|^2 / (sum w * dim)) in mm for one identified vector x (n,)."""
    r2 = ((model.predict(x, joints) - y) ** 2).sum(axis=1)
    return float(np.sqrt((w * r2).sum() / (w.sum() * model.dim)))


def rescaled_covariance(model, x, P, joints, y, w, n_passes: int, noise_sd: float):
    """Least-squares-like covariance (n, n) and std (n,) from a filter's scaled ``P``.

    ``P`` (in units of ``model.scale``) assumes ``noise_sd`` and counts every sample
    ``n_passes`` times; this returns ``P * n_passes * s2 / noise_sd**2`` in mm / rad,
    with ``s2 = sum w |r|^2 / (M * readings_per_row - n)`` the residual variance at ``x`` (a pose
    row's nine rotation entries hold three readings), so that
    ``std`` approximates the standard error of a weighted least-squares fit.
    """
    r2 = (w * ((model.predict(x, joints) - y) ** 2).sum(axis=1)).sum()
    s2 = r2 / max(len(joints) * model.readings_per_row - model.n, 1)
    cov = 0.5 * (P + P.T) * (n_passes * s2 / noise_sd ** 2) * np.outer(model.scale, model.scale)
    return cov, np.sqrt(np.clip(np.diag(cov), 0.0, None))


@dataclass
class EKFEstimate:
    """What :func:`ekf_estimate` returns; x (n,) identified vector, cov (n, n), std (n,)."""

    x: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    n_updates: int
    nfev: int
    history: list = field(default_factory=list)


def ekf_estimate(model, joints, y, w, rng, *, n_passes: int, noise_sd: float, prior_scale: float,
                 process_noise: float, linearize_every: int, progress=None, span=(0.0, 1.0),
                 label: str = "ekf") -> EKFEstimate:
    """Run the sequential EKF over the samples (joints (M, nj), y (M, dim), w (M,) > 0).

    Options as in :class:`ExtendedKalmanFilter`; ``span`` maps the passes onto a
    part of the progress bar. ``cov`` and ``std`` are the filter's ``P`` rescaled
    by :func:`rescaled_covariance`.
    """
    n, dim, M = model.n, model.dim, len(joints)
    x0, scale = model.x0, model.scale
    kf = _FilterpyEKF(dim_x=n, dim_z=dim)
    kf.x = np.zeros(n)
    kf.P = np.eye(n) * prior_scale ** 2
    kf.Q = np.eye(n) * process_noise ** 2
    R_unit = np.eye(dim) * noise_sd ** 2
    block = max(int(linearize_every), 1)
    nfev, history = 0, []
    a, b = span
    for p in range(n_passes):
        order = rng.permutation(M)
        for start in range(0, M, block):
            idx = order[start:start + block]
            z_lin = kf.x.copy()
            pred, J = model.jacobian(x0 + scale * z_lin, joints[idx])
            H_all = J * scale
            nfev += 1
            for k, i in enumerate(idx):
                H, h0 = H_all[k], pred[k]
                kf.predict()
                kf.update(y[i], HJacobian=lambda _z, H=H: H,
                          Hx=lambda z, H=H, h0=h0, z_lin=z_lin: h0 + H @ (z - z_lin),
                          R=R_unit / w[i])
        rmse = weighted_rmse(model, x0 + scale * kf.x, joints, y, w)
        history.append({"iteration": p + 1, "rmse": rmse})
        notify(progress, a + (b - a) * (p + 1) / n_passes,
               f"{label}: pass {p + 1}/{n_passes}, weighted RMSE {rmse:.4f} mm")
    x = x0 + scale * kf.x
    cov, std = rescaled_covariance(model, x, kf.P, joints, y, w, n_passes, noise_sd)
    return EKFEstimate(x, cov, std, n_updates=n_passes * M, nfev=nfev + n_passes + 1, history=history)


class ExtendedKalmanFilter(Calibrator):
    """EKF with the identified parameters as a static state (paper Eq. 6-10).

    Parameters
    ----------
    n_passes : int
        Passes over the training set; the sample order is shuffled with the
        method's generator in each pass.
    noise_sd : float
        Measurement noise standard deviation per component in mm (R = noise_sd^2 I);
        sample i uses R / w_i. It sets the filter's gain against the prior and Q;
        it should be of the order of the residual a geometric fit leaves.
    prior_scale : float
        Initial covariance ``P0 = (prior_scale * model.scale)^2`` (diagonal): the
        prior standard deviation in multiples of the parameters' typical error size.
    process_noise : float
        Random-walk standard deviation added per update, in multiples of
        ``model.scale`` (Q = (process_noise * scale)^2 I). Keeps the filter
        adaptable across passes; 0 gives recursive least squares.
    linearize_every : int
        Re-linearise the measurement model every this many samples (1: at every
        sample, the classic EKF). Within a block, sample i is predicted by its
        first-order expansion about the block's start estimate, so the filter
        still makes one update per sample. The default 8 gives the accuracy of 1 on
        the paper preset in a fraction of the time: one batched Jacobian call costs as
        much as one single-sample call.
    random_state : int or Generator
        Seed of the per-pass shuffles.

    Notes
    -----
    ``result_.std`` holds ``sqrt(diag(P))`` rescaled to a least-squares-like
    standard error (see :func:`ekf_estimate`): the raw ``P`` would count every
    sample ``n_passes`` times and trust ``noise_sd`` instead of the residual.
    """

    key = "ekf"
    kind = "geometric"
    _parameter_constraints = {
        "n_passes": [Interval(int, 1, 1000)],
        "noise_sd": [Interval(float, 0, 1e3, closed="right")],
        "prior_scale": [Interval(float, 0, 1e6, closed="right")],
        "process_noise": [Interval(float, 0, 1e3)],
        "linearize_every": [Interval(int, 1, 100000)],
    }

    def __init__(self, n_passes: int = 4, noise_sd: float = 0.3, prior_scale: float = 10.0,
                 process_noise: float = 1e-3, linearize_every: int = 8, random_state=0):
        self.n_passes = n_passes
        self.noise_sd = noise_sd
        self.prior_scale = prior_scale
        self.process_noise = process_noise
        self.linearize_every = linearize_every
        self.random_state = random_state

    def ekf_options(self) -> dict:
        return {"n_passes": self.n_passes, "noise_sd": self.noise_sd, "prior_scale": self.prior_scale,
                "process_noise": self.process_noise, "linearize_every": self.linearize_every}

    def _fit(self, train, model, weight, rng, progress):
        joints, y, w = kept_samples(train, weight)
        est = ekf_estimate(model, joints, y, w, rng, progress=progress, **self.ekf_options())
        self._geometric_result(model.with_x(est.x), est.std, n_iter=self.n_passes, history=est.history,
                               success=bool(np.all(np.isfinite(est.x))),
                               message=f"{est.n_updates} updates in {self.n_passes} passes",
                               nfev=est.nfev)
