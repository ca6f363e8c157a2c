"""EKF + particle filter (EPF): the EKF's estimate and covariance seed the particle filter.

The EKF (:mod:`.ekf`) runs first on the training set; its estimate ``x_ekf`` and
least-squares-like covariance ``C_ekf`` define the initial cloud
``N(x_ekf, inflation * C_ekf)`` of the particle filter (:mod:`.pf`), which then
refines the estimate with the same tempered, resample-move passes as ``pf``.
"""
from __future__ import annotations

import numpy as np

from calib_core.methods.constraints import Interval
from calib_core.methods.base import Calibrator
from calib_core.methods.ekf import ekf_estimate, kept_samples
from calib_core.methods.pf import PF_OPTIONS, particle_filter, pf_options


class EKFParticleFilter(Calibrator):
    """EKF first, then a particle filter seeded with the EKF estimate and covariance.

    Parameters
    ----------
    ekf : ExtendedKalmanFilter or None
        The EKF stage's options (``ekf__n_passes``, ...; default: the EKF's defaults), as in
        :class:`~calib_core.methods.ekf.ExtendedKalmanFilter`.
    pf : ParticleFilter or None
        The particle stage's options (``pf__n_particles``, ...; default: the particle filter's
        defaults with 500 particles and 4 passes), as in
        :class:`~calib_core.methods.pf.ParticleFilter`; its ``prior_scale`` is not used
        (the EKF's covariance sets the initial cloud).
    inflation : float
        Initial cloud covariance = inflation * the EKF's covariance (variance factor).
    random_state : int or Generator
        One generator for both stages (EKF shuffles first, then the particle draws); the
        stages' own ``random_state`` is not used.

    Notes
    -----
    ``result_.std`` is the particle stage's (see ``pf``); ``result_.extra`` holds the
    EKF estimate ``ekf_x`` (n,) and its ``ekf_std`` (n,).
    """

    key = "epf"
    kind = "geometric"
    stages = {"ekf": "ekf", "pf": "pf"}
    stage_defaults = {"pf": {"n_particles": 500, "n_passes": 4}}
    stage_options = {"pf": PF_OPTIONS}
    legacy_names = {   # the flattened names epf took before its stages were estimators
        "ekf_n_passes": "ekf__n_passes", "ekf_noise_sd": "ekf__noise_sd", "ekf_prior_scale": "ekf__prior_scale",
        "ekf_process_noise": "ekf__process_noise", "ekf_linearize_every": "ekf__linearize_every",
        "n_particles": "pf__n_particles", "n_passes": "pf__n_passes", "batch_size": "pf__batch_size",
        "noise_sd": "pf__noise_sd", "ess_target": "pf__ess_target", "resample_threshold": "pf__resample_threshold",
        "move_scale": "pf__move_scale", "move_decay": "pf__move_decay",
    }
    _parameter_constraints = {
        "inflation": [Interval(float, 0, 1e4, closed="right")],
    }

    def __init__(self, ekf=None, pf=None, inflation: float = 4.0, random_state=0):
        self.ekf = self.default_stage("ekf") if ekf is None else ekf
        self.pf = self.default_stage("pf") if pf is None else pf
        self.inflation = inflation
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        joints, y, w = kept_samples(train, weight)
        ekf = ekf_estimate(model, joints, y, w, rng, progress=progress, span=(0.0, 0.3), label="epf (ekf)",
                           **self.ekf.ekf_options())
        scale = model.scale
        mean = (ekf.x - model.x0) / scale
        cov = self.inflation * ekf.cov / np.outer(scale, scale)
        est = particle_filter(model, joints, y, w, rng, mean, cov, progress=progress, span=(0.3, 1.0),
                              label="epf (pf)", **pf_options(self.pf))
        history = [dict(h, stage="ekf") for h in ekf.history] + [dict(h, stage="pf") for h in est.history]
        self._geometric_result(model.with_x(est.x), est.std, n_iter=self.ekf.n_passes + est.n_steps,
                               history=history, success=bool(np.all(np.isfinite(est.x))),
                               message=f"ekf {ekf.n_updates} updates; pf {est.n_steps} steps, "
                                       f"{est.n_resample} resamplings",
                               nfev=ekf.nfev + est.nfev)
        self.result_.extra = {"ekf_x": ekf.x, "ekf_std": ekf.std}
