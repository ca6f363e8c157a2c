"""The paper's "SVM" kernel network (Eq. 18-20): a residual model of the joint angles.

Features ``K(q_i, q_j) = q_i q_j`` (all pairwise products of the joint angles,
i <= j) together with the angles themselves and their sines and cosines (the
``'kernel_trig'`` map: 39 features for six joints) feed one sigmoid hidden
layer ``h2 = g(w1 K + b1)``; the output ``L' = w2 h2 + b2`` is the residual in
the measurement's dimension (``model.dim``: 1 cable, 3 per target, 12 pose). The loss is Eq. 18, the
weighted mean squared residual plus ``lambda/2 |w2|^2``, minimised full-batch by
L-BFGS on the analytic gradient (Eq. 20 by back-propagation).

The sines and cosines are there because, alone, this method compensates the
"before" model (nominal kinematics with the setup fitted), whose ~2 mm
geometric error is a trigonometric function of the angles; the products alone
fit it poorly. Even so, ~100 poses cannot teach a network that error from the
angles, so by default the output layer
also carries the incoming model's first-order geometric term ``J(q) beta``
(``geometric_basis``; see :func:`features.geometric_basis`), penalised by
the same lambda. Five networks from different initial weights and inner
splits are averaged.

The kernel products extrapolate badly on some ~100-pose sets yet help on the 785 real
laser-tracker points, so by default (``features='auto'``) 3-fold cross-validation on the
training set chooses between ``'kernel_trig'`` and ``'trig'``.
"""
from __future__ import annotations

from calib_core.methods.constraints import Interval, Choice, Boolean
from calib_core.methods.compensator import ResidualCompensator
from calib_core.methods.residual_models import NetworkResidual


class KernelNetwork(ResidualCompensator):
    """Kernel features -> sigmoid layer -> linear output, L2 on the output weights.

    Parameters
    ----------
    hidden : int
        Sigmoid units in the hidden layer (default 32).
    lam : float
        lambda_1 of Eq. 18: L2 coefficient on the output weights w2, in units of the
        scaled loss (residual divided by its RMS; default 1e-3).
    features : {'auto', 'kernel_trig', 'kernel', 'trig', 'trig2', 'angles'}
        Feature map (see :func:`features.joint_features`). ``'auto'`` (default) picks
        ``'kernel_trig'`` (the paper's kernel plus sines and cosines) or ``'trig'`` by
        cross-validation on the training set: the kernel products extrapolate badly on
        some ~100-pose sets and help on larger ones.
    cv_folds : int
        Folds of that cross-validation (default 3; one network per fold and candidate).
    max_iter : int
        Most L-BFGS iterations per network (default 400).
    validation_fraction : float
        Share of the training samples held out for early stopping (default 0.2); 0
        trains on all samples for ``max_iter`` iterations.
    refit : bool
        Retrain on the whole training set for the early-stopped iteration count (default True).
    n_networks : int
        Networks from different initial weights and inner splits, averaged (default 5).
    geometric_basis : bool
        Add the incoming model's first-order geometric term ``J(q) beta`` (J its
        parameter Jacobian at q, beta penalised by ``lam`` too) to the output layer
        (default True): with ~100 poses the network alone cannot learn the ~2 mm
        geometric error of the "before" model from the angles.
    random_state : int or Generator
        Initial weights and inner splits.
    """

    key = "svm"
    kind = "compensator"
    _parameter_constraints = {
        "hidden": [Interval(int, 1, 1024)],
        "lam": [Interval(float, 0, 1e6)],
        "features": [Choice(("auto", "kernel_trig", "kernel", "trig", "trig2", "angles"))],
        "cv_folds": [Interval(int, 2, 10)],
        "max_iter": [Interval(int, 1, 20000)],
        "validation_fraction": [Interval(float, 0, 0.5, closed="left")],
        "refit": [Boolean()],
        "n_networks": [Interval(int, 1, 50)],
        "geometric_basis": [Boolean()],
    }

    def __init__(self, hidden: int = 32, lam: float = 1e-3, features: str = "auto", cv_folds: int = 3,
                 max_iter: int = 400, validation_fraction: float = 0.2, refit: bool = True,
                 n_networks: int = 5, geometric_basis: bool = True, random_state=0):
        self.hidden = hidden
        self.lam = lam
        self.features = features
        self.cv_folds = cv_folds
        self.max_iter = max_iter
        self.validation_fraction = validation_fraction
        self.refit = refit
        self.n_networks = n_networks
        self.geometric_basis = geometric_basis
        self.random_state = random_state

    def _residual_model(self):
        return NetworkResidual(self.features, (self.hidden,), "sigmoid", "output", self.lam,
                               self.max_iter, self.validation_fraction, self.refit, self.n_networks,
                               cv_folds=self.cv_folds)
