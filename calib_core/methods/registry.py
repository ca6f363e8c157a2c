"""The methods by key: ``REGISTRY`` (key -> module, class, description) and the look-ups.

A method's module is imported when its class is first asked for, so this module imports none
of them (and none of them imports anything back through the package).
"""
from __future__ import annotations

from importlib import import_module

# key -> (module, class, one-line description); order is the display order and the
# ensemble's round order for the eight base methods.
REGISTRY = {
    "ekf": ("ekf", "ExtendedKalmanFilter", "EKF: parameters as a static state, one update per sample"),
    "lm": ("lm", "LevenbergMarquardt", "Levenberg-Marquardt, analytic Jacobian"),
    "phys": ("physical", "PhysicalLM", "geometry + physical non-geometric: LM with gravity compliance "
                                       "(joints 2-3) and joint harmonics as identified parameters (and, "
                                       "on several reflectors, the tool's tilt under its weight)"),
    "pf": ("pf", "ParticleFilter", "particle filter over parameter errors, batched FK"),
    "svm": ("svm", "KernelNetwork", "geometry + network: J(q) beta plus the paper's 'SVM' kernel network on the residual"),
    "ga": ("ga", "GeneticAlgorithm", "real-coded genetic algorithm, batched population"),
    "epf": ("epf", "EKFParticleFilter", "EKF estimate and covariance seed a particle filter"),
    "lmga": ("lmga", "LMGA", "GA global search, then LM refinement"),
    "sga": ("sga", "SVMGA", "geometry + network: GA geometric identification, then the SVM network (with J(q) beta) on the residual"),
    "em": ("em", "BoostingEnsemble", "stacking (discrete super learner): lm, ekf, phys (harmonics 1-2 and 1-3, and "
                                     "on the robot file's MDH alternative), geometry + networks on phys3 (rbf, bp) and "
                                     "ekf (svm), and svm, over 5-fold out-of-fold predictions; the shrunk convex stack "
                                     "or a clearly better member alone; AdaBoost.R2 as combine='adaboost'"),
    "ann": ("ann", "MLPCompensator", "geometry + network: J(q) beta plus an MLP residual model (comparison)"),
    "bp": ("bp", "JointErrorNetwork", "geometry + network: J(q) beta plus a BP network of joint-angle errors through FK (comparison)"),
    "ukf": ("ukf", "UnscentedKalmanFilter", "unscented Kalman filter over parameters (comparison)"),
    "rbf": ("rbf", "RBFCompensator", "geometry + network: J(q) beta plus an RBF network residual model (comparison)"),
}
BASE_METHODS = ("ekf", "lm", "pf", "svm", "ga", "epf", "lmga", "sga")


def algorithm_keys() -> list[str]:
    return list(REGISTRY)


def calibrator_class(key: str):
    if key not in REGISTRY:
        raise ValueError(f"algorithm: unknown {key!r}; known: {', '.join(REGISTRY)}")
    module, cls, _ = REGISTRY[key]
    return getattr(import_module(f"{__package__}.{module}"), cls)


def make_calibrator(key: str, **options):
    """A calibrator by key with options; unknown options raise ValueError naming them."""
    return calibrator_class(key)().set_params(**options)
