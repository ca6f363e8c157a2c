"""The calibrated model file: everything needed to predict, as portable versioned JSON.

A model file (``format: "armcal-model"``, ``version: 1``; no pickle) holds

* ``robot``: the nominal robot model file (mm, deg; :func:`robots.parse_robot` reads it);
* ``parameters``: the full parameter vector's ``names``, ``units`` ('mm' or 'rad'), ``groups``,
  ``nominal`` and ``identified`` flags, and ``base2tracker_fixed`` (3x3, the fixed part of a
  tracker rotation; identity for cable data);
* ``geometry``: the calibrated geometric model, ``values`` in the order of ``parameters.names``
  (mm, rad; kinematics then setup: tool, anchor and cable offset, or the tracker frame);
* ``setup``: the same setup in readable form (mm; ``base2tracker`` as a 4x4 matrix);
* ``predictor``: a tree of typed blocks that gives the method's prediction of the measurement;
  ``non_geometric``: one line per block that is not plain geometry (type, name, what it corrects);
* ``metrics``: ``after`` (the whole predictor) and ``geometric`` (``geometry`` alone) on the
  training and test splits (mm), so an export can say what leaving out a block costs.

Fields added within version 1 (a file without them still loads; its exports and validations
fall back to ``geometry`` and the nominal parameters):

* ``region``: the calibrated region, ``unit`` 'rad', ``joint_min`` and ``joint_max`` (nj,) and
  ``training_joints`` (N, nj): where the model was fitted (validation warns on repeated poses);
* ``baseline``: ``values`` (n_full,) of the nominal robot with the set-up fitted on the training
  rows (the run's "before" model), the reference a validation shows beside the model;
* ``export_geometry``: what a URDF or DH table holds (:mod:`export_geometry`): ``source``
  'method' (the geometry above; a geometric method), 'fitted' or 'lm', ``values`` (n_full,),
  ``candidates`` (each one's metrics, set-up registered on the training rows) and ``dense``.

Blocks (``{"type": ..., "name": ...}``; arrays as nested lists, internal units mm and rad):

``kinematic``
    ``values`` (n_full,): a geometric model; the prediction is the measurement model's.
``residual_network``
    ``base`` block plus ``y_scale * mean_k net_k(features(q))`` plus ``basis(q) @ beta`` (the
    geometric term ``J(q) scale`` of ``basis.values`` in the ``basis.mask`` parameters).
``rbf_network``
    ``base`` block plus Gaussian units on standardised features, linear ``coef`` (+ basis).
``joint_error_network``
    ``kinematic`` ``values`` at the corrected joints ``q + angle_scale * net(features(q))``,
    plus the geometric basis term.
``weighted_median``
    per measurement coordinate, the median of the ``members``' predictions weighted by ``votes``.
``joint_errors``
    ``kinematic`` ``values`` at the corrected joints ``q + dq(q)``, ``dq_j = sum_k value_k f_k(q)``
    over ``terms``: named physical parameters ``{name, joint, function, unit, value, std}``
    (``phys``: gravity compliance of joints 2-3 and joint-angle harmonics; ``function`` such as
    ``cos(q2)``, ``sin(2q4)`` or ``cos((q2+q3))``, ``unit`` 'deg' or 'rad', ``joint`` from 1).
``shifted_joints``
    the ``network`` block evaluated at ``q + dq(q)``, dq from the ``joint_errors`` block.
``robot_model``
    the ``block`` on another parameterisation of the same arm: its own ``robot`` and ``parameters``
    (as the file's), the same measurement and set-up (an ``em`` member on the MDH file).
``stack``
    ``sum_m weight_m member_m(q)`` over ``members`` (``{name, weight, block}``; ``em``'s
    cross-validated stacking or selection).

The network blocks and ``joint_errors`` carry ``ranges_deg`` ([[low, high], ...] per joint, deg):
the calibrated region of the method. Outside it a network is evaluated at the joints held within
the ranges (its correction is held at their ends; the geometric term is not) and ``joint_errors``
holds its harmonics there; a block without ``ranges_deg`` (older files) does neither.

Another method adds its own block with :func:`register_block` (a class with ``from_dict`` and
``predict``) and gives its fitted calibrator a ``model_block(encode)`` method returning the
block's dictionary (``encode(other)`` encodes a nested calibrator or model); nothing else here
changes. A block type a reader does not know is an error naming it, never a silent fallback.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from . import export_geometry as _export_geometry
from . import metrics as _metrics
from .algorithms.base import Calibrator
from .algorithms.bp import JointErrorNetwork
from .algorithms.compensator import (Compensated, Network, NetworkResidual, ResidualCompensator,
                                     joint_features, transfer_correction)
from .algorithms.em import weighted_median
from .algorithms.lm import LevenbergMarquardt
from .algorithms.physical import JointErrorTerm, joint_error_basis
from .algorithms.rbf import RBFResidual
from .jsonable import jsonable
from .kinematics import forward, forward_frames
from .measurement import CalibrationModel, build_model, tracker_rotation
from .parameters import to_display
from .region import Region
from .robots import RobotModelError, parse_robot

FORMAT = "armcal-model"
VERSION = 1


class ModelFileError(ValueError):
    """A model file that cannot be read or a fitted method that cannot be written; names the field."""


# ---------------------------------------------------------------------------------------------
# blocks

BLOCKS: dict[str, type] = {}


def register_block(type_name: str):
    """Class decorator: ``BLOCKS[type_name] = cls``; ``cls.from_dict(d, ctx)`` and ``cls.predict(q)``."""
    def add(cls):
        BLOCKS[type_name] = cls
        cls.type_name = type_name
        return cls
    return add


@dataclass
class Context:
    """What every block shares: the model layout (robot, measurement, parameters, tracker R0)."""

    template: CalibrationModel

    def model(self, values) -> CalibrationModel:
        values = _array(values, "values", (len(self.template.values),))
        return self.template.with_values(values)


def _array(value, where: str, shape: tuple | None = None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}: expected an array of numbers") from None
    if shape is not None and a.shape != shape:
        raise ModelFileError(f"{where}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelFileError(f"{where}: must be finite numbers")
    return a


def _field(d: dict, key: str, where: str):
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing field '{key}'")
    return d[key]


def _ranges(d: dict, ctx: Context, where: str):
    """``(low, high)`` rad (nj,) from a block's optional ``ranges_deg``, or None."""
    value = d.get("ranges_deg")
    if value is None:
        return None
    ranges = np.radians(_array(value, f"{where}.ranges_deg", (ctx.template.robot.n_joints, 2)))
    if np.any(ranges[:, 0] > ranges[:, 1]):
        raise ModelFileError(f"{where}.ranges_deg: a range's low end is above its high end")
    return ranges[:, 0], ranges[:, 1]


