"""Gaussian RBF network residual model (the paper's RBF comparison model, its ref. [33]).

Centres are found by weighted k-means on the standardised joint angles (seeded
with a random subset of the training poses), every unit has the width
``width_factor * mean distance from a centre to its nearest other centre``, and
the linear output layer (plus a bias and, by default, the first-order
geometric term of the incoming model) is a ridge regression solved in closed
form. The ridge coefficient and the width factor are chosen on an inner
validation split of the training set, then the output layer is solved again on
the whole training set.
"""
from __future__ import annotations

import numpy as np

from calib_core.methods.blocks import ModelFileError, read_array, read_field, register_block
from calib_core.methods.compensator import ResidualCompensator, ResidualPrediction
from calib_core.methods.constraints import Interval, Choice, Boolean, Sequence
from calib_core.methods.features import Standardizer, joint_features
from calib_core.methods.inner_validation import inner_split, weighted_mse
from calib_core.methods.residual_models import ResidualModel


def kmeans(X: np.ndarray, weight: np.ndarray, k: int, rng: np.random.Generator,
           n_iter: int = 30) -> np.ndarray:
    """Weighted Lloyd iterations from k distinct random samples of non-zero weight -> (k, d)."""
    active = np.flatnonzero(weight > 0)
    centres = X[active[rng.permutation(len(active))[:k]]].copy()
    Xa, wa = X[active], weight[active]
    for _ in range(n_iter):
        label = np.argmin(((Xa[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
        mass = np.bincount(label, weights=wa, minlength=len(centres))
        sums = np.stack([np.bincount(label, weights=wa * Xa[:, j], minlength=len(centres))
                         for j in range(X.shape[1])], axis=1)
        moved = np.where(mass[:, None] > 0, sums / np.maximum(mass, 1e-300)[:, None], centres)
        if np.allclose(moved, centres):
            break
        centres = moved
    return centres


class RBFResidual(ResidualModel):
    """Closed-form Gaussian RBF network; see :class:`RBFCompensator` for the options."""

    def __init__(self, n_centers, width_factors, lambdas, features, validation_fraction):
        self.n_centers, self.width_factors, self.lambdas = n_centers, width_factors, lambdas
        self.features, self.validation_fraction = features, validation_fraction

    def _design(self, joints, basis, width):
        X = self.scaler_(joint_features(np.asarray(joints, dtype=float), self.features))
        d2 = ((X[:, None, :] - self.centres_[None]) ** 2).sum(-1)
        phi = np.column_stack([np.exp(-0.5 * d2 / width ** 2), np.ones(len(X))])
        n, c = phi.shape
        dim = self.dim_
        A = np.zeros((n, dim, c * dim))
        for d in range(dim):
            A[:, d, d * c:(d + 1) * c] = phi
        if basis is not None:
            A = np.concatenate([A, basis], axis=2)
        return A

    def _solve(self, A, residual, weight, lam):
        sw = np.sqrt(weight)[:, None, None]
        M = (sw * A).reshape(-1, A.shape[2])
        b = (sw[:, :, 0] * residual).ravel()
        pen = np.full(A.shape[2], lam)
        units = len(self.centres_) + 1                   # Gaussians + bias per output column
        pen[np.arange(self.dim_) * units + units - 1] = 0.0  # biases are not penalised
        return np.linalg.solve(M.T @ M + np.diag(pen) * weight.sum(), M.T @ b)

    def fit(self, joints, residual, weight, rng, basis=None, progress=None):
        X = joint_features(joints, self.features)
        self.scaler_ = Standardizer.fit(X, weight)
        self.dim_ = residual.shape[1]
        self.n_basis_ = 0 if basis is None else basis.shape[2]
        k = min(int(self.n_centers), int(np.count_nonzero(weight)))
        self.centres_ = kmeans(self.scaler_(X), weight, k, rng)
        gap = np.sqrt(((self.centres_[:, None] - self.centres_[None]) ** 2).sum(-1))
        np.fill_diagonal(gap, np.inf)
        spacing = float(np.mean(gap.min(axis=1))) if k > 1 else 1.0
        w_fit, w_val = inner_split(weight, self.validation_fraction, rng)
        scores = {}
        for i, factor in enumerate(self.width_factors):
            if progress is not None:
                progress(i / len(self.width_factors), f"width factor {factor:g}")
            A = self._design(joints, basis, factor * spacing)
            for lam in self.lambdas:
                coef = self._solve(A, residual, w_fit, lam)
                scores[(factor, lam)] = weighted_mse(residual - A @ coef, w_val) if w_val.any() else 0.0
        self.width_factor_, self.lambda_ = min(scores, key=scores.get)
        self.val_mse_ = float(scores[(self.width_factor_, self.lambda_)])
        self.width_ = self.width_factor_ * spacing
        self.coef_ = self._solve(self._design(joints, basis, self.width_), residual, weight, self.lambda_)
        return self

    def predict(self, joints, basis=None):
        if basis is None and self.n_basis_:
            return self.network(joints)
        return self._design(joints, basis, self.width_) @ self.coef_

    def network(self, joints):
        units = self.dim_ * (len(self.centres_) + 1)
        return self._design(joints, None, self.width_) @ self.coef_[:units]

    def basis_coef(self):
        return self.coef_[self.dim_ * (len(self.centres_) + 1):] if self.n_basis_ else None

    def saved_fields(self) -> dict:
        """The fitted network as the fields of an ``rbf_network`` block: features, mean and scale
        (n_in,), centres (k, n_in), width and coef (dim * (k + 1) + m; the last m are beta)."""
        return {"features": self.features, "mean": self.scaler_.mean, "scale": self.scaler_.scale,
                "centres": self.centres_, "width": self.width_, "coef": self.coef_}

    @classmethod
    def from_dict(cls, d: dict, ctx, where: str) -> "RBFResidual":
        """The fitted network of a block's fields (:meth:`saved_fields`; ``dim`` from the block's
        context); predicts only (its training options are not saved)."""
        centres = read_array(read_field(d, "centres", where), f"{where}.centres")
        if centres.ndim != 2:
            raise ModelFileError(f"{where}.centres: expected a list of points")
        n_in = centres.shape[1]
        fitted = cls.__new__(cls)
        fitted.features, fitted.centres_, fitted.dim_ = read_field(d, "features", where), centres, ctx.template.dim
        fitted.scaler_ = Standardizer(read_array(read_field(d, "mean", where), f"{where}.mean", (n_in,)),
                                      read_array(read_field(d, "scale", where), f"{where}.scale", (n_in,)))
        fitted.width_ = float(read_field(d, "width", where))
        fitted.coef_ = read_array(read_field(d, "coef", where), f"{where}.coef")
        fitted.n_basis_ = len(fitted.coef_) - fitted.dim_ * (len(centres) + 1)
        return fitted

    def summary(self) -> dict:
        """Chosen width factor and ridge lambda, inner-validation MSE (mm^2)."""
        return {"width_factor": self.width_factor_, "lambda": self.lambda_, "val_mse_mm2": self.val_mse_,
                "n_centers": len(self.centres_)}


@register_block("rbf_network")
class RBFNetworkBlock(ResidualPrediction):
    """``base(q) + A(q) @ coef``: Gaussian units and a bias per output, then the basis term."""

    residual_class = RBFResidual
    default_name = "RBF network"
    # Chosen on real-data transfer splits 1-3 (benchmarks/bench_transfer.py; figures in the
    # README): its first-order term, fitted beside the Gaussian units, is no geometry of its own,
    # so carried with the new tool it moved another reflector further off than the nominal robot;
    # the whole correction as one joint change does not.
    carry_whole = True
    transfer = ("its whole correction at the calibrated tool point (network and first-order term) is "
                "carried as the smallest joint-angle change that makes it")


class RBFCompensator(ResidualCompensator):
    """Gaussian RBF network on the joint angles, ridge output layer in closed form.

    Parameters
    ----------
    n_centers : int
        Gaussian units (k-means centres; default 64, at most the number of samples).
    width_factors : tuple of float
        Candidate widths in units of the mean nearest-centre spacing; the best on
        the inner split is used (default (1, 2, 4)).
    lambdas : tuple of float
        Candidate ridge coefficients on the output weights (per unit of summed
        sample weight, residual in mm); the best on the inner split is used
        (default (1e-4, 1e-3, 1e-2, 1e-1, 1)).
    features : str
        Feature map before standardising (see :func:`features.joint_features`);
        default ``'angles'``.
    validation_fraction : float
        Share of the training samples held out to choose width and lambda (default 0.2).
    geometric_basis : bool
        Add the incoming model's first-order geometric term ``J(q) beta`` (see
        :func:`features.geometric_basis`, ridge-penalised like the weights) to the
        output layer (default True).
    random_state : int or Generator
        k-means seeds and the inner split.
    """

    key = "rbf"
    kind = "compensator"
    block_class = RBFNetworkBlock
    transfer_note = ("geometry; its whole correction at the calibrated tool point (network and "
                     "first-order term) is carried as the smallest joint-angle change that makes it")
    _parameter_constraints = {
        "n_centers": [Interval(int, 1, 2000)],
        "width_factors": [Sequence(Interval(float, 0, 1e3, closed="right"), 1, 10)],
        "lambdas": [Sequence(Interval(float, 0, 1e6, closed="right"), 1, 20)],
        "features": [Choice(("angles", "trig", "trig2", "kernel", "kernel_trig"))],
        "validation_fraction": [Interval(float, 0, 0.5, closed="left")],
        "geometric_basis": [Boolean()],
    }

    def __init__(self, n_centers: int = 64, width_factors=(1.0, 2.0, 4.0),
                 lambdas=(1e-4, 1e-3, 1e-2, 1e-1, 1.0), features: str = "angles",
                 validation_fraction: float = 0.2, geometric_basis: bool = True, random_state=0):
        self.n_centers = n_centers
        self.width_factors = width_factors
        self.lambdas = lambdas
        self.features = features
        self.validation_fraction = validation_fraction
        self.geometric_basis = geometric_basis
        self.random_state = random_state

    def _residual_model(self):
        return RBFResidual(self.n_centers, tuple(self.width_factors), tuple(self.lambdas), self.features,
                           self.validation_fraction)
