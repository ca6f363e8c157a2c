"""The networks' numerics: back-propagation, the numpy L-BFGS and early stopping."""
import numpy as np
import pytest

from calib_core.methods.network import Network, lbfgs, squared_loss, train_network


@pytest.mark.parametrize("activation", ["sigmoid", "tanh"])
def test_backward_matches_central_differences(activation):
    rng = np.random.default_rng(3)
    net = Network((4, 5, 3, 2), activation)
    theta = rng.normal(0, 0.7, net.n_params)
    X, target = rng.normal(size=(7, 4)), rng.normal(size=(7, 2))

    def loss(th):
        return 0.5 * np.sum((net.forward(th, X) - target) ** 2)

    out, cache = net.forward(theta, X, keep=True)
    grad = net.backward(theta, cache, out - target)
    h = 1e-6
    numeric = np.array([(loss(theta + h * e) - loss(theta - h * e)) / (2 * h) for e in np.eye(net.n_params)])
    np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-8)


def _quadratic(rng, n_par):
    M = rng.normal(size=(n_par, n_par))
    A, c = M @ M.T / n_par + 0.1 * np.eye(n_par), rng.normal(size=n_par)
    return A, c, lambda x: (0.5 * x @ A @ x - c @ x, A @ x - c)


def test_lbfgs_reaches_the_minimum_of_a_convex_quadratic():
    A, c, fun = _quadratic(np.random.default_rng(1), 20)
    x, n_iter = lbfgs(fun, np.zeros(20), 200)
    np.testing.assert_allclose(x, np.linalg.solve(A, c), atol=1e-6)
    assert np.abs(fun(x)[1]).max() < 1e-6 and n_iter <= 200


def _network_problem():
    rng = np.random.default_rng(2)
    net = Network((3, 8, 1), "sigmoid")
    X = rng.normal(size=(40, 3))
    Y = np.sin(2 * X[:, :1]) + 0.3 * rng.normal(size=(40, 1))
    w_val = np.zeros(40)
    w_val[:10] = 1.0
    return net, X, Y, 1.0 - w_val, w_val, net.init(rng), np.zeros(net.n_params)


def test_early_stopping_returns_the_best_validation_checkpoint():
    net, X, Y, w_fit, w_val, theta0, penalty = _network_problem()
    theta, report = train_network(net, theta0, X, squared_loss(Y, w_fit), penalty, 200, squared_loss(Y, w_val))
    last, _ = train_network(net, theta0, X, squared_loss(Y, w_fit), penalty, 200)
    def val_mse(th):
        return np.sum(w_val * np.sum((net.forward(th, X) - Y) ** 2, axis=1)) / w_val.sum()
    assert report.n_iter == 200 and 0 < report.best_iter < 200
    assert report.val_mse == pytest.approx(val_mse(theta), rel=1e-12)
    assert val_mse(theta) < val_mse(last)
    # the checkpoint is the last iterate of a run stopped at its iteration
    at_best, _ = train_network(net, theta0, X, squared_loss(Y, w_fit), penalty, report.best_iter)
    np.testing.assert_allclose(theta, at_best, rtol=0, atol=1e-12)