def _held(ranges, joints) -> np.ndarray:
    """Joints (N, nj) held within the ranges (unchanged without ranges)."""
    return joints if ranges is None else np.clip(joints, *ranges)


def ranges_of(fitted) -> list:
    """A fitted calibrator's calibrated ranges as ``ranges_deg`` (JSON lists)."""
    return np.degrees(np.column_stack([fitted.region_.low, fitted.region_.high])).tolist()


def layout(robot_dict, measurement, params: dict, where: str = "") -> CalibrationModel:
    """The model layout (robot, measurement, parameter names, nominal values, identified mask,
    fixed tracker rotation) of a file's ``robot``, ``measurement`` and ``parameters`` fields."""
    at = f"{where}." if where else ""
    try:
        robot = parse_robot(_field({"robot": robot_dict} if robot_dict is not None else {}, "robot",
                                   where or "model file"))
    except RobotModelError as exc:
        raise ModelFileError(f"{at}robot: {exc}") from None
    if measurement not in ("cable", "position"):
        raise ModelFileError(f"{at}measurement: expected 'cable' or 'position', got {measurement!r}")
    start = build_model(robot, measurement, np.zeros((1, robot.n_joints)), np.zeros((1, 3 if measurement ==
                        "position" else 1)))
    names = list(_field(params, "names", f"{at}parameters"))
    if names != list(start.params.names):
        raise ModelFileError(f"{at}parameters.names: expected {list(start.params.names)} for {robot.key} "
                             f"({measurement}), got {names}")
    nominal = _array(_field(params, "nominal", f"{at}parameters"), f"{at}parameters.nominal", (len(names),))
    mask = np.asarray(_field(params, "identified", f"{at}parameters"), dtype=bool)
    if mask.shape != (len(names),):
        raise ModelFileError(f"{at}parameters.identified: expected {len(names)} flags")
    R0 = _array(_field(params, "base2tracker_fixed", f"{at}parameters"), f"{at}parameters.base2tracker_fixed",
                (3, 3))
    return replace(start, params=replace(start.params, nominal=nominal), values=nominal.copy(), mask=mask,
                   base2tracker=R0)


def load_block(d: dict, ctx: Context, where: str = "predictor"):
    kind = _field(d, "type", where)
    if kind not in BLOCKS:
        raise ModelFileError(f"{where}.type: unknown block type {kind!r}; this reader knows "
                             f"{', '.join(sorted(BLOCKS))} (a newer ArmCal wrote it?)")
    return BLOCKS[kind].from_dict(d, ctx, where)


@register_block("kinematic")
class KinematicBlock:
    """A geometric model: the measurement model at the stored parameter values."""

    def __init__(self, model: CalibrationModel, name: str = "geometry"):
        self.model, self.name = model, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        return cls(ctx.model(_field(d, "values", where)), d.get("name", "geometry"))

    transfer = "moves with the tool"

    def predict(self, joints):
        return self.model.predict(None, joints)

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints)

    def geometry(self) -> CalibrationModel:
        return self.model

    def joint_errors(self, joints):
        """Plain geometry corrects no joint: zeros (N, nj)."""
        return np.zeros_like(joints)

    def blocks(self):
        return []


class _Basis:
    """The first-order geometric term ``J(q) scale @ beta`` of a model (see compensator.geometric_basis)."""

    def __init__(self, model: CalibrationModel | None, beta: np.ndarray | None):
        self.model, self.beta = model, beta

    @classmethod
    def from_dict(cls, d, ctx, where, beta):
        if d is None:
            return cls(None, None)
        mask = np.asarray(_field(d, "mask", where), dtype=bool)
        if mask.shape != ctx.template.values.shape:
            raise ModelFileError(f"{where}.mask: expected {len(ctx.template.values)} flags")
        model = ctx.model(_field(d, "values", where)).with_mask(mask)
        beta = _array(beta, f"{where} coefficients", (int(mask.sum()),))
        return cls(model, beta)

    @staticmethod
    def to_dict(model: CalibrationModel | None):
        return None if model is None else {"values": model.values, "mask": model.mask}

    def __call__(self, joints, tool=None):
        """The term at the model's tool point, or (``tool`` (3,) mm) at another one."""
        if self.model is None:
            return 0.0
        model = self.model if tool is None else self.model.with_tool(tool)
        J = model.jacobian(None, joints)[1] * model.scale
        return J @ self.beta


