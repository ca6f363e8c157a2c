"""Particle filter over the kinematic parameter errors (paper Eq. 12-17).

Particles are parameter errors around ``model.x0`` (static state with an
artificial random walk, Eq. 12/14). The training set is passed over several
times in shuffled mini-batches; per mini-batch:

1. the Gaussian log-likelihood of the batch's weighted residuals (Eq. 16) is
   evaluated for all particles in ONE batched ``model.predict(particles, joints)``
   call;
2. it is tempered, ``log v += tau * loglik`` with the largest ``tau <= 1`` that
   keeps the effective sample size at ``ess_target * n_particles``, so the
   weights do not collapse while the cloud is still wide (log domain);
3. the weights are normalised (Eq. 17); when the ESS falls below
   ``resample_threshold * n_particles`` the cloud is resampled systematically
   and moved by a regularised Gaussian random walk (Liu-West kernel:
   ``a z + (1 - a) mean + h N(0, cov)``, ``a = sqrt(1 - h^2)``, which keeps the
   cloud's mean and covariance), whose step ``h`` shrinks from pass to pass.

The estimate is the weighted particle mean (Eq. 17). Repeated passes with the
shrinking random walk follow iterated filtering (Ionides et al., IF2): the
cloud contracts toward the maximum-likelihood parameters. No gradient or
least-squares step is used; the only moves are the random walk.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib_core.methods.constraints import Interval
from calib_core.methods.base import Calibrator, notify
from calib_core.methods.ekf import kept_samples, rescaled_covariance, weighted_rmse

PF_OPTIONS = ("n_particles", "n_passes", "batch_size", "noise_sd", "ess_target",
              "resample_threshold", "move_scale", "move_decay")


def pf_options(calibrator) -> dict:
    """The particle filter's options of ``pf`` or ``epf``, as keywords of :func:`particle_filter`."""
    return {name: getattr(calibrator, name) for name in PF_OPTIONS}


def effective_sample_size(log_w: np.ndarray) -> float:
    """1 / sum(w^2) of the normalised weights exp(log_w), log_w shape (P,)."""
    w = np.exp(log_w - log_w.max())
    w /= w.sum()
    return float(1.0 / (w @ w))


def normalise(log_w: np.ndarray) -> np.ndarray:
    """Log weights (P,) shifted so that sum(exp(.)) == 1."""
    m = log_w.max()
    return log_w - (m + np.log(np.exp(log_w - m).sum()))


def temper(log_w: np.ndarray, loglik: np.ndarray, ess_min: float, n_bisect: int = 40) -> float:
    """Largest tau in [0, 1] with ESS(log_w + tau * loglik) >= ess_min (bisection)."""
    if effective_sample_size(log_w + loglik) >= ess_min:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        if effective_sample_size(log_w + mid * loglik) >= ess_min:
            lo = mid
        else:
            hi = mid
    return lo


