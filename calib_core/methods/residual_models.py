"""Learned residual functions of the joints: the interface and the averaged network.

A residual model learns what a geometric model leaves, ``residual(q)`` (N, dim) mm of the
joints q (N, nj) rad, optionally with linear features (the first-order geometric term) whose
coefficients are fitted with it.
"""
from __future__ import annotations

import numpy as np

from calib_core.methods.base import share
from calib_core.methods.blocks import ModelFileError, read_array, read_field
from calib_core.methods.features import FEATURES, Standardizer, joint_features
from calib_core.methods.inner_validation import cv_folds, inner_split, weighted_mse
from calib_core.methods.network import Network, squared_loss, train_network


class ResidualModel:
    """A learned residual function of the joints.

    ``fit(joints, residual, weight, rng, basis=None, progress=None)`` and ``predict(joints,
    basis=None)``; ``basis`` (N, dim, m) are optional linear features (see
    :func:`geometric_basis`) whose coefficients are fitted with the model; ``progress(fraction,
    message)`` as a method's.
    """

    def fit(self, joints, residual, weight, rng, basis=None, progress=None) -> "ResidualModel":
        raise NotImplementedError

    def predict(self, joints, basis=None) -> np.ndarray:
        raise NotImplementedError

    def network(self, joints) -> np.ndarray:
        """The learned part without the basis term, (N, dim) mm."""
        raise NotImplementedError

    def basis_coef(self) -> np.ndarray | None:
        """Coefficients beta (m,) of the basis term (``predict = network + basis @ beta``)."""
        raise NotImplementedError