@register_block("residual_network")
class ResidualNetworkBlock:
    """``base(q) + y_scale * mean_k net_k(x) + basis(q) @ mean_k beta_k``, x standardised features."""

    def __init__(self, base, features, mean, scale, sizes, activation, thetas, y_scale, basis, name, ranges=None):
        self.base, self.features, self.mean, self.scale, self.ranges = base, features, mean, scale, ranges
        self.net = Network(sizes, activation)
        self.thetas, self.y_scale, self.name = thetas, y_scale, name
        k = self.net.n_params
        if thetas.shape[1] < k:
            raise ModelFileError(f"{name}: networks have {thetas.shape[1]} weights, the layers need {k}")
        self.basis = basis

    @classmethod
    def from_dict(cls, d, ctx, where):
        sizes = [int(s) for s in _field(d, "sizes", where)]
        thetas = _array(_field(d, "networks", where), f"{where}.networks")
        if thetas.ndim != 2:
            raise ModelFileError(f"{where}.networks: expected a list of weight vectors")
        k = Network(sizes, d.get("activation", "tanh")).n_params
        basis = _Basis.from_dict(d.get("basis"), ctx, f"{where}.basis", thetas[:, k:].mean(axis=0))
        n_in = sizes[0]
        return cls(load_block(_field(d, "base", where), ctx, f"{where}.base"), _field(d, "features", where),
                   _array(_field(d, "mean", where), f"{where}.mean", (n_in,)),
                   _array(_field(d, "scale", where), f"{where}.scale", (n_in,)), sizes,
                   _field(d, "activation", where), thetas, float(_field(d, "y_scale", where)), basis,
                   d.get("name", "residual network"), _ranges(d, ctx, where))

    transfer = ("its correction at the calibrated tool point is carried as the smallest joint-angle "
                "change that makes it")

    def _network(self, joints):
        X = (joint_features(_held(self.ranges, joints), self.features) - self.mean) / self.scale
        k = self.net.n_params
        return self.y_scale * np.mean([self.net.forward(t[:k], X) for t in self.thetas], axis=0)

    def predict(self, joints):
        return self.base.predict(joints) + self._network(joints) + self.basis(joints)

    def predict_for_tool(self, joints, tool):
        geometry = self.base.geometry()
        return (self.base.predict_for_tool(joints, tool) + self.basis(joints, tool)
                + transfer_correction(geometry, geometry.with_tool(tool), joints, self._network(joints)))

    def geometry(self) -> CalibrationModel:
        return self.base.geometry()

    def blocks(self):
        return [self] + self.base.blocks()


@register_block("rbf_network")
class RBFNetworkBlock:
    """``base(q) + A(q) @ coef``: Gaussian units and a bias per output, then the basis term."""

    def __init__(self, base, features, mean, scale, centres, width, coef, basis_model, name, dim, ranges=None):
        self.base, self.features, self.mean, self.scale, self.dim = base, features, mean, scale, dim
        self.ranges = ranges
        self.centres, self.width, self.coef = centres, width, coef
        self.basis_model, self.name = basis_model, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        centres = _array(_field(d, "centres", where), f"{where}.centres")
        if centres.ndim != 2:
            raise ModelFileError(f"{where}.centres: expected a list of points")
        basis = d.get("basis")
        basis_model = None
        if basis is not None:
            mask = np.asarray(_field(basis, "mask", f"{where}.basis"), dtype=bool)
            basis_model = ctx.model(_field(basis, "values", f"{where}.basis")).with_mask(mask)
        n_in = centres.shape[1]
        return cls(load_block(_field(d, "base", where), ctx, f"{where}.base"), _field(d, "features", where),
                   _array(_field(d, "mean", where), f"{where}.mean", (n_in,)),
                   _array(_field(d, "scale", where), f"{where}.scale", (n_in,)), centres,
                   float(_field(d, "width", where)), _array(_field(d, "coef", where), f"{where}.coef"),
                   basis_model, d.get("name", "RBF network"), ctx.template.dim, _ranges(d, ctx, where))

    transfer = ("its whole correction at the calibrated tool point (network and first-order term) is "
                "carried as the smallest joint-angle change that makes it")

    def _basis(self, joints, tool=None):
        if self.basis_model is None:
            return 0.0
        model = self.basis_model if tool is None else self.basis_model.with_tool(tool)
        c = len(self.centres) + 1
        return (model.jacobian(None, joints)[1] * model.scale) @ self.coef[self.dim * c:]

    def _network(self, joints):
        X = (joint_features(_held(self.ranges, joints), self.features) - self.mean) / self.scale
        d2 = ((X[:, None, :] - self.centres[None]) ** 2).sum(-1)
        phi = np.column_stack([np.exp(-0.5 * d2 / self.width ** 2), np.ones(len(X))])
        dim, c = self.dim, phi.shape[1]
        return np.stack([phi @ self.coef[d * c:(d + 1) * c] for d in range(dim)], axis=1)

    def predict(self, joints):
        return self.base.predict(joints) + self._network(joints) + self._basis(joints)

    def predict_for_tool(self, joints, tool):
        geometry = self.base.geometry()
        return (self.base.predict_for_tool(joints, tool)
                + transfer_correction(geometry, geometry.with_tool(tool), joints,
                                      self._network(joints) + self._basis(joints)))

    def geometry(self) -> CalibrationModel:
        return self.base.geometry()

    def blocks(self):
        return [self] + self.base.blocks()


