"""BP network of joint-angle errors trained through the kinematic model (the paper's BP
comparison model, its ref. [31]).

A network predicts joint-angle errors ``dq(q)`` (6 outputs, rad) from the
joint angles; the prediction is the incoming model at the corrected angles,
``model.predict(q + dq(q))``. The network is trained by back-propagating the
weighted measurement error through the model: ``d pred / d dq`` is the
model's joint Jacobian (:func:`joint_jacobian`, exact, all joints whatever the
identified mask), evaluated at ``q + dq`` on every iteration. By default a
first-order geometric term ``J(q) beta`` of the incoming model is learned
alongside (``geometric_basis``). Early stopping on
an inner validation split of the training set, as the other networks. Outside the
calibrated region the network is evaluated at the joints held within the training ranges (its
joint errors are held at the ends; :meth:`Region.clamp`). Joint errors move any tool point, so
the whole correction carries to another tool (:meth:`JointErrorNetwork.predict_for_tool`).
"""
from __future__ import annotations

import numpy as np

from calib_core.methods.constraints import Interval, Choice, Boolean, Sequence
from calib_core.models.measurement import CalibrationModel, joint_jacobian
from calib_core.methods.base import Calibrator, notify, share
from calib_core.methods.blocks import held, ranges_deg, read_array, read_field, read_ranges, register_block
from calib_core.methods.features import FirstOrderTerm, Standardizer, geometric_basis, joint_features
from calib_core.methods.inner_validation import inner_split, weighted_mse
from calib_core.methods.network import Network, train_network