def systematic_resample(log_w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (P,) drawn by systematic resampling with one uniform from ``rng``."""
    P = len(log_w)
    cdf = np.cumsum(np.exp(normalise(log_w)))
    cdf[-1] = 1.0
    return np.searchsorted(cdf, (rng.random() + np.arange(P)) / P)


def weighted_moments(Z: np.ndarray, log_w: np.ndarray):
    """Weighted mean (n,) and covariance (n, n) of particles Z (P, n)."""
    w = np.exp(normalise(log_w))
    mean = w @ Z
    D = Z - mean
    return mean, (D.T * w) @ D


def _cholesky(C: np.ndarray) -> np.ndarray:
    """Lower Cholesky factor of a covariance, with a small diagonal jitter if needed."""
    C = 0.5 * (C + C.T)
    eps = 1e-12 * max(float(np.trace(C)) / len(C), 1e-300)
    for _ in range(8):
        try:
            return np.linalg.cholesky(C + eps * np.eye(len(C)))
        except np.linalg.LinAlgError:
            eps *= 100.0
    return np.diag(np.sqrt(np.clip(np.diag(C), 0.0, None)))


@dataclass
class ParticleEstimate:
    """Result of :func:`particle_filter`: x (n,), cov (n, n), std (n,) in mm / rad."""

    x: np.ndarray
    cov: np.ndarray
    std: np.ndarray
    n_steps: int
    n_resample: int
    nfev: int
    history: list = field(default_factory=list)


def particle_filter(model, joints, y, w, rng, mean, cov, *, n_particles: int, n_passes: int,
                    batch_size: int, noise_sd: float, ess_target: float, resample_threshold: float,
                    move_scale: float, move_decay: float, progress=None, span=(0.0, 1.0),
                    label: str = "pf") -> ParticleEstimate:
    """Run the filter on samples joints (M, nj), y (M, dim), w (M,) > 0.

    ``mean`` (n,) and ``cov`` (n, n) give the initial Gaussian cloud in the scaled
    error coordinates ``z = (x - model.x0) / model.scale``; other options as in
    :class:`ParticleFilter`. ``cov``/``std`` of the result are the final cloud's
    weighted covariance rescaled by
    :func:`calib_core.methods.ekf.rescaled_covariance` (every sample was used
    ``n_passes`` times).
    """
    x0, scale, M = model.x0, model.scale, len(joints)
    Z = mean + rng.standard_normal((n_particles, model.n)) @ _cholesky(cov).T
    log_w = np.full(n_particles, -np.log(n_particles))
    batch = max(int(batch_size), 1)
    history, n_steps, n_resample = [], 0, 0
    a0, a1 = span
    for p in range(n_passes):
        h = move_scale * move_decay ** p
        order = rng.permutation(M)
        for start in range(0, M, batch):
            idx = order[start:start + batch]
            pred = model.predict(x0 + scale * Z, joints[idx])          # (P, b, dim)
            loglik = -0.5 * (((pred - y[idx]) ** 2).sum(axis=2) @ w[idx]) / noise_sd ** 2
            tau = temper(log_w, loglik, ess_target * n_particles)
            log_w = normalise(log_w + tau * loglik)
            n_steps += 1
            if effective_sample_size(log_w) < resample_threshold * n_particles:
                mu, C = weighted_moments(Z, log_w)
                Z = Z[systematic_resample(log_w, rng)]
                log_w = np.full(n_particles, -np.log(n_particles))
                noise = rng.standard_normal(Z.shape) @ _cholesky(C).T
                a = np.sqrt(1.0 - h ** 2)
                Z = a * Z + (1.0 - a) * mu + h * noise
                n_resample += 1
        z_hat, _ = weighted_moments(Z, log_w)
        rmse = weighted_rmse(model, x0 + scale * z_hat, joints, y, w)
        history.append({"iteration": p + 1, "rmse": rmse, "ess": effective_sample_size(log_w)})
        notify(progress, a0 + (a1 - a0) * (p + 1) / n_passes,
               f"{label}: pass {p + 1}/{n_passes}, weighted RMSE {rmse:.4f} mm")
    z_hat, C = weighted_moments(Z, log_w)
    x = x0 + scale * z_hat
    cov_x, std = rescaled_covariance(model, x, C, joints, y, w, n_passes, noise_sd)
    return ParticleEstimate(x, cov_x, std, n_steps, n_resample, nfev=n_steps * n_particles,
                            history=history)


class ParticleFilter(Calibrator):
    """Particle filter over parameter errors with tempered mini-batch likelihoods.

    Parameters
    ----------
    n_particles : int
        Particles; all of them are evaluated in one batched call per mini-batch.
    n_passes : int
        Passes over the training set (shuffled with the method's generator).
    batch_size : int
        Samples per likelihood step.
    prior_scale : float
        Initial cloud ``N(model.x0, (prior_scale * model.scale)^2)``.
    noise_sd : float
        Standard deviation (mm) of the Gaussian likelihood per measurement
        component (R = noise_sd^2 I, sample i: R / w_i).
    ess_target : float
        Tempering keeps the ESS after a step at least this fraction of the particles.
    resample_threshold : float
        Resample (and move) when the ESS falls below this fraction; keep it above
        ``ess_target`` so that every tempered step rejuvenates the cloud.
    move_scale : float
        Random-walk step h of the regularised move in the first pass, relative to
        the cloud's own spread (0 < h <= 1; 1 redraws the cloud from its Gaussian
        fit). Large steps keep the resampled duplicates diverse; small ones let the
        cloud degenerate and stall on the paper preset.
    move_decay : float
        Factor on h per pass. The step also shrinks with the cloud's covariance.
    random_state : int or Generator
        Seed of the initial cloud, shuffles, resampling and moves.

    Notes
    -----
    ``result_.std`` is the final cloud's weighted standard deviation rescaled to a
    least-squares-like standard error (see
    :func:`calib_core.methods.ekf.rescaled_covariance`).
    """

    key = "pf"
    kind = "geometric"
    _parameter_constraints = {
        "n_particles": [Interval(int, 10, 20000)],
        "n_passes": [Interval(int, 1, 200)],
        "batch_size": [Interval(int, 1, 100000)],
        "prior_scale": [Interval(float, 0, 1e3, closed="right")],
        "noise_sd": [Interval(float, 1e-4, 1e3)],
        "ess_target": [Interval(float, 0, 1, closed="right")],
        "resample_threshold": [Interval(float, 0, 1)],
        "move_scale": [Interval(float, 0, 10)],
        "move_decay": [Interval(float, 0, 1, closed="right")],
    }

    def __init__(self, n_particles: int = 700, n_passes: int = 8, batch_size: int = 16,
                 prior_scale: float = 3.0, noise_sd: float = 0.3, ess_target: float = 0.5,
                 resample_threshold: float = 0.6, move_scale: float = 0.9, move_decay: float = 0.95,
                 random_state=0):
        self.n_particles = n_particles
        self.n_passes = n_passes
        self.batch_size = batch_size
        self.prior_scale = prior_scale
        self.noise_sd = noise_sd
        self.ess_target = ess_target
        self.resample_threshold = resample_threshold
        self.move_scale = move_scale
        self.move_decay = move_decay
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        joints, y, w = kept_samples(train, weight)
        prior = np.eye(model.n) * self.prior_scale ** 2
        est = particle_filter(model, joints, y, w, rng, np.zeros(model.n), prior, progress=progress,
                              **pf_options(self))
        self._geometric_result(model.with_x(est.x), est.std, n_iter=est.n_steps, history=est.history,
                               success=bool(np.all(np.isfinite(est.x))),
                               message=f"{est.n_steps} steps, {est.n_resample} resamplings",
                               nfev=est.nfev)