@register_block("joint_error_network")
class JointErrorNetworkBlock:
    """``model(q + angle_scale * net(x)) + basis(q) @ beta``, x standardised features of q."""

    def __init__(self, model, features, mean, scale, sizes, theta, angle_scale, basis, name, ranges=None):
        self.model, self.features, self.mean, self.scale, self.ranges = model, features, mean, scale, ranges
        self.net = Network(sizes, "tanh")
        self.theta, self.angle_scale, self.basis, self.name = theta, angle_scale, basis, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        sizes = [int(s) for s in _field(d, "sizes", where)]
        theta = _array(_field(d, "theta", where), f"{where}.theta")
        k = Network(sizes, "tanh").n_params
        basis = _Basis.from_dict(d.get("basis"), ctx, f"{where}.basis", theta[k:])
        return cls(ctx.model(_field(d, "values", where)), _field(d, "features", where),
                   _array(_field(d, "mean", where), f"{where}.mean", (sizes[0],)),
                   _array(_field(d, "scale", where), f"{where}.scale", (sizes[0],)), sizes, theta,
                   float(_field(d, "angle_scale", where)), basis, d.get("name", "joint-error network"),
                   _ranges(d, ctx, where))

    def joint_errors(self, joints):
        X = (joint_features(_held(self.ranges, joints), self.features) - self.mean) / self.scale
        return self.angle_scale * self.net.forward(self.theta[:self.net.n_params], X)

    transfer = "its joint-angle corrections move with the tool"

    def predict(self, joints):
        return self.model.predict(None, joints + self.joint_errors(joints)) + self.basis(joints)

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints + self.joint_errors(joints)) + self.basis(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.model

    def blocks(self):
        return [self]


@register_block("weighted_median")
class WeightedMedianBlock:
    """Per coordinate, the median of the members' predictions weighted by their votes."""

    def __init__(self, members, votes, name):
        self.members, self.votes, self.name = members, votes, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        members = [load_block(m, ctx, f"{where}.members[{i}]")
                   for i, m in enumerate(_field(d, "members", where))]
        votes = _array(_field(d, "votes", where), f"{where}.votes", (len(members),))
        if not members or votes.sum() <= 0 or np.any(votes < 0):
            raise ModelFileError(f"{where}.votes: expected non-negative votes with a positive sum")
        return cls(members, votes, d.get("name", "weighted median"))

    transfer = "each member by its own rule"

    def predict(self, joints):
        return weighted_median(np.stack([m.predict(joints) for m in self.members]), self.votes)

    def predict_for_tool(self, joints, tool):
        return weighted_median(np.stack([m.predict_for_tool(joints, tool) for m in self.members]), self.votes)

    def blocks(self):
        return [self] + [b for m in self.members for b in m.blocks()]


_FUNCTION = re.compile(r"^(cos|sin)\((\d*)(q\d+|\(q\d+(?:\+q\d+)+\))\)$")
_ANGLE_UNITS = {"deg": np.pi / 180.0, "rad": 1.0}


def _joint_error_term(d: dict, n_joints: int, where: str) -> tuple[JointErrorTerm, float]:
    """A term and its coefficient (rad) from ``{name, joint, function, unit, value}``."""
    name, joint = _field(d, "name", where), _field(d, "joint", where)
    function, unit = _field(d, "function", where), _field(d, "unit", where)
    if not isinstance(joint, int) or isinstance(joint, bool) or not 1 <= joint <= n_joints:
        raise ModelFileError(f"{where}.joint: expected a joint number 1-{n_joints}, got {joint!r}")
    match = _FUNCTION.match(function) if isinstance(function, str) else None
    if match is None:
        raise ModelFileError(f"{where}.function: expected cos or sin of [order] q<j> or of (q<j>+q<k>...), "
                             f"e.g. 'cos(q2)', 'sin(2q4)', 'cos((q2+q3))'; got {function!r}")
    angle = tuple(int(j) - 1 for j in re.findall(r"q(\d+)", match.group(3)))
    order = int(match.group(2) or 1)
    if not all(0 <= j < n_joints for j in angle) or order < 1:
        raise ModelFileError(f"{where}.function: {function!r} names a joint beyond {n_joints} or order 0")
    if unit not in _ANGLE_UNITS:
        raise ModelFileError(f"{where}.unit: expected 'deg' or 'rad', got {unit!r}")
    value = float(_array(_field(d, "value", where), f"{where}.value", ()))
    return JointErrorTerm(str(name), joint - 1, angle, order, match.group(1)), value * _ANGLE_UNITS[unit]


@register_block("joint_errors")
class JointErrorBlock:
    """``model(q + dq(q))``: named physical joint-angle terms added to the commanded joints."""

    def __init__(self, model, terms, coef, name, ranges=None):
        self.model, self.terms, self.coef, self.name, self.ranges = model, terms, coef, name, ranges

    @classmethod
    def from_dict(cls, d, ctx, where):
        items = _field(d, "terms", where)
        if not isinstance(items, list):
            raise ModelFileError(f"{where}.terms: expected a list of terms")
        n_joints = ctx.template.robot.n_joints
        parsed = [_joint_error_term(t, n_joints, f"{where}.terms[{i}]") for i, t in enumerate(items)]
        return cls(ctx.model(_field(d, "values", where)), [t for t, _ in parsed],
                   np.array([c for _, c in parsed]), d.get("name", "joint errors"), _ranges(d, ctx, where))

    @property
    def description(self) -> str:
        def listed(values):
            return ", ".join(str(v) for v in sorted(set(values)))
        compliance = [t for t in self.terms if t.name.startswith("compliance")]
        harmonics = [t for t in self.terms if t.name.startswith("harmonic")]
        kinds = ([f"joint compliance under gravity (joints {listed(t.joint + 1 for t in compliance)})"]
                 if compliance else []) + \
                ([f"joint-angle harmonics (orders {listed(t.order for t in harmonics)} of joints "
                  f"{listed(t.joint + 1 for t in harmonics)})"] if harmonics else [])
        what = " and ".join(kinds) or "joint-angle terms"
        return (f"{what}: {len(self.terms)} named terms dq_j(q), deg, added to the commanded joint "
                f"angles before the kinematics")

    def joint_errors(self, joints):
        """dq (N, nj) rad at commanded joints (N, nj) rad (harmonics held at the range ends)."""
        return joint_error_basis(self.terms, joints, _held(self.ranges, joints)) @ self.coef

    transfer = "its joint-angle corrections move with the tool"

    def predict(self, joints):
        return self.model.predict(None, joints + self.joint_errors(joints))

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints + self.joint_errors(joints))

    def geometry(self) -> CalibrationModel:
        return self.model

    def tool_points(self, joints, tool=None):
        """Tool points (N, 3) mm in the base frame at the corrected joints (``tool``: another one)."""
        m = self.model
        return forward(m.chain, m.values[:m.n_kin], joints + self.joint_errors(joints),
                       m.values[m.n_kin:m.n_kin + 3] if tool is None else np.asarray(tool, dtype=float))

    def blocks(self):
        return [self]


