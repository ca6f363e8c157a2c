"""Shared machinery of the residual-compensating methods (neural networks on joint angles).

A compensator keeps a geometric model and learns what it leaves,
``residual(q) = measured - base_prediction(q)``, shape (N, dim) mm, as a function
of the joint angles q (N, 6) rad; its prediction is ``base(q) + residual_hat(q)``.

Pieces shared by ``svm``, ``ann``, ``rbf``, ``bp`` and ``sga``:

* :func:`joint_features` — the feature maps of the joint angles;
* :class:`Standardizer` — weighted feature centring and scaling;
* :func:`inner_split` — the inner validation split of the TRAINING set used for
  every tuning decision (early stopping, regularisation); the test split never
  enters a fit;
* :class:`Network` and :func:`train_network` — a small fully connected network
  with analytic back-propagation, trained full-batch by L-BFGS (numpy) with the best
  validation checkpoint kept;
* :class:`ResidualCompensator` — the estimator base: the incoming model (or a
  given fitted calibrator) plus a learned residual;
* :class:`Compensated` and :func:`compensate` — a residual model on top of any
  fitted geometric calibrator (used by ``sga``, the ensemble and e.g. ``lm`` +
  ``svm``).

Sample weights enter every loss as ``sum_i w_i |e_i|^2 / sum_i w_i``. A zero
weight is exactly a removed sample: statistics are weighted, and every random
draw (initial weights, the inner split, centre seeds) is made only over the
samples with non-zero weight in their given order, so removing a zero-weight
row leaves every draw unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..measurement import CalibrationModel, joint_jacobian
from .base import Calibrator, check_stop, clone, notify, share
from .registry import make_calibrator

FEATURES = ("angles", "trig", "trig2", "kernel", "kernel_trig")


def joint_features(joints: np.ndarray, kind: str) -> np.ndarray:
    """Feature map of joint angles.

    Parameters
    ----------
    joints : ndarray, shape (N, nj), rad
    kind : str
        ``'angles'``: q (nj); ``'trig'``: sin q, cos q (2 nj); ``'trig2'``: sin q,
        cos q, sin 2q, cos 2q (4 nj); ``'kernel'``: q and the paper's kernel
        products K(q_i, q_j) = q_i q_j for i <= j (nj + nj(nj+1)/2); ``'kernel_trig'``:
        ``'kernel'`` plus sin q, cos q (for nj = 6: 39 features).

    Returns
    -------
    ndarray, shape (N, n_features)
    """
    q = np.asarray(joints, dtype=float)
    if kind == "angles":
        return q.copy()
    if kind in ("trig", "trig2"):
        parts = [np.sin(q), np.cos(q)]
        if kind == "trig2":
            parts += [np.sin(2 * q), np.cos(2 * q)]
        return np.hstack(parts)
    if kind in ("kernel", "kernel_trig"):
        i, j = np.triu_indices(q.shape[1])
        parts = [q, q[:, i] * q[:, j]]
        if kind == "kernel_trig":
            parts += [np.sin(q), np.cos(q)]
        return np.hstack(parts)
    raise ValueError(f"features: expected one of {FEATURES}, got {kind!r}")


def weighted_mse(error: np.ndarray, weight: np.ndarray) -> float:
    """``sum_i w_i |e_i|^2 / sum_i w_i`` for errors (N, dim) and weights (N,), mm^2."""
    return float(np.sum(weight * np.sum(error ** 2, axis=1)) / np.sum(weight))


@dataclass
class Standardizer:
    """Weighted centring and scaling of features: ``(X - mean) / scale``."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray, weight: np.ndarray) -> "Standardizer":
        w = weight / weight.sum()
        mean = w @ X
        sd = np.sqrt(w @ (X - mean) ** 2)
        return cls(mean, np.where(sd > 1e-12, sd, 1.0))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean) / self.scale


