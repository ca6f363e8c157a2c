"""MLP residual model (the paper's ANN comparison model, its ref. [7]).

A multilayer perceptron of the joint angles' sines and cosines (``'trig'``
features) learns the residual the incoming model leaves, with weight decay on
all weights and early stopping on an inner validation split of the training
set (see :mod:`calib_core.methods.inner_validation`).
"""
from __future__ import annotations

from calib_core.methods.constraints import Interval, Choice, Boolean, Sequence
from calib_core.methods.compensator import ResidualCompensator
from calib_core.methods.residual_models import NetworkResidual


class MLPCompensator(ResidualCompensator):
    """Features -> hidden layers -> linear output, weight decay, early stopping.

    Parameters
    ----------
    hidden : tuple of int
        Units per hidden layer (default (32, 32)).
    activation : {'tanh', 'relu', 'sigmoid'}
        Hidden-layer activation (default 'tanh').
    alpha : float
        Weight decay: L2 coefficient on all weights (not biases), in units of the
        scaled loss (residual divided by its RMS; default 1e-3).
    features : str
        Feature map (see :func:`features.joint_features`); default ``'trig'``
        (sin q, cos q).
    max_iter : int
        Most L-BFGS iterations per network (default 400).
    validation_fraction : float
        Share of the training samples held out for early stopping (default 0.2).
    refit : bool
        Retrain on the whole training set for the early-stopped iteration count (default True).
    n_networks : int
        Networks from different initial weights and inner splits, averaged (default 3).
    geometric_basis : bool
        Add the incoming model's first-order geometric term ``J(q) beta`` (see
        :func:`features.geometric_basis`) to the output (default True).
    random_state : int or Generator
        Initial weights and inner splits.
    """

    key = "ann"
    kind = "compensator"
    _parameter_constraints = {
        "hidden": [Sequence(Interval(int, 1, 1024), 1, 5)],
        "activation": [Choice(("tanh", "relu", "sigmoid"))],
        "alpha": [Interval(float, 0, 1e6)],
        "features": [Choice(("angles", "trig", "trig2", "kernel", "kernel_trig"))],
        "max_iter": [Interval(int, 1, 20000)],
        "validation_fraction": [Interval(float, 0, 0.5, closed="left")],
        "refit": [Boolean()],
        "n_networks": [Interval(int, 1, 50)],
        "geometric_basis": [Boolean()],
    }

    def __init__(self, hidden=(32, 32), activation: str = "tanh", alpha: float = 1e-3,
                 features: str = "trig", max_iter: int = 400, validation_fraction: float = 0.2,
                 refit: bool = True, n_networks: int = 3, geometric_basis: bool = True,
                 random_state=0):
        self.hidden = hidden
        self.activation = activation
        self.alpha = alpha
        self.features = features
        self.max_iter = max_iter
        self.validation_fraction = validation_fraction
        self.refit = refit
        self.n_networks = n_networks
        self.geometric_basis = geometric_basis
        self.random_state = random_state

    def _residual_model(self):
        return NetworkResidual(self.features, tuple(self.hidden), self.activation, "all", self.alpha,
                               self.max_iter, self.validation_fraction, self.refit, self.n_networks)