@register_block("joint_error_network")
class JointErrorNetworkBlock:
    """bp's prediction: ``model(q + angle_scale * net(x)) + term(q)``, x the standardised features
    of q held within the calibrated ``ranges`` ((low, high) rad (nj,), or None)."""

    transfer = "its joint-angle corrections move with the tool"

    def __init__(self, model: CalibrationModel, features: str, scaler: Standardizer, net: Network, theta,
                 angle_scale: float, term: FirstOrderTerm, ranges, name: str = "bp joint-error network"):
        self.model, self.features, self.scaler, self.net, self.theta = model, features, scaler, net, theta
        self.angle_scale, self.term, self.ranges, self.name = angle_scale, term, ranges, name

    def to_block(self) -> dict:
        return {"type": "joint_error_network", "name": self.name, "values": self.model.values,
                "features": self.features, "mean": self.scaler.mean, "scale": self.scaler.scale,
                "sizes": self.net.sizes, "theta": self.theta, "angle_scale": self.angle_scale,
                "basis": self.term.to_block(), "ranges_deg": None if self.ranges is None else ranges_deg(self.ranges)}

    @classmethod
    def from_dict(cls, d, ctx, where):
        sizes = [int(s) for s in read_field(d, "sizes", where)]
        theta = read_array(read_field(d, "theta", where), f"{where}.theta")
        net = Network(sizes, "tanh")
        term = FirstOrderTerm.from_dict(d.get("basis"), ctx, f"{where}.basis", theta[net.n_params:])
        scaler = Standardizer(read_array(read_field(d, "mean", where), f"{where}.mean", (sizes[0],)),
                              read_array(read_field(d, "scale", where), f"{where}.scale", (sizes[0],)))
        return cls(ctx.model(read_field(d, "values", where)), read_field(d, "features", where), scaler, net, theta,
                   float(read_field(d, "angle_scale", where)), term, read_ranges(d, ctx, where),
                   d.get("name", "joint-error network"))

    def joint_errors(self, joints):
        """Joint-angle errors dq (N, nj) rad, held at the ends of the calibrated ranges."""
        X = self.scaler(joint_features(held(self.ranges, joints), self.features))
        return self.angle_scale * self.net.forward(self.theta[:self.net.n_params], X)

    def predict(self, joints):
        return self.model.predict(None, joints + self.joint_errors(joints)) + self.term(joints)

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints + self.joint_errors(joints)) + self.term(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.model

    def blocks(self):
        return [self]


class JointErrorNetwork(Calibrator):
    """dq(q) network through the kinematics: prediction = model(q + dq(q)).

    Parameters
    ----------
    hidden : tuple of int
        Units per tanh hidden layer (default (32,)).
    alpha : float
        Weight decay on all weights, in units of the scaled loss (measurement error
        divided by the incoming model's training RMS; default 1e-3).
    angle_scale : float
        Output unit of the network [rad] (default 1e-3): outputs of order 1 are
        joint errors of about 0.06 deg.
    features : str
        Input feature map (see :func:`features.joint_features`); default ``'trig'``.
    max_iter : int
        Most L-BFGS iterations (default 300).
    validation_fraction : float
        Share of the training samples held out for early stopping (default 0.2).
    refit : bool
        Retrain on the whole training set for the early-stopped iteration count (default True).
    geometric_basis : bool
        Add the incoming model's first-order geometric term ``J(q) beta`` (see
        :func:`features.geometric_basis`, weight-decayed like the weights) to the
        prediction (default True): joint-angle errors alone cannot stand for link
        length and twist errors with ~100 poses.
    random_state : int or Generator
        Initial weights and the inner split.
    """

    key = "bp"
    kind = "compensator"
    transfer = "full"
    transfer_note = ("joint-angle network and first-order geometric term: the new tool point at the "
                     "corrected joints")
    _parameter_constraints = {
        "hidden": [Sequence(Interval(int, 1, 1024), 1, 5)],
        "alpha": [Interval(float, 0, 1e6)],
        "angle_scale": [Interval(float, 0, 1, closed="right")],
        "features": [Choice(("angles", "trig", "trig2", "kernel", "kernel_trig"))],
        "max_iter": [Interval(int, 1, 20000)],
        "validation_fraction": [Interval(float, 0, 0.5, closed="left")],
        "refit": [Boolean()],
        "geometric_basis": [Boolean()],
    }

    def __init__(self, hidden=(32,), alpha: float = 1e-3, angle_scale: float = 1e-3,
                 features: str = "trig", max_iter: int = 300, validation_fraction: float = 0.2,
                 refit: bool = True, geometric_basis: bool = True, random_state=0):
        self.hidden = hidden
        self.alpha = alpha
        self.angle_scale = angle_scale
        self.features = features
        self.max_iter = max_iter
        self.validation_fraction = validation_fraction
        self.refit = refit
        self.geometric_basis = geometric_basis
        self.random_state = random_state

    def _loss(self, joints, target, weight):
        """Loss of :func:`train_network`: weighted MSE (scaled) of ``model(q + s out) / y_scale + lin``."""
        model, s, total = self.model_, self.angle_scale, weight.sum()

        def loss(out, lin=None, grad=True):
            q = joints + s * out
            shift = 0.0 if lin is None else lin
            if not grad:
                return weighted_mse(model.predict(None, q) / self.y_scale_ + shift - target, weight)
            pred, Jq = joint_jacobian(model, q)
            e = pred / self.y_scale_ + shift - target
            d_lin = 2.0 * weight[:, None] * e / total
            d_out = (s / self.y_scale_) * np.einsum("nd,ndj->nj", d_lin, Jq)
            return float(np.sum(weight * np.sum(e ** 2, axis=1)) / total), d_out, d_lin

        return loss

    def _basis(self, joints):
        if not self.geometric_basis:
            return None
        return geometric_basis(self.model_, joints) / self.y_scale_

    def _fit(self, train, model, weight, rng, progress):
        self._geometric_result(model, message="bp: joint-error network through the kinematics")
        q = train.joints
        self.y_scale_ = float(np.sqrt(weighted_mse(train.measurements - model.predict(None, q), weight))) or 1.0
        target = train.measurements / self.y_scale_
        X_raw = joint_features(q, self.features)
        self.scaler_ = Standardizer.fit(X_raw, weight)
        X = self.scaler_(X_raw)
        self.net_ = Network((X.shape[1], *self.hidden, q.shape[1]), "tanh")
        penalty = self.alpha * self.net_.weight_mask()
        basis = self._basis(q)
        m = 0 if basis is None else basis.shape[2]
        penalty = np.concatenate([penalty, self.alpha * np.ones(m)])
        theta0 = np.concatenate([self.net_.init(rng, output_gain=0.1), np.zeros(m)])
        w_fit, w_val = inner_split(weight, self.validation_fraction, rng)
        notify(progress, 0.1, "bp: training the joint-error network")
        training = share(progress, 0.1, 1.0, "bp: training the joint-error network")
        if w_val.any():
            half = 0.5 if self.refit else 1.0
            theta, report = train_network(self.net_, theta0, X, self._loss(q, target, w_fit), penalty,
                                          self.max_iter, self._loss(q, target, w_val), basis=basis,
                                          progress=share(training, 0.0, half))
            if self.refit:
                theta, _ = train_network(self.net_, theta0, X, self._loss(q, target, weight), penalty,
                                         max(report.best_iter, 1), basis=basis,
                                         progress=share(training, 0.5, 1.0, ", refit"))
        else:
            theta, report = train_network(self.net_, theta0, X, self._loss(q, target, weight), penalty,
                                          self.max_iter, basis=basis, progress=training)
        self.theta_ = theta
        self.result_.n_iter = report.n_iter
        self.result_.extra = {"best_iter": report.best_iter,
                              "val_mse_mm2": report.val_mse * self.y_scale_ ** 2,
                              "joint_error_rms_deg": float(np.degrees(np.sqrt(np.mean(
                                  self.joint_errors(q) ** 2))))}

    def joint_errors(self, joints: np.ndarray) -> np.ndarray:
        """Predicted joint-angle errors dq (N, nj) rad, held at the ends of the calibrated ranges."""
        return self.predictor().joint_errors(np.asarray(joints, dtype=float))

    def predictor(self) -> JointErrorNetworkBlock:
        """The fitted prediction: the network's joint errors through the kinematics, plus the
        first-order geometric term (with ``geometric_basis``)."""
        term = FirstOrderTerm(self.model_ if self.geometric_basis else None, self.theta_[self.net_.n_params:])
        return JointErrorNetworkBlock(self.model_, self.features, self.scaler_, self.net_, self.theta_,
                                      self.angle_scale, term, (self.region_.low, self.region_.high))