class NetworkResidual(ResidualModel):
    """Residual (N, dim) mm = (network(standardised features(q)) + basis @ beta) * y_scale.

    ``y_scale`` is the weighted RMS of the training residual. Tuning on the inner
    split: each network is trained on the fitting part with the best validation
    checkpoint kept; with ``refit`` it is then retrained from the same initial
    weights on the whole training set for the best iteration count.
    ``n_networks`` networks (each its own initial weights and inner split) are
    averaged. ``features='auto'`` first chooses the map among ``AUTO_FEATURES`` by
    ``cv_folds``-fold cross-validation on the training set (one network per fold);
    the choice is ``features_``.
    """

    AUTO_FEATURES = ("kernel_trig", "trig")

    def __init__(self, features: str, hidden, activation: str, penalty: str, alpha: float,
                 max_iter: int, validation_fraction: float, refit: bool, n_networks: int,
                 output_gain: float = 0.1, cv_folds: int = 3):
        self.features, self.hidden, self.activation = features, tuple(hidden), activation
        self.penalty, self.alpha, self.max_iter = penalty, alpha, max_iter
        self.validation_fraction, self.refit, self.n_networks = validation_fraction, refit, n_networks
        self.output_gain, self.cv_folds = output_gain, cv_folds

    def _choose_features(self, joints, residual, weight, rng, basis, progress=None) -> str:
        """The map of ``AUTO_FEATURES`` with the lowest cross-validated RMSE (``cv_rmse_mm_``)."""
        folds = cv_folds(weight, self.cv_folds, rng)
        self.cv_rmse_mm_ = {}
        runs = len(self.AUTO_FEATURES) * len(folds)
        for i, kind in enumerate(self.AUTO_FEATURES):
            out_of_fold = np.zeros_like(residual)
            for j, fold in enumerate(folds):
                w_fit = weight.copy()
                w_fit[fold] = 0.0
                model = NetworkResidual(kind, self.hidden, self.activation, self.penalty, self.alpha, self.max_iter,
                                        self.validation_fraction, self.refit, 1, self.output_gain)
                run = i * len(folds) + j
                model.fit(joints, residual, w_fit, rng, basis,
                          share(progress, run / runs, (run + 1) / runs, f"features {kind}, fold {j + 1} of {len(folds)}: "))
                out_of_fold[fold] = model.predict(joints[fold], None if basis is None else basis[fold])
            self.cv_rmse_mm_[kind] = float(np.sqrt(weighted_mse(residual - out_of_fold, weight)))
        return min(self.cv_rmse_mm_, key=self.cv_rmse_mm_.get)

    def fit(self, joints, residual, weight, rng, basis=None, progress=None):
        # progress: the feature choice and every network an equal share of the trainings
        n_cv = len(self.AUTO_FEATURES) * self.cv_folds if self.features == "auto" else 0
        total = n_cv + self.n_networks
        if self.features == "auto":
            self.features_ = self._choose_features(joints, residual, weight, rng, basis,
                                                   share(progress, 0.0, n_cv / total, "choosing the features, "))
        elif self.features not in FEATURES:
            raise ValueError(f"features: expected 'auto' or one of {FEATURES}, got {self.features!r}")
        else:
            self.features_ = self.features
        X_raw = joint_features(joints, self.features_)
        self.scaler_ = Standardizer.fit(X_raw, weight)
        X = self.scaler_(X_raw)
        self.y_scale_ = float(np.sqrt(weighted_mse(residual, weight))) or 1.0
        Y = residual / self.y_scale_
        B = None if basis is None else basis / self.y_scale_
        self.net_ = Network((X.shape[1], *self.hidden, residual.shape[1]), self.activation)
        mask = self.net_.output_mask() if self.penalty == "output" else self.net_.weight_mask()
        m = 0 if B is None else B.shape[2]
        self.n_basis_ = m
        penalty = self.alpha * np.concatenate([mask, np.ones(m)])
        self.thetas_, self.reports_ = [], []
        for i in range(self.n_networks):
            part = share(progress, (n_cv + i) / total, (n_cv + i + 1) / total,
                         f"network {i + 1} of {self.n_networks}" if self.n_networks > 1 else "network")
            theta0 = np.concatenate([self.net_.init(rng, self.output_gain), np.zeros(m)])
            w_fit, w_val = inner_split(weight, self.validation_fraction, rng)
            if w_val.any():
                half = 0.5 if self.refit else 1.0        # the early-stopped training, then the refit
                theta, report = train_network(self.net_, theta0, X, squared_loss(Y, w_fit), penalty,
                                              self.max_iter, squared_loss(Y, w_val), basis=B,
                                              progress=share(part, 0.0, half))
                if self.refit:
                    theta, _ = train_network(self.net_, theta0, X, squared_loss(Y, weight), penalty,
                                             max(report.best_iter, 1), basis=B,
                                             progress=share(part, 0.5, 1.0, ", refit"))
            else:
                theta, report = train_network(self.net_, theta0, X, squared_loss(Y, weight), penalty,
                                              self.max_iter, basis=B, progress=part)
            self.thetas_.append(theta)
            self.reports_.append(report)
        return self

    def network(self, joints):
        X = self.scaler_(joint_features(np.asarray(joints, dtype=float), self.features_))
        k = self.net_.n_params
        return self.y_scale_ * np.mean([self.net_.forward(t[:k], X) for t in self.thetas_], axis=0)

    def basis_coef(self):
        return np.mean(self.thetas_, axis=0)[self.net_.n_params:] if self.n_basis_ else None

    def predict(self, joints, basis=None):
        out = self.network(joints)
        if basis is not None:
            out = out + basis @ self.basis_coef()
        return out

    def saved_fields(self) -> dict:
        """The fitted networks as the fields of a ``residual_network`` block (see
        :class:`compensator.ResidualNetworkBlock`): features, mean and scale (n_in,), sizes,
        activation, networks (n_networks, n_params + m; the last m are beta) and y_scale (mm)."""
        return {"features": self.features_, "mean": self.scaler_.mean, "scale": self.scaler_.scale,
                "sizes": self.net_.sizes, "activation": self.net_.activation,
                "networks": np.stack(self.thetas_), "y_scale": self.y_scale_}

    @classmethod
    def from_dict(cls, d: dict, ctx, where: str) -> "NetworkResidual":
        """The fitted networks of a block's fields (:meth:`saved_fields`); predicts only (its
        training options are not saved)."""
        sizes = [int(s) for s in read_field(d, "sizes", where)]
        thetas = read_array(read_field(d, "networks", where), f"{where}.networks")
        if thetas.ndim != 2:
            raise ModelFileError(f"{where}.networks: expected a list of weight vectors")
        net = Network(sizes, read_field(d, "activation", where))
        if thetas.shape[1] < net.n_params:
            raise ModelFileError(f"{where}: networks have {thetas.shape[1]} weights, the layers need {net.n_params}")
        fitted = cls.__new__(cls)
        fitted.features_, fitted.net_, fitted.thetas_ = read_field(d, "features", where), net, thetas
        fitted.scaler_ = Standardizer(read_array(read_field(d, "mean", where), f"{where}.mean", (sizes[0],)),
                                      read_array(read_field(d, "scale", where), f"{where}.scale", (sizes[0],)))
        fitted.y_scale_ = float(read_field(d, "y_scale", where))
        fitted.n_basis_ = thetas.shape[1] - net.n_params
        return fitted

    def summary(self) -> dict:
        """JSON-able training figures (validation MSE in mm^2)."""
        out = {"features": self.features_, "n_iter": [r.n_iter for r in self.reports_],
               "best_iter": [r.best_iter for r in self.reports_],
               "val_mse_mm2": [r.val_mse * self.y_scale_ ** 2 for r in self.reports_]}
        if self.features == "auto":
            out["cv_rmse_mm"] = self.cv_rmse_mm_
        return out