@register_block("shifted_joints")
class ShiftedJointsBlock:
    """The ``network`` block at ``q + dq(q)``, dq from the ``joint_errors`` block."""

    description = "a joint-error network acts at the joint angles the physical terms corrected"

    def __init__(self, shift, network, name):
        self.shift, self.network, self.name = shift, network, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        shift = load_block(_field(d, "joint_errors", where), ctx, f"{where}.joint_errors")
        if not hasattr(shift, "joint_errors"):
            raise ModelFileError(f"{where}.joint_errors: a {shift.type_name} block gives no joint errors")
        return cls(shift, load_block(_field(d, "network", where), ctx, f"{where}.network"),
                   d.get("name", "shifted joints"))

    transfer = "its joint-angle corrections move with the tool"

    def predict(self, joints):
        return self.network.predict(joints + self.shift.joint_errors(joints))

    def predict_for_tool(self, joints, tool):
        return self.network.predict_for_tool(joints + self.shift.joint_errors(joints), tool)

    def geometry(self) -> CalibrationModel:
        return self.network.geometry()

    def blocks(self):
        return [self] + self.network.blocks() + self.shift.blocks()


@register_block("robot_model")
class RobotModelBlock:
    """A ``block`` on another parameterisation of the same arm (its own ``robot`` and
    ``parameters``, e.g. the modified-DH file of an ensemble member), same set-up and sensor."""

    def __init__(self, block, robot_key, name):
        self.block, self.robot_key, self.name = block, robot_key, name
        self.transfer = block.transfer if hasattr(block, "transfer") else "moves with the tool"

    @classmethod
    def from_dict(cls, d, ctx, where):
        template = layout(_field(d, "robot", where), ctx.template.measurement, _field(d, "parameters", where), where)
        return cls(load_block(_field(d, "block", where), Context(template), f"{where}.block"), template.robot.key,
                   d.get("name", f"on {template.robot.key}"))

    @property
    def description(self) -> str:
        return f"a member on the robot file {self.robot_key} (another parameterisation of the same arm)"

    def predict(self, joints):
        return self.block.predict(joints)

    def predict_for_tool(self, joints, tool):
        return self.block.predict_for_tool(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.block.geometry()

    def blocks(self):
        return [self] + self.block.blocks()


@register_block("stack")
class StackBlock:
    """``sum_m weight_m member_m(q)``: the members' predictions combined with convex weights."""

    def __init__(self, members, weights, names, combine, name):
        self.members, self.weights, self.names, self.combine, self.name = members, weights, names, combine, name

    @classmethod
    def from_dict(cls, d, ctx, where):
        items = _field(d, "members", where)
        if not isinstance(items, list) or not items:
            raise ModelFileError(f"{where}.members: expected a non-empty list of members")
        members = [load_block(_field(m, "block", f"{where}.members[{i}]"), ctx, f"{where}.members[{i}].block")
                   for i, m in enumerate(items)]
        weights = _array([_field(m, "weight", f"{where}.members[{i}]") for i, m in enumerate(items)],
                         f"{where}.members[].weight")
        if np.any(weights < 0) or weights.sum() <= 0:
            raise ModelFileError(f"{where}.members[].weight: expected non-negative weights with a positive sum")
        return cls(members, weights, [str(m.get("name", i)) for i, m in enumerate(items)],
                   d.get("combine", "stack"), d.get("name", "stack"))

    @property
    def description(self) -> str:
        if self.combine == "select":
            return f"the member chosen by cross-validation ({', '.join(self.names)})"
        return (f"the prediction is a weighted sum of {len(self.members)} members "
                f"({', '.join(f'{n} {w:.2f}' for n, w in zip(self.names, self.weights))})")

    transfer = "each member by its own rule, with the same weights"

    def predict(self, joints):
        return np.tensordot(self.weights, np.stack([m.predict(joints) for m in self.members]), axes=1)

    def predict_for_tool(self, joints, tool):
        return np.tensordot(self.weights, np.stack([m.predict_for_tool(joints, tool) for m in self.members]), axes=1)

    def blocks(self):
        return [self] + [b for m in self.members for b in m.blocks()]


# ---------------------------------------------------------------------------------------------
# encoding a fitted calibrator

def _kinematic(model: CalibrationModel, name: str = "geometry") -> dict:
    return {"type": "kinematic", "name": name, "values": model.values}


def encode(fitted) -> dict:
    """The block dictionary (JSON types) of a fitted calibrator (or of a CalibrationModel).

    Raises
    ------
    ModelFileError
        For a method with no block (naming it): its prediction would not travel.
    """
    return jsonable(_encode(fitted))


def _encode(fitted) -> dict:
    if isinstance(fitted, CalibrationModel):
        return _kinematic(fitted)
    if hasattr(fitted, "model_block"):
        return fitted.model_block(encode)
    if isinstance(fitted, Compensated):
        return encode(fitted.compensator_)
    if isinstance(fitted, ResidualCompensator):
        base = encode(fitted.base_)
        res = fitted.residual_model_
        basis = _Basis.to_dict(fitted.geometric_model_) if fitted.geometric_basis else None
        if isinstance(res, NetworkResidual):
            return {"type": "residual_network", "name": f"{fitted.key} residual network", "base": base,
                    "features": res.features_, "mean": res.scaler_.mean, "scale": res.scaler_.scale,
                    "sizes": res.net_.sizes, "activation": res.net_.activation,
                    "networks": np.stack(res.thetas_), "y_scale": res.y_scale_, "basis": basis,
                    "ranges_deg": ranges_of(fitted)}
        if isinstance(res, RBFResidual):
            return {"type": "rbf_network", "name": f"{fitted.key} RBF network", "base": base,
                    "features": res.features, "mean": res.scaler_.mean, "scale": res.scaler_.scale,
                    "centres": res.centres_, "width": res.width_, "coef": res.coef_, "basis": basis,
                    "ranges_deg": ranges_of(fitted)}
    if isinstance(fitted, JointErrorNetwork):
        return {"type": "joint_error_network", "name": "bp joint-error network",
                "values": fitted.model_.values, "features": fitted.features,
                "mean": fitted.scaler_.mean, "scale": fitted.scaler_.scale, "sizes": fitted.net_.sizes,
                "theta": fitted.theta_, "angle_scale": fitted.angle_scale,
                "basis": _Basis.to_dict(fitted.model_) if fitted.geometric_basis else None,
                "ranges_deg": ranges_of(fitted)}
    if isinstance(fitted, Calibrator) and type(fitted).predict is Calibrator.predict:
        return _kinematic(fitted.model_)
    raise ModelFileError(f"{getattr(fitted, 'key', type(fitted).__name__)}: no model-file block for "
                         f"{type(fitted).__name__}; its prediction cannot be saved")


# ---------------------------------------------------------------------------------------------
# the loaded model

def _describe(block) -> str:
    what = {"residual_network": "a network of the joint angles adds a correction to each measurement",
            "rbf_network": "an RBF network of the joint angles adds a correction to each measurement",
            "joint_error_network": "a network of the joint angles corrects the joint angles before the "
                                   "kinematics, plus a first-order geometric term",
            "weighted_median": "the prediction is the weighted median of several members"}
    return what.get(block.type_name, getattr(block, "description", f"a {block.type_name} block"))


class CalibratedModel:
    """A calibrated model read from a model file: predicts measurements and tool points.

    Attributes
    ----------
    geometry : CalibrationModel
        The calibrated geometric model (robot, measurement, parameter values, identified mask).
    predictor : block
        The method's whole prediction (see the module docstring).
    document : dict
        The file's content (JSON types).
    """

    def __init__(self, document: dict):
        self.document = document
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise ModelFileError(f"format: expected {FORMAT!r} (an ArmCal model file)")
        version = document.get("version")
        if version != VERSION:
            raise ModelFileError(f"version: this reader knows version {VERSION}, the file is {version!r}")
        measurement = _field(document, "measurement", "model file")
        template = layout(document.get("robot"), measurement, _field(document, "parameters", "model file"))
        self.context = Context(template)
        geometry = _field(document, "geometry", "model file")
        self.geometry = self.context.model(_field(geometry, "values", "geometry"))
        self.predictor = load_block(_field(document, "predictor", "model file"), self.context)
        self.region = _region(document.get("region"), template.robot.n_joints)
        self.calibrated_region = None if self.region is None else Region.fit(self.region["training_joints"])
        baseline = document.get("baseline")
        self.baseline = None if baseline is None else \
            self.context.model(_field(baseline, "values", "baseline"))
        exported = document.get("export_geometry")
        if exported is None or exported.get("source") == "method":
            self.export_geometry = self.geometry
        else:
            self.export_geometry = self.context.model(_field(exported, "values", "export_geometry"))

    @classmethod
    def load(cls, path) -> "CalibratedModel":
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ModelFileError(f"{path}: {exc.strerror}") from None
        try:
            return cls(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ModelFileError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None

    @property
    def robot(self):
        return self.geometry.robot

    @property
    def measurement(self) -> str:
        return self.geometry.measurement

    @property
    def non_geometric(self) -> list[dict]:
        """The blocks that are not plain geometry: ``{"type", "name", "corrects"}``."""
        return [{"type": b.type_name, "name": b.name, "corrects": _describe(b)} for b in self.predictor.blocks()]

    @property
    def transfer(self) -> list[dict]:
        """What carries to another tool point: per non-geometric block ``{"type", "name",
        "transfer"}`` (the geometry always moves with the tool)."""
        return [{"type": b.type_name, "name": b.name, "transfer": b.transfer} for b in self.predictor.blocks()
                if b.type_name not in ("stack", "weighted_median")]

    def in_region(self, joints: np.ndarray) -> np.ndarray | None:
        """True (N,) for poses inside the calibrated region (:meth:`Region.inside`); None for a
        file written before ArmCal stored its training joints."""
        if self.calibrated_region is None:
            return None
        return self.calibrated_region.inside(_joints(joints, self.robot.n_joints))

    @property
    def is_geometric(self) -> bool:
        return isinstance(self.predictor, KinematicBlock)

    @property
    def tool(self) -> np.ndarray:
        """Calibrated tool point in the flange frame (3,), mm."""
        return self.geometry.values[self.geometry.n_kin:self.geometry.n_kin + 3].copy()

    @property
    def kinematics(self) -> np.ndarray:
        """Calibrated kinematic parameter vector (n_kin,), mm and rad."""
        return self.geometry.values[:self.geometry.n_kin].copy()

    def base2tracker(self) -> tuple[np.ndarray, np.ndarray]:
        """Tracker frame: ``y = M p + t`` with M (3, 3), t (3,) mm (position data only)."""
        rest = self.geometry.values[self.geometry.n_kin + 3:]
        return self.geometry.base2tracker @ tracker_rotation(rest[:3]), rest[3:6].copy()

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """The method's predicted measurements (N, dim) mm for joints (N, nj) rad."""
        return self.predictor.predict(_joints(joints, self.robot.n_joints))

    def predict_geometric(self, joints: np.ndarray) -> np.ndarray:
        """Measurements (N, dim) of the calibrated geometry alone."""
        return self.geometry.predict(None, _joints(joints, self.robot.n_joints))

    def tool_positions_geometric(self, joints: np.ndarray) -> np.ndarray:
        """Tool points (N, 3) mm in the robot base frame from the calibrated geometry."""
        return forward(self.geometry.chain, self.kinematics, _joints(joints, self.robot.n_joints), self.tool)

    def flange_frames(self, joints: np.ndarray) -> np.ndarray:
        """Flange poses (N, 4, 4) mm in the base frame from the calibrated geometry."""
        return forward_frames(self.geometry.chain, self.kinematics, _joints(joints, self.robot.n_joints))

    @property
    def tool_prediction(self) -> str:
        """'full' when :meth:`tool_positions` carries every block's correction, else 'geometric'.

        A 3-D tracker model maps its predicted measurement back to the base frame, so every
        block counts; a cable model's corrections act on lengths, which give no point, except
        joint-angle corrections alone (``joint_errors``), which give the point at the corrected joints.
        """
        return "full" if self.measurement == "position" or self.is_geometric or \
            hasattr(self.predictor, "tool_points") else "geometric"

    def tool_positions(self, joints: np.ndarray, tool=None) -> np.ndarray:
        """Tool points (N, 3) mm in the robot base frame, as calibrated (see :attr:`tool_prediction`).

        A predictor that corrects the joints only (``joint_errors``) gives its points directly,
        the forward kinematics at the corrected joints, for cable and tracker data alike. With
        ``tool`` (3,) mm in the flange frame: the points of that other tool from what transfers
        (:attr:`transfer`; for a cable model's length corrections: the geometry's).
        """
        q = _joints(joints, self.robot.n_joints)
        if tool is not None:
            tool = np.asarray(tool, dtype=float)
            if tool.shape != (3,) or not np.all(np.isfinite(tool)):
                raise ValueError(f"tool: expected three finite numbers (mm, flange frame), got {tool!r}")
            if hasattr(self.predictor, "tool_points"):
                return self.predictor.tool_points(q, tool)
            if self.measurement == "cable":
                return forward(self.geometry.chain, self.kinematics, q, tool)
            M, t = self.base2tracker()
            return (self.predictor.predict_for_tool(q, tool) - t) @ M
        if self.is_geometric or self.tool_prediction == "geometric":
            return self.tool_positions_geometric(q)
        if hasattr(self.predictor, "tool_points"):
            return self.predictor.tool_points(q)
        M, t = self.base2tracker()
        return (self.predict(q) - t) @ M

    @property
    def metrics(self) -> dict:
        return self.document.get("metrics", {})

    def nominal_model(self) -> CalibrationModel:
        """The nominal robot: the stored ``baseline`` (nominal kinematics, set-up fitted on the
        training rows), or for an older file the nominal parameters with the calibrated set-up."""
        if self.baseline is not None:
            return self.baseline
        k = self.geometry.n_kin
        values = self.geometry.values.copy()
        values[:k] = self.geometry.params.nominal[:k]
        values[k:k + 3] = self.geometry.params.nominal[k:k + 3]
        return self.geometry.with_values(values)


def _region(d, n_joints: int) -> dict | None:
    """The ``region`` field checked: joint_min, joint_max (nj,) and training_joints (N, nj), rad."""
    if d is None:
        return None
    if d.get("unit", "rad") != "rad":
        raise ModelFileError(f"region.unit: expected 'rad', got {d.get('unit')!r}")
    out = {k: _array(_field(d, k, "region"), f"region.{k}", (n_joints,)) for k in ("joint_min", "joint_max")}
    joints = _array(_field(d, "training_joints", "region"), "region.training_joints")
    if joints.ndim != 2 or joints.shape[1] != n_joints:
        raise ModelFileError(f"region.training_joints: expected rows of {n_joints} joint angles")
    return {**out, "training_joints": joints}


def _joints(joints, n_joints: int) -> np.ndarray:
    q = np.asarray(joints, dtype=float)
    if q.ndim != 2 or q.shape[1] != n_joints:
        raise ValueError(f"joints: expected shape (N, {n_joints}), got {q.shape}")
    return q


# ---------------------------------------------------------------------------------------------
# writing

def _setup(model: CalibrationModel) -> dict:
    v, k = model.values, model.n_kin
    out = {"tool": v[k:k + 3]}
    if model.measurement == "cable":
        out.update(anchor=v[k + 3:k + 6], cable_offset=float(v[k + 6]))
    else:
        T = np.eye(4)
        T[:3, :3] = model.base2tracker @ tracker_rotation(v[k + 3:k + 6])
        T[:3, 3] = v[k + 6:k + 9]
        out["base2tracker"] = T
    return out


def _document(geometry: CalibrationModel, predictor: dict, *, algorithm: str, kind: str, options: dict,
              metrics: dict, training: dict, extra: dict | None = None) -> dict:
    p = geometry.params
    doc = jsonable({
        "format": FORMAT, "version": VERSION,
        "algorithm": algorithm, "kind": kind, "options": options,
        **geometry.layout(), "measurement": geometry.measurement,
        "geometry": {"values": geometry.values,
                     "display": [{"name": n, "unit": to_display(0, u)[1], "value": float(to_display(v, u)[0])}
                                 for n, u, v in zip(p.names, p.units, geometry.values)]},
        "setup": _setup(geometry),
        "predictor": predictor,
        "metrics": metrics,
        "training": training,
        **(extra or {}),
    })
    loaded = CalibratedModel(doc)      # the file must read back
    doc["non_geometric"] = loaded.non_geometric
    doc["tool_prediction"] = loaded.tool_prediction
    return doc


def geometric_document(geometry: CalibrationModel, algorithm: str = "manual") -> dict:
    """The model file of a plain geometric model (e.g. the nominal robot, or values from elsewhere)."""
    return _document(geometry, _kinematic(geometry), algorithm=algorithm, kind="geometric", options={},
                     metrics={}, training={})


def model_document(run) -> dict:
    """The model file of a finished :class:`calibrate.CalibrationRun` (JSON types).

    Raises ModelFileError when the method's prediction has no block (see :func:`encode`), or
    when the file read back does not reproduce the fitted method to 1e-6 mm.
    """
    cal, prepared = run.calibrator, run.prepared
    geometry = prepared.model.with_values(cal.result_.values)
    geometric = {split: _metrics.summarize(_metrics.point_errors(data.measurements,
                                                                 geometry.predict(None, data.joints)))
                 for split, data in (("train", prepared.train), ("test", prepared.test))}
    q = prepared.train.joints
    region = {"unit": "rad", "joint_min": q.min(axis=0), "joint_max": q.max(axis=0), "training_joints": q}
    doc = _document(geometry, encode(cal), algorithm=cal.key, kind=cal.kind, options=cal.get_params(),
                    metrics={"after": run.metrics["after"], "before": run.metrics["before"],
                             "geometric": geometric},
                    training={"n_train": len(prepared.train), "n_test": len(prepared.test),
                              "seed": prepared.spec.split.seed, "test_fraction": prepared.test_fraction},
                    extra={"region": region, "baseline": {"name": "nominal robot, set-up fitted on the "
                                                                  "training rows", "values": prepared.model.values}})
    loaded = CalibratedModel(doc)
    gap = float(np.max(np.abs(loaded.predict(q[:20]) - cal.predict(q[:20])))) if len(q) else 0.0
    if not gap <= 1e-6:
        raise ModelFileError(f"{cal.key}: the saved model predicts {gap:.3g} mm away from the fitted method")
    doc["export_geometry"] = _export_geometry_field(loaded, run)
    return doc


def _export_geometry_field(model: CalibratedModel, run) -> dict:
    """The ``export_geometry`` field: the method's geometry for a geometric method, else the better
    on the training rows of a geometry fitted to the model's predictions and lm's
    (:func:`export_geometry.choose`)."""
    if model.is_geometric:
        return {"source": "method"}
    prepared = run.prepared
    lm = LevenbergMarquardt().fit(prepared.train, prepared.model)
    chosen = _export_geometry.choose(model.geometry, model.predict, lm.result_.values, prepared.train, prepared.test)
    return jsonable(chosen)


def save_model(run, path) -> dict:
    """Write the model file of a run to ``path`` (atomically); returns the document."""
    doc = model_document(run)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc))
    tmp.replace(path)
    return doc


__all__ = ["CalibratedModel", "ModelFileError", "model_document", "geometric_document", "save_model", "register_block", "encode",
           "FORMAT", "VERSION"]
