"""A small fully connected network with analytic back-propagation, trained full-batch by a
numpy L-BFGS with the best validation checkpoint kept (the residual methods' and ``bp``'s)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.methods.base import check_stop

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