def inner_split(weight: np.ndarray, fraction: float, rng: np.random.Generator):
    """Weights of the fitting part and of the validation part of the training set.

    The samples with non-zero weight are permuted by ``rng`` and the first
    ``round(fraction * n_nonzero)`` (at least 1 when ``fraction > 0``) become the
    validation part.

    Returns
    -------
    w_fit, w_val : ndarray, shape (N,)
        ``weight`` with the other part's entries set to zero (``w_val`` all zero
        when ``fraction`` is 0).
    """
    active = np.flatnonzero(weight > 0)
    n_val = 0 if fraction <= 0 else max(1, int(round(fraction * len(active))))
    if n_val >= len(active):
        raise ValueError(f"validation_fraction={fraction} leaves no sample to fit")
    val = active[rng.permutation(len(active))[:n_val]]
    w_val = np.zeros_like(weight)
    w_val[val] = weight[val]
    return weight - w_val, w_val


ACTIVATIONS = ("sigmoid", "tanh", "relu")


def _activate(z: np.ndarray, kind: str, derivative: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Activation and (with ``derivative``, else None) its derivative with respect to z."""
    if kind == "sigmoid":
        h = 0.5 * (1.0 + np.tanh(0.5 * z))
        return h, h * (1.0 - h) if derivative else None
    if kind == "tanh":
        h = np.tanh(z)
        return h, 1.0 - h ** 2 if derivative else None
    if kind == "relu":
        return np.maximum(z, 0.0), (z > 0).astype(float) if derivative else None
    raise ValueError(f"activation: expected one of {ACTIVATIONS}, got {kind!r}")


class Network:
    """Fully connected network ``x -> (hidden layers) -> linear output``.

    Parameters are one flat vector ``theta`` holding ``(W_l, b_l)`` per layer,
    ``W_l`` of shape (n_in, n_out).

    Parameters
    ----------
    sizes : sequence of int
        Input size, hidden sizes, output size.
    activation : {'sigmoid', 'tanh', 'relu'}
        Hidden-layer activation.
    """

    def __init__(self, sizes, activation: str):
        _activate(np.zeros(1), activation)
        self.sizes = tuple(int(s) for s in sizes)
        self.activation = activation
        self.shapes = [(a, b) for a, b in zip(self.sizes[:-1], self.sizes[1:])]
        self.n_params = sum(a * b + b for a, b in self.shapes)

    def init(self, rng: np.random.Generator, output_gain: float = 0.1) -> np.ndarray:
        """Glorot-normal hidden weights, output weights times ``output_gain``, zero biases."""
        parts = []
        for k, (a, b) in enumerate(self.shapes):
            gain = output_gain if k == len(self.shapes) - 1 else 1.0
            parts += [gain * rng.normal(0.0, np.sqrt(2.0 / (a + b)), (a, b)).ravel(), np.zeros(b)]
        return np.concatenate(parts)

    def unpack(self, theta: np.ndarray) -> list:
        layers, at = [], 0
        for a, b in self.shapes:
            W = theta[at:at + a * b].reshape(a, b)
            at += a * b
            layers.append((W, theta[at:at + b]))
            at += b
        return layers

    def output_mask(self) -> np.ndarray:
        """Boolean mask of the output layer's weights (not its bias) in theta."""
        mask = np.zeros(self.n_params, dtype=bool)
        a, b = self.shapes[-1]
        start = self.n_params - a * b - b
        mask[start:start + a * b] = True
        return mask

    def weight_mask(self) -> np.ndarray:
        """Boolean mask of all weights (no biases) in theta."""
        mask, at = np.zeros(self.n_params, dtype=bool), 0
        for a, b in self.shapes:
            mask[at:at + a * b] = True
            at += a * b + b
        return mask

    def forward(self, theta: np.ndarray, X: np.ndarray, keep: bool = False):
        """Outputs (N, n_out); with ``keep`` also the cache for :meth:`backward`."""
        layers = self.unpack(theta)
        h, cache = X, []
        for W, b in layers[:-1]:
            a, da = _activate(h @ W + b, self.activation, derivative=keep)
            cache.append((h, da))
            h = a
        W, b = layers[-1]
        cache.append((h, None))
        out = h @ W + b
        return (out, cache) if keep else out

    def backward(self, theta: np.ndarray, cache: list, d_out: np.ndarray) -> np.ndarray:
        """Gradient (n_params,) of a loss with d loss / d outputs ``d_out`` (N, n_out)."""
        layers = self.unpack(theta)
        grads, delta = [], d_out
        for k in range(len(layers) - 1, -1, -1):
            h, _ = cache[k]
            grads.append(delta.sum(axis=0))
            grads.append((h.T @ delta).ravel())
            if k > 0:
                delta = (delta @ layers[k][0].T) * cache[k - 1][1]
        return np.concatenate(grads[::-1])


def lbfgs(fun, x0: np.ndarray, max_iter: int, callback=None, memory: int = 10,
          gtol: float = 1e-9) -> tuple[np.ndarray, int]:
    """Minimise ``fun(x) -> (value, gradient)`` by L-BFGS with a backtracking line search.

    A numpy implementation (two-loop recursion, Armijo backtracking, curvature
    pairs kept only when ``s.y > 0``): on these problems with ~1e3 parameters it
    spends its time in ``fun``, not in threaded level-1 BLAS calls as SciPy's
    L-BFGS-B does. ``callback(x)`` runs after every iteration.

    Returns
    -------
    x : ndarray
        The last iterate.
    n_iter : int
        Iterations done.
    """
    x = np.array(x0, dtype=float)
    f, g = fun(x)
    pairs, nit = [], 0
    while nit < max_iter and np.max(np.abs(g)) > gtol:
        d = -g
        alphas = []
        for s_k, y_k, rho in reversed(pairs):
            a_k = rho * (s_k @ d)
            d = d - a_k * y_k
            alphas.append(a_k)
        if pairs:
            s_k, y_k, _ = pairs[-1]
            d = d * (s_k @ y_k) / (y_k @ y_k)
        else:
            d = d / max(np.linalg.norm(g), 1.0)
        for (s_k, y_k, rho), a_k in zip(pairs, reversed(alphas)):
            d = d + s_k * (a_k - rho * (y_k @ d))
        slope = g @ d
        if slope >= 0:
            pairs, d = [], -g / max(np.linalg.norm(g), 1.0)
            slope = g @ d
        t = 1.0
        for _ in range(40):
            f_new, g_new = fun(x + t * d)
            if f_new <= f + 1e-4 * t * slope:
                break
            t *= 0.5
        else:
            break
        s_k, y_k = t * d, g_new - g
        if s_k @ y_k > 1e-12:
            pairs.append((s_k, y_k, 1.0 / (s_k @ y_k)))
            pairs = pairs[-memory:]
        x, f, g = x + s_k, f_new, g_new
        nit += 1
        if callback is not None:
            callback(x)
    return x, nit


@dataclass
class TrainReport:
    """How a network training went: iterations, best validation MSE (mm^2) and its iteration."""

    n_iter: int
    best_iter: int
    val_mse: float
    fit_mse: float


def train_network(net: Network, theta0: np.ndarray, X: np.ndarray, loss, penalty: np.ndarray,
                  max_iter: int, val_loss=None, basis: np.ndarray | None = None, progress=None
                  ) -> tuple[np.ndarray, TrainReport]:
    """Full-batch L-BFGS (:func:`lbfgs`) on ``loss + 0.5 * sum(penalty * theta^2)``.

    ``theta = [network parameters, beta]``: the network gives ``out = net(X)``
    and the optional linear block ``lin = basis @ beta``.

    Parameters
    ----------
    loss : callable
        ``loss(out, lin, grad=True) -> (value, d value / d out, d value / d lin)``
        on the fitting samples (``lin`` None without a basis; ``grad=False``: the
        value only).
    penalty : ndarray, shape (n_params + m,)
        Per-parameter L2 coefficients (0 for unpenalised ones).
    val_loss : callable or None
        Like ``loss``, on the validation samples; when given, the parameters with
        the lowest validation loss over the iterations are returned (early stopping).
    basis : ndarray, shape (N, dim, m), optional
        Linear features with coefficients beta (m,).
    progress : callable, optional
        ``progress(fraction)`` after every iteration, ``fraction`` = iterations / ``max_iter``;
        its ``check()``, when it has one, before (see :func:`~.base.check_stop`).
    """
    best = {"theta": theta0.copy(), "val": np.inf, "iter": 0}
    state, evaluated = {"iter": 0}, {"theta": None}
    k = net.n_params

    def lin(theta):
        return None if basis is None else basis @ theta[k:]

    def objective(theta):
        out, cache = net.forward(theta[:k], X, keep=True)
        lin_out = lin(theta)
        evaluated.update(theta=theta, out=out, lin=lin_out)   # an accepted step is the last point evaluated
        value, d_out, d_lin = loss(out, lin_out)
        grad = net.backward(theta[:k], cache, d_out)
        if basis is not None:
            grad = np.concatenate([grad, np.einsum("nok,no->k", basis, d_lin)])
        return value + 0.5 * np.sum(penalty * theta ** 2), grad + penalty * theta

    def value(theta, fun):
        return fun(net.forward(theta[:k], X), lin(theta), grad=False)

    def watch(theta):
        check_stop(progress)               # a cancel or time limit stops the network's training
        state["iter"] += 1
        if progress is not None:
            progress(state["iter"] / max_iter)
        if val_loss is not None:
            same = evaluated["theta"] is not None and np.array_equal(theta, evaluated["theta"])
            v = (val_loss(evaluated["out"], evaluated["lin"], grad=False) if same
                 else value(theta, val_loss))
            if v < best["val"]:
                best.update(theta=theta.copy(), val=v, iter=state["iter"])

    if val_loss is not None:
        watch(theta0)
        state["iter"] = 0
    max_iter = int(max_iter)
    last, n_iter = lbfgs(objective, theta0, max_iter, callback=watch)
    theta = last if val_loss is None else best["theta"]
    return theta, TrainReport(n_iter=n_iter, best_iter=int(best["iter"] if val_loss else n_iter),
                              val_mse=float(best["val"]), fit_mse=float(value(theta, loss)))


def squared_loss(target: np.ndarray, weight: np.ndarray):
    """Weighted MSE of ``out + lin`` to ``target`` (N, k), as a :func:`train_network` loss."""
    total = weight.sum()

    def loss(out, lin=None, grad=True):
        e = out - target if lin is None else out + lin - target
        value = np.sum(weight * np.sum(e ** 2, axis=1)) / total
        if not grad:
            return value
        d = 2.0 * weight[:, None] * e / total
        return value, d, d

    return loss


def geometric_basis(model: CalibrationModel, joints: np.ndarray) -> np.ndarray:
    """First-order geometric error basis: ``J(q) * scale``, shape (N, dim, n), mm.

    ``J`` is the model's analytic Jacobian in its identified parameters and
    ``scale`` their typical error sizes, so a residual ``basis @ beta`` with beta
    of order 1 is a typical small change of the geometric parameters.
    """
    return model.jacobian(None, joints)[1] * model.scale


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


def cv_folds(weight: np.ndarray, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``k`` folds (index arrays) of the samples with non-zero weight, permuted by ``rng``."""
    active = np.flatnonzero(weight > 0)
    if not 2 <= k <= len(active):
        raise ValueError(f"cv_folds: expected 2 <= cv_folds <= {len(active)} (weighted samples), got {k}")
    return np.array_split(active[rng.permutation(len(active))], k)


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

    def summary(self) -> dict:
        """JSON-able training figures (validation MSE in mm^2)."""
        out = {"features": self.features_, "n_iter": [r.n_iter for r in self.reports_],
               "best_iter": [r.best_iter for r in self.reports_],
               "val_mse_mm2": [r.val_mse * self.y_scale_ ** 2 for r in self.reports_]}
        if self.features == "auto":
            out["cv_rmse_mm"] = self.cv_rmse_mm_
        return out


def _base_predictor(base):
    """A predict callable for a fitted Calibrator or a CalibrationModel."""
    if isinstance(base, CalibrationModel):
        return lambda joints: base.predict(None, joints)
    return base.predict


class ResidualCompensator(Calibrator):
    """Base of the residual models: base prediction plus a learned residual.

    Subclasses define ``_residual_model() -> ResidualModel`` and the option
    ``geometric_basis`` (bool): add the first-order geometric term ``J(q) beta``
    of the base model (:func:`geometric_basis`) to the learned residual.
    ``fit(train, model)`` compensates ``model`` (the incoming "before" model,
    unchanged); ``fit(train, model, base=calibrator)`` compensates a fitted
    calibrator instead, whose ``result_.values/std`` are then reported.
    """

    kind = "compensator"
    transfer = "partial"
    transfer_note = ("geometry and its first-order term; the network's correction at the calibrated "
                     "tool point is carried as the smallest joint-angle change that makes it")
    # 'joint': the network's correction as a joint change, the first-order term with the new tool;
    # 'joint_all': the network's and the first-order term's correction together as a joint change
    network_transfer = "joint"

    def fit(self, train, model, sample_weight=None, progress=None, base=None):
        self.base_ = model if base is None else base
        return super().fit(train, model, sample_weight=sample_weight, progress=progress)

    def _residual_model(self) -> ResidualModel:
        raise NotImplementedError

    def _basis(self, joints):
        return geometric_basis(self.geometric_model_, joints) if self.geometric_basis else None

    def _fit(self, train, model, weight, rng, progress):
        base = self.base_
        self.geometric_model_ = base if isinstance(base, CalibrationModel) else base.model_
        self._geometric_result(self.geometric_model_,
                               message=f"{self.key}: residual model on the geometric model")
        if not isinstance(base, CalibrationModel):
            self.result_.std = base.result_.std.copy()
        self._base_predict = _base_predictor(base)
        residual = train.measurements - self._base_predict(train.joints)
        notify(progress, 0.1, f"{self.key}: training the residual model")
        self.residual_model_ = self._residual_model().fit(
            train.joints, residual, weight, rng, self._basis(train.joints),
            share(progress, 0.1, 1.0, f"{self.key}: training the residual model, "))
        fitted = residual - self.residual_model_.predict(train.joints, self._basis(train.joints))
        self.result_.extra = {"base_train_rmse": float(np.sqrt(weighted_mse(residual, weight))),
                              "compensated_train_rmse": float(np.sqrt(weighted_mse(fitted, weight)))}
        if hasattr(self.residual_model_, "summary"):
            self.result_.extra.update(self.residual_model_.summary())

    def _linear(self, model, joints):
        """The basis term ``J(q) scale @ beta`` (N, dim) of ``model``, 0 without a basis."""
        beta = self.residual_model_.basis_coef() if self.geometric_basis else None
        return 0.0 if beta is None else geometric_basis(model, joints) @ beta

    def predict(self, joints):
        """Base + network + first-order geometric term; the network is evaluated at the joints
        held within the calibrated ranges (its correction is held at their ends)."""
        joints = np.asarray(joints, dtype=float)
        network = self.residual_model_.network(self.region_.clamp(joints))
        return self._base_predict(joints) + network + self._linear(self.geometric_model_, joints)

    def predict_for_tool(self, joints, tool):
        """The base for ``tool`` plus the correction carried to ``tool``: with
        ``network_transfer='joint'`` the first-order term of the geometry with ``tool`` and the
        network's correction as the minimum-norm joint-angle change dq that makes it at the
        calibrated tool point, moved to ``tool`` (J_tool(q) dq); with ``'joint_all'`` the network's
        and the first-order term's correction together as that joint change. Either is
        :meth:`predict` at the calibrated tool point (the joint change gives back the correction)."""
        joints = np.asarray(joints, dtype=float)
        moved = self.geometric_model_.with_tool(tool)
        base = self.base_
        out = moved.predict(None, joints) if isinstance(base, CalibrationModel) else base.predict_for_tool(joints, tool)
        network = self.residual_model_.network(self.region_.clamp(joints))
        if self.network_transfer == "joint_all":
            return out + transfer_correction(self.geometric_model_, moved, joints,
                                             network + self._linear(self.geometric_model_, joints))
        return out + self._linear(moved, joints) + transfer_correction(self.geometric_model_, moved, joints, network)


def transfer_correction(calibrated: CalibrationModel, moved: CalibrationModel, joints, correction):
    """A measurement correction (N, dim) at ``calibrated``'s tool point carried to ``moved``'s.

    The smallest joint-angle change dq with ``J_q dq = correction`` (J_q the calibrated model's
    joint Jacobian, (N, dim, nj)) is applied through ``moved``'s joint Jacobian: (N, dim) mm.
    """
    _, Jc = joint_jacobian(calibrated, joints)
    _, Jm = joint_jacobian(moved, joints)
    gram = Jc @ np.swapaxes(Jc, 1, 2) + 1e-9 * np.eye(Jc.shape[1])
    dq = np.einsum("ndj,nd->nj", Jc, np.linalg.solve(gram, correction[..., None])[..., 0])
    return np.einsum("ndj,nj->nd", Jm, dq)


def compensate(base: Calibrator, train, compensator: str = "svm", sample_weight=None,
               progress=None, **options) -> ResidualCompensator:
    """Fit a residual model on top of a fitted calibrator.

    Parameters
    ----------
    base : Calibrator
        Fitted (``base.model_`` and ``base.predict`` available).
    train : Dataset
        The data ``base`` was fitted on (training split only).
    compensator : str
        Registry key of a residual method: ``'svm'``, ``'ann'`` or ``'rbf'``.
    options : dict
        Options of the compensator (e.g. ``random_state``).

    Returns
    -------
    ResidualCompensator
        Fitted; ``predict(joints)`` = ``base.predict(joints)`` + learned residual.
    """
    return fit_on(make_calibrator(compensator, **options), base, train, sample_weight, progress)


def fit_on(compensator: Calibrator, base: Calibrator, train, sample_weight=None, progress=None
           ) -> ResidualCompensator:
    """``compensator`` (an unfitted residual method) fitted on what the fitted ``base`` leaves."""
    if not isinstance(compensator, ResidualCompensator):
        raise ValueError(f"compensator: {compensator.key!r} is not a residual method")
    return compensator.fit(train, base.model_, sample_weight=sample_weight, progress=progress, base=base)


class Compensated(Calibrator):
    """A geometric method, then a residual model on what it leaves (a hybrid).

    The first of ``stages`` is the geometric stage, the second the residual one; each is
    cloned and fitted in ``fit`` (``geometric_`` and ``compensator_``).

    Parameters
    ----------
    geometric : Calibrator or None
        The geometric stage (default: ``lm`` with its defaults).
    compensator : ResidualCompensator or None
        The residual stage: ``svm`` (default), ``ann``, ``rbf`` or ``bp``.
    random_state : int or Generator
        Seeds both stages (each gets its own integer seed drawn from it, in stage order).

    ``result_.values/std`` are the geometric stage's; ``result_.extra`` holds the
    geometric stage's figures and the residual model's.
    """

    key = "compensated"
    kind = "hybrid"
    stages = {"geometric": "lm", "compensator": "svm"}

    def __init__(self, geometric=None, compensator=None, random_state=0):
        self.geometric = self.default_stage("geometric") if geometric is None else geometric
        self.compensator = self.default_stage("compensator") if compensator is None else compensator
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        geometric_stage, compensator_stage = self.stages
        seeds = rng.integers(0, 2 ** 31, size=2)
        geo = clone(getattr(self, geometric_stage), random_state=int(seeds[0]))
        geo.fit(train, model, sample_weight=weight, progress=share(progress, 0.0, 0.6, f"{self.key} ({geo.key}): "))
        self.geometric_ = geo
        comp = clone(getattr(self, compensator_stage), random_state=int(seeds[1]))
        self.compensator_ = fit_on(comp, geo, train, weight, share(progress, 0.6, 1.0, f"{self.key} ({comp.key}): "))
        self._geometric_result(geo.model_, n_iter=geo.result_.n_iter, history=geo.result_.history,
                               success=geo.result_.success, message=geo.result_.message,
                               nfev=geo.result_.nfev, cost=geo.result_.cost)
        self.result_.std = geo.result_.std.copy()
        self.result_.extra = {"geometric": geo.key, "compensator": comp.key,
                              "geometric_fit_seconds": geo.result_.fit_seconds,
                              "compensator_fit_seconds": self.compensator_.result_.fit_seconds,
                              **self.compensator_.result_.extra}

    def predict(self, joints):
        return self.compensator_.predict(joints)

    def predict_for_tool(self, joints, tool):
        return self.compensator_.predict_for_tool(joints, tool)


__all__ = ["joint_features", "Standardizer", "inner_split", "cv_folds", "Network", "train_network", "squared_loss",
           "geometric_basis", "ResidualModel", "NetworkResidual", "ResidualCompensator", "compensate", "fit_on", "Compensated", "weighted_mse",
           "lbfgs"]
