"""The residual-compensating methods' estimator base and its prediction, and the hybrid.

A compensator keeps a geometric model and learns what it leaves,
``residual(q) = measured - base_prediction(q)``, shape (N, dim) mm, as a function
of the joint angles q (N, 6) rad; its prediction is ``base(q) + residual_hat(q)``.
The pieces it is built from live beside it: :mod:`.features` (feature maps, the standardiser,
the first-order geometric term), :mod:`.inner_validation` (the inner split of the TRAINING set
for every tuning decision; the test split never enters a fit), :mod:`.network` (the network,
its L-BFGS and training loop) and :mod:`.residual_models` (the residual model interface and the
averaged network). Here:

* :class:`ResidualCompensator` — the estimator base of ``svm``, ``ann`` and ``rbf``: the
  incoming model (or a given fitted calibrator) plus a learned residual;
* :class:`ResidualPrediction` — its fitted prediction and saved form (``residual_network``;
  ``rbf``'s ``rbf_network`` in :mod:`.rbf`);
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

import numpy as np

from calib_core.models.measurement import CalibrationModel, joint_jacobian
from calib_core.methods.base import Calibrator, clone, notify, share
from calib_core.methods.blocks import (KinematicBlock, held, load_block, ranges_deg, read_field, read_ranges,
    register_block)
from calib_core.methods.features import FirstOrderTerm, geometric_basis
from calib_core.methods.inner_validation import weighted_mse
from calib_core.methods.registry import make_calibrator
from calib_core.methods.residual_models import NetworkResidual, ResidualModel


class ResidualPrediction:
    """A residual compensator's prediction: ``base(q) + network(q held) + term(q)``, (N, dim) mm.

    Parameters
    ----------
    base : block
        The compensated prediction: the geometry (:class:`KinematicBlock`) or a fitted
        method's predictor.
    residual : ResidualModel
        Fitted; ``network(joints)`` (N, dim) mm is evaluated at the joints held within ``ranges``
        (its correction is held at their ends; the geometric term is not).
    term : FirstOrderTerm
        The first-order geometric term (coefficients ``residual.basis_coef()``).
    ranges : (low, high) of ndarray (nj,), rad, or None
        The calibrated region's ranges (None: an older file, no holding).
    name : str

    Subclasses set ``residual_class`` (what reads the residual's fields), ``default_name``,
    ``transfer`` and ``carry_whole`` (see :meth:`predict_for_tool`).
    """

    residual_class: type
    default_name: str
    carry_whole = False

    def __init__(self, base, residual: ResidualModel, term: FirstOrderTerm, ranges, name: str):
        self.base, self.residual, self.term, self.ranges, self.name = base, residual, term, ranges, name

    def to_block(self) -> dict:
        return {"type": self.type_name, "name": self.name, "base": self.base.to_block(),
                **self.residual.saved_fields(), "basis": self.term.to_block(),
                "ranges_deg": None if self.ranges is None else ranges_deg(self.ranges)}

    @classmethod
    def from_dict(cls, d, ctx, where):
        residual = cls.residual_class.from_dict(d, ctx, where)
        term = FirstOrderTerm.from_dict(d.get("basis"), ctx, f"{where}.basis", residual.basis_coef())
        return cls(load_block(read_field(d, "base", where), ctx, f"{where}.base"), residual, term,
                   read_ranges(d, ctx, where), d.get("name", cls.default_name))

    def network(self, joints):
        """The learned correction (N, dim) mm at the joints held within the ranges."""
        return self.residual.network(held(self.ranges, joints))

    def predict(self, joints):
        return self.base.predict(joints) + self.network(joints) + self.term(joints)

    def predict_for_tool(self, joints, tool):
        """The base for ``tool`` plus the correction carried to ``tool``: the first-order term
        of the geometry with ``tool`` and the network's correction as the minimum-norm
        joint-angle change dq that makes it at the calibrated tool point, moved to ``tool``
        (:func:`transfer_correction`); with ``carry_whole`` the network's and the first-order
        term's correction together as that joint change. With one target either is :meth:`predict`
        at the calibrated tool point (the joint change gives back the correction); with several
        targets or a pose the joint change is the least-squares one of all their corrections
        (:func:`transfer_correction`), so at a calibrated target it gives back that target's
        correction only as far as one joint change explains them all."""
        geometry = self.base.geometry()
        moved = geometry.with_tool(tool)
        if self.carry_whole:
            return self.base.predict_for_tool(joints, tool) + transfer_correction(
                geometry, moved, joints, self.network(joints) + self.term(joints))
        return (self.base.predict_for_tool(joints, tool) + self.term(joints, tool)
                + transfer_correction(geometry, moved, joints, self.network(joints)))

    def geometry(self) -> CalibrationModel:
        return self.base.geometry()

    def blocks(self):
        return [self] + self.base.blocks()


@register_block("residual_network")
class ResidualNetworkBlock(ResidualPrediction):
    """``base(q) + y_scale * mean_k net_k(x) + basis(q) @ mean_k beta_k``, x standardised features."""

    residual_class = NetworkResidual
    default_name = "residual network"
    transfer = ("its correction at the calibrated tool point is carried as the smallest joint-angle "
                "change that makes it")


class ResidualCompensator(Calibrator):
    """Base of the residual models: base prediction plus a learned residual.

    Subclasses define ``_residual_model() -> ResidualModel``, ``block_class`` (the
    :class:`ResidualPrediction` of their residual model; default :class:`ResidualNetworkBlock`)
    and the option ``geometric_basis`` (bool): add the first-order geometric term ``J(q) beta``
    of the base model (:func:`geometric_basis`) to the learned residual.
    ``fit(train, model)`` compensates ``model`` (the incoming "before" model,
    unchanged); ``fit(train, model, base=calibrator)`` compensates a fitted
    calibrator instead, whose ``result_.values/std`` are then reported.
    """

    kind = "compensator"
    transfer = "partial"
    transfer_note = ("geometry and its first-order term; the network's correction at the calibrated "
                     "tool point is carried as the smallest joint-angle change that makes it")
    block_class = ResidualNetworkBlock

    def fit(self, train, model, sample_weight=None, progress=None, base=None):
        self.base_ = model if base is None else base
        return super().fit(train, model, sample_weight=sample_weight, progress=progress)

    def _residual_model(self) -> ResidualModel:
        raise NotImplementedError

    def _basis(self, joints):
        return geometric_basis(self.geometric_model_, joints) if self.geometric_basis else None

    def _base_block(self):
        """The compensated prediction: the incoming model's geometry or the fitted base's predictor."""
        base = self.base_
        return KinematicBlock(base) if isinstance(base, CalibrationModel) else base.predictor()

    def _fit(self, train, model, weight, rng, progress):
        base = self.base_
        self.geometric_model_ = base if isinstance(base, CalibrationModel) else base.model_
        self._geometric_result(self.geometric_model_,
                               message=f"{self.key}: residual model on the geometric model")
        if not isinstance(base, CalibrationModel):
            self.result_.std = base.result_.std.copy()
        residual = train.measurements - self._base_block().predict(train.joints)
        notify(progress, 0.1, f"{self.key}: training the residual model")
        self.residual_model_ = self._residual_model().fit(
            train.joints, residual, weight, rng, self._basis(train.joints),
            share(progress, 0.1, 1.0, f"{self.key}: training the residual model, "))
        fitted = residual - self.residual_model_.predict(train.joints, self._basis(train.joints))
        self.result_.extra = {"base_train_rmse": float(np.sqrt(weighted_mse(residual, weight))),
                              "compensated_train_rmse": float(np.sqrt(weighted_mse(fitted, weight)))}
        if hasattr(self.residual_model_, "summary"):
            self.result_.extra.update(self.residual_model_.summary())

    def predictor(self) -> ResidualPrediction:
        """The fitted prediction (``block_class``): the base's, the residual network held within
        the calibrated ranges and the first-order geometric term (with ``geometric_basis``)."""
        beta = self.residual_model_.basis_coef() if self.geometric_basis else None
        term = FirstOrderTerm(None if beta is None else self.geometric_model_, beta)
        return self.block_class(self._base_block(), self.residual_model_, term, (self.region_.low, self.region_.high),
                                f"{self.key} {self.block_class.default_name}")


def transfer_correction(calibrated: CalibrationModel, moved: CalibrationModel, joints, correction):
    """A measurement correction (N, dim) at ``calibrated``'s tool point(s) carried to ``moved``'s.

    The joint-angle change ``dq = J_q^T (J_q J_q^T + 1e-9 I)^-1 correction`` (J_q the calibrated
    model's joint Jacobian, (N, dim, nj)): the smallest dq with ``J_q dq = correction`` when a
    reading has fewer values than the arm has joints (one target), and (the same formula, equal to
    ``(J_q^T J_q + 1e-9 I)^-1 J_q^T correction``) the least-squares one when it has more (several
    targets, a pose: the joint change that best makes all their corrections); applied through
    ``moved``'s joint Jacobian: (N, dim of moved) mm.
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

    def predictor(self):
        """The fitted prediction: the residual stage's (it holds the geometric stage's as its base)."""
        return self.compensator_.predictor()


__all__ = ["ResidualPrediction", "ResidualNetworkBlock", "ResidualCompensator", "transfer_correction", "compensate",
           "fit_on", "Compensated"]
