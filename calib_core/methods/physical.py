"""Geometry plus physical non-geometric joint errors, identified together by LM.

The robot is taken to sit at ``q + dq(q)`` when commanded to ``q``, with a
joint deviation that is linear in a few physical coefficients ``c``:

* joint compliance under gravity: the gravity torque about joint 2 is a
  combination of ``cos`` and ``sin`` of ``q2`` (upper arm) and of ``q2 + q3``
  (forearm, wrist and tool), that about joint 3 of ``q2 + q3`` alone; a
  linear spring turns each torque into an angle (terms ``compliance2_*``,
  ``compliance3_*``; the sine and cosine absorb the unknown offset of the
  arm's centre of mass and of the DH zero);
* joint-angle harmonics once and twice per revolution of each joint (gear and
  encoder eccentricity; terms ``harmonic<j>_cos<h>``, ``harmonic<j>_sin<h>``).

``dq_j(q) = sum_k B_jk(q) c_k`` with B (N, nj, m) made of those functions, so
``d measurement / d c = (d measurement / d q) B``: the joint columns of the
model's analytic Jacobian (:func:`measurement.joint_jacobian`) times the basis. The
geometric parameters and ``c`` are fitted by the same Levenberg-Marquardt as
``lm``, with a Gaussian prior ``c_k ~ N(0, prior_sd^2)`` (rows ``sigma c_k /
prior_sd`` appended to the residual, sigma the geometric fit's residual RMS)
so that 28 coefficients on ~100 cable poses cannot chase noise. Which
coefficients are identified is decided by the same rank-revealing step as the
geometric parameters (:func:`calib_core.analysis.identifiability.analyse`, the
coefficients after the geometric ones). Every coefficient is an angle (rad
inside, deg at the edges) with a standard deviation; ``result_.extra
["nongeometric"]`` lists them with names, joint, basis function and unit so
that a model file can carry them and a controller can apply ``dq(q)``.

With several reflectors on the tool (``tool_tilt="auto"``, or ``True`` for any tracker data) the
tool's tilt under its weight is identified with them: nine coefficients ``tilt_<axis>_g<c>``
(deg per unit of gravity's component in the flange frame; :mod:`calib_core.models.tool_tilt`),
by the same rank test and prior; they move the tool points, not the joints, and any other tool
point with them.

Outside the calibrated region (:mod:`calib_core.analysis.region`) the harmonics are held at the value
they have at the end of each joint's training range (a periodic function fitted on part of a
revolution says nothing about the rest), while the gravity compliance, a physical law of the
arm's posture, is evaluated where the arm is. The corrections are joint angles, so they move
any tool point: :meth:`PhysicalLM.predict_for_tool` uses them all. The prior and the guard rule
were chosen on tuning data (``benchmarks/bench_accuracy.py`` and ``bench_transfer.py`` print the
figures).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from calib_core.models import parameters as prm
from calib_core.analysis.identifiability import analyse
from calib_core.models.kinematics import forward
from calib_core.methods.least_squares import covariance, levenberg_marquardt
from calib_core.methods.base import Calibrator, notify, weighted_problem
from calib_core.methods.blocks import (KinematicBlock, ModelFileError, held, ranges_deg, read_array,
    read_field, read_ranges, register_block)
from calib_core.methods.constraints import Boolean, Choice, Interval, Sequence
from calib_core.models.kinematics import forward_tools
from calib_core.models.measurement import CalibrationModel, joint_columns
from calib_core.models.tool_tilt import TILT_NAMES, check_position, tilt_jacobian, tilt_points, tilt_shift

NONGEOMETRIC_MODEL = "dq_j(q) = sum_k value_k * function_k(q) [deg] added to commanded joint j"
TILT_MODEL = ("tool point t -> t + w x t (flange frame), w = A g_f [deg], g_f the unit gravity vector "
              "(base -z) in the flange frame; tilt_<i>_g<j> = A[i, j]")
TILT_CHOICES = ("auto", True, False)


@dataclass(frozen=True)
class JointErrorTerm:
    """One basis function of the joint deviation: ``dq[joint] += c * f(q)``.

    ``angle`` is a tuple of joint indices whose angles are summed, ``order``
    the harmonic order, ``trig`` 'cos' or 'sin'; f = trig(order * sum q[angle]).
    """

    name: str
    joint: int
    angle: tuple
    order: int
    trig: str

    @property
    def held(self) -> bool:
        """True for a harmonic (held at the range ends outside the region), False for compliance."""
        return not self.name.startswith("compliance")

    @property
    def function(self) -> str:
        arg = "+".join(f"q{j + 1}" for j in self.angle)
        arg = arg if len(self.angle) == 1 else f"({arg})"
        return f"{self.trig}({'' if self.order == 1 else self.order}{arg})"


def joint_error_terms(n_joints: int, compliance: bool = True, harmonics=(1, 2)) -> list[JointErrorTerm]:
    """The basis functions: gravity compliance on joints 2 and 3, then harmonics per joint."""
    terms = []
    if compliance and n_joints >= 3:
        for trig in ("cos", "sin"):
            terms.append(JointErrorTerm(f"compliance2_{trig}(q2)", 1, (1,), 1, trig))
        for joint in (1, 2):
            for trig in ("cos", "sin"):
                terms.append(JointErrorTerm(f"compliance{joint + 1}_{trig}(q2+q3)", joint, (1, 2), 1, trig))
    for joint in range(n_joints):
        for h in harmonics:
            if compliance and joint == 1 and h == 1:
                continue   # the same functions as compliance2_cos/sin(q2)
            for trig in ("cos", "sin"):
                terms.append(JointErrorTerm(f"harmonic{joint + 1}_{trig}{h}", joint, (joint,), int(h), trig))
    return terms


def joint_error_basis(terms: list[JointErrorTerm], joints: np.ndarray,
                      held: np.ndarray | None = None) -> np.ndarray:
    """B (N, nj, m) with ``dq = B @ c``; joints (N, nj) rad.

    ``held`` (N, nj) rad: the joints at which the harmonics (``term.held``) are evaluated
    instead, e.g. ``joints`` clamped to the calibrated ranges.
    """
    q = np.asarray(joints, dtype=float)
    B = np.zeros((len(q), q.shape[1], len(terms)))
    for k, t in enumerate(terms):
        at = q if held is None or not t.held else held
        arg = t.order * at[:, list(t.angle)].sum(axis=1)
        B[:, t.joint, k] = np.cos(arg) if t.trig == "cos" else np.sin(arg)
    return B


def term_table(terms: list[JointErrorTerm], coef: np.ndarray, std: np.ndarray) -> list[dict]:
    """The terms as named physical parameters: ``{name, joint (from 1), function, unit 'deg', value,
    std}`` of coefficients and standard deviations (m,) rad."""
    return [{"name": t.name, "joint": t.joint + 1, "function": t.function, "unit": "deg",
             "value": float(np.degrees(c)), "std": float(np.degrees(s))} for t, c, s in zip(terms, coef, std)]


def tilt_table(tilt: np.ndarray, std: np.ndarray) -> dict:
    """The tool's tilt (3, 3) rad and its standard deviations (9,) rad as ``{model, unit 'deg',
    names (:data:`TILT_NAMES`), values, std}`` (deg; an unidentified entry has value 0, std 0)."""
    return {"model": TILT_MODEL, "unit": "deg", "names": list(TILT_NAMES),
            "values": np.degrees(np.ravel(tilt)).tolist(), "std": np.degrees(np.ravel(std)).tolist()}


def read_tilt(d, model: CalibrationModel, where: str) -> np.ndarray:
    """The tilt (3, 3) rad of a :func:`tilt_table` (a position model only)."""
    if not isinstance(d, dict):
        raise ModelFileError(f"{where}: expected an object with names, unit and values")
    if list(read_field(d, "names", where)) != list(TILT_NAMES):
        raise ModelFileError(f"{where}.names: expected {list(TILT_NAMES)}")
    unit = read_field(d, "unit", where)
    if unit not in _ANGLE_UNITS:
        raise ModelFileError(f"{where}.unit: expected 'deg' or 'rad', got {unit!r}")
    if model.measurement != "position":
        raise ModelFileError(f"{where}: a tool tilt needs position measurements, the model has {model.measurement!r}")
    return read_array(read_field(d, "values", where), f"{where}.values", (9,)).reshape(3, 3) * _ANGLE_UNITS[unit]


def read_tilt_std(d: dict, where: str) -> np.ndarray | None:
    """The standard deviations (9,) rad of a :func:`tilt_table`, None when it has none."""
    if d.get("std") is None:
        return None
    return read_array(d["std"], f"{where}.std", (9,)) * _ANGLE_UNITS[d["unit"]]


_FUNCTION = re.compile(r"^(cos|sin)\((\d*)(q\d+|\(q\d+(?:\+q\d+)+\))\)$")
_ANGLE_UNITS = {"deg": np.pi / 180.0, "rad": 1.0}


def read_term(d: dict, n_joints: int, where: str) -> tuple[JointErrorTerm, float]:
    """A term and its coefficient (rad) from ``{name, joint, function, unit, value}`` (:func:`term_table`)."""
    name, joint = read_field(d, "name", where), read_field(d, "joint", where)
    function, unit = read_field(d, "function", where), read_field(d, "unit", where)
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
    value = float(read_array(read_field(d, "value", where), f"{where}.value", ()))
    return JointErrorTerm(str(name), joint - 1, angle, order, match.group(1)), value * _ANGLE_UNITS[unit]


@register_block("joint_errors")
class JointErrorBlock:
    """phys's prediction: ``model(q + dq(q))``, named physical joint-angle terms added to the
    commanded joints (harmonics held within the calibrated ``ranges``, (low, high) rad or None)."""

    transfer = "its joint-angle corrections move with the tool (and its tool tilt, where fitted)"

    def __init__(self, model: CalibrationModel, terms: list[JointErrorTerm], coef: np.ndarray, ranges,
                 name: str = "phys gravity compliance and joint harmonics", std: np.ndarray | None = None,
                 tilt: np.ndarray | None = None, tilt_std: np.ndarray | None = None):
        self.model, self.terms, self.coef, self.ranges, self.name = model, terms, coef, ranges, name
        self.std = np.full(len(terms), np.nan) if std is None else std
        self.tilt = None if tilt is None else np.asarray(tilt, dtype=float).reshape(3, 3)
        self.tilt_std = np.full(9, np.nan) if tilt_std is None else np.asarray(tilt_std, dtype=float).ravel()

    def to_block(self) -> dict:
        out = {"type": "joint_errors", "name": self.name, "values": self.model.values, "model": NONGEOMETRIC_MODEL,
               "terms": term_table(self.terms, self.coef, self.std),
               "ranges_deg": None if self.ranges is None else ranges_deg(self.ranges)}
        if self.tilt is not None:
            out["tool_tilt"] = tilt_table(self.tilt, self.tilt_std)
        return out

    @classmethod
    def from_dict(cls, d, ctx, where):
        items = read_field(d, "terms", where)
        if not isinstance(items, list):
            raise ModelFileError(f"{where}.terms: expected a list of terms")
        n_joints = ctx.template.robot.n_joints
        parsed = [read_term(t, n_joints, f"{where}.terms[{i}]") for i, t in enumerate(items)]
        model = ctx.model(read_field(d, "values", where))
        tilt = tilt_std = None
        if d.get("tool_tilt") is not None:
            tilt = read_tilt(d["tool_tilt"], model, f"{where}.tool_tilt")
            tilt_std = read_tilt_std(d["tool_tilt"], f"{where}.tool_tilt")
        return cls(model, [t for t, _ in parsed], np.array([c for _, c in parsed]), read_ranges(d, ctx, where),
                   d.get("name", "joint errors"), tilt=tilt, tilt_std=tilt_std)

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
        tilt = "; the tool's tilt under its weight (9 terms) moves the tool points" if self.tilt is not None else ""
        return (f"{what}: {len(self.terms)} named terms dq_j(q), deg, added to the commanded joint "
                f"angles before the kinematics{tilt}")

    def joint_errors(self, joints):
        """dq (N, nj) rad at commanded joints (N, nj) rad (harmonics held at the range ends)."""
        return joint_error_basis(self.terms, joints, held(self.ranges, joints)) @ self.coef

    def tilt_offset(self, joints, tool=None):
        """What the tool's tilt adds (N, dim) mm to the measurements at commanded joints (N, nj) rad
        (of ``tool`` (3,) mm instead of the calibrated tool points); zeros without a tilt."""
        model = self.model if tool is None else self.model.with_tool(tool)
        if self.tilt is None:
            return np.zeros((len(joints), model.dim))
        return tilt_shift(model, model.values, joints + self.joint_errors(joints), self.tilt)

    def predict(self, joints):
        return self.model.predict(None, joints + self.joint_errors(joints)) + self.tilt_offset(joints)

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints + self.joint_errors(joints)) + \
            self.tilt_offset(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.model

    def tool_points(self, joints, tool=None):
        """Tool points (N, 3) mm in the base frame at the corrected joints: the first target's, or
        (``tool`` (3,) mm in the flange frame) another one."""
        m = self.model
        tool = m.values[m.n_kin:m.n_kin + 3] if tool is None else np.asarray(tool, dtype=float)
        q = joints + self.joint_errors(joints)
        if self.tilt is None:
            return forward(m.chain, m.values[:m.n_kin], q, tool)
        R, points = forward_tools(m.chain, m.values[:m.n_kin], q, tool[None])
        return points[:, 0] + tilt_points(R, self.tilt, tool)

    def blocks(self):
        return [self]


class _ExtendedModel:
    """The start model with the joint-error coefficients appended, for :func:`analyse`.

    Offers what the rank test reads (``params``, ``mask``, ``values``,
    ``jacobian_full``); the coefficients are listed last, in the kinematic
    group, so the test keeps the geometric parameters first.
    """

    def __init__(self, model, terms, scale, tilt: bool = False):
        names = tuple(t.name for t in terms) + (TILT_NAMES if tilt else ())
        m = len(names)
        extra = prm.ParameterSet(names, ("rad",) * m, ("kinematic",) * m,
                                 np.zeros(m), np.full(m, scale), np.ones(m, dtype=bool))
        self.model, self.terms, self.tilt = model, terms, tilt
        self.params = prm.concat(model.params, extra)
        self.values = np.concatenate([model.values, np.zeros(m)])
        self.mask = np.concatenate([model.mask, np.ones(m, dtype=bool)])

    def jacobian_full(self, values, joints):
        n_full = len(self.model.values)
        pred, J = self.model.jacobian_full(values[:n_full], joints)
        parts = []
        if self.tilt:
            shift, J_tilt, J_A = tilt_jacobian(self.model, values[:n_full], joints, values[-9:].reshape(3, 3))
            pred, J, parts = pred + shift, J + J_tilt, [J_A]
        Jc = np.einsum("ndj,njk->ndk", J[:, :, joint_columns(self.model)],
                       joint_error_basis(self.terms, joints))
        return pred, np.concatenate([J, Jc] + parts, axis=2)


class PhysicalLM(Calibrator):
    """LM over the geometric parameters plus gravity compliance and joint harmonics.

    Parameters
    ----------
    compliance : bool
        Gravity-compliance terms on joints 2 and 3 (default True).
    harmonics : tuple of int
        Harmonic orders per joint revolution (default (1, 2); () for none; at most 12
        orders, each 1-12).
    prior_sd : float or None
        Prior standard deviation of each coefficient, deg (default 0.1, in
        (0, 180]); None fits them without a prior.
    tool_tilt : {'auto', True, False}
        The tool's tilt under its weight (:mod:`calib_core.models.tool_tilt`, nine coefficients):
        'auto' (default) with several targets of position measurements, True for any position
        measurements (an error for cable or pose data), False never.
    max_iter : int
        Most LM steps per stage (default 100, >= 1).
    random_state : int or Generator
        Unused (deterministic); kept for the shared contract.
    """

    key = "phys"
    kind = "hybrid"   # geometry plus a non-geometric part: a URDF or DH table alone leaves dq(q) out
    transfer = "full"
    transfer_note = ("geometry and joint-angle corrections: the new tool point at the corrected joints "
                     "(tilted with the tool where phys fitted its tilt)")
    _parameter_constraints = {
        "compliance": [Boolean()],
        "harmonics": [Sequence(Interval(int, 1, 12), 0, 12)],
        "prior_sd": [None, Interval(float, 0, 180, closed="right")],
        "tool_tilt": [Choice(TILT_CHOICES)],
        "max_iter": [Interval(int, 1, 100000)],
    }

    def __init__(self, compliance: bool = True, harmonics=(1, 2), prior_sd: float | None = 0.1,
                 tool_tilt="auto", max_iter: int = 100, random_state=0):
        self.compliance = compliance
        self.harmonics = harmonics
        self.prior_sd = prior_sd
        self.tool_tilt = tool_tilt
        self.max_iter = max_iter
        self.random_state = random_state

    def _fit(self, train, model, weight, rng, progress):
        if self.prior_sd is not None and not self.prior_sd > 0:
            raise ValueError(f"phys: prior_sd must be > 0 deg or None, got {self.prior_sd!r}")
        tilt = self.tool_tilt is True or (self.tool_tilt == "auto" and model.measurement == "position"
                                          and model.n_targets > 1)
        if tilt:
            try:
                check_position(model)
            except ValueError as exc:
                raise ValueError(f"phys: {exc}") from None
        # Stage 1: geometry alone (the start point and the residual scale of the prior).
        geo = levenberg_marquardt(weighted_problem(model, train, weight), model.x0, max_iter=self.max_iter)
        notify(progress, 0.3, "phys: geometric stage done")
        model = model.with_x(geo.x)
        keep = weight > 0
        n_rows = int(keep.sum()) * model.dim
        sigma = float(np.sqrt(2.0 * geo.cost / max(n_rows, 1)))
        terms = joint_error_terms(train.n_joints, self.compliance, tuple(self.harmonics))
        term_names = {t.name for t in terms}
        tau = np.radians(self.prior_sd) if self.prior_sd is not None else np.radians(0.05)
        report = analyse(_ExtendedModel(model, terms, tau, tilt), train.joints[keep], noise_sd=model.identify_noise)
        n_full, n_terms = len(model.values), len(terms)
        geo_mask, term_mask = report.mask[:n_full] & model.mask, report.mask[n_full:n_full + n_terms]
        tilt_mask = report.mask[n_full + n_terms:] if tilt else np.zeros(9, dtype=bool)
        terms = [t for t, k in zip(terms, term_mask) if k]
        model = model.with_mask(geo_mask)
        n, m, mt = model.n, len(terms), int(tilt_mask.sum())
        sw = np.sqrt(weight[keep])[:, None]
        q, y = train.joints[keep], train.measurements[keep]
        B = joint_error_basis(terms, q)
        cols = joint_columns(model)
        prior = 0.0 if self.prior_sd is None else sigma / tau

        def tilt_of(z):
            A = np.zeros(9)
            A[tilt_mask] = z[n + m:]
            return A.reshape(3, 3)

        def fun_jac(z):
            full = model.full(z[:n])
            q_eff = q + B @ z[n:n + m]
            pred, J = model.jacobian_full(full, q_eff)
            parts = []
            if tilt:
                shift, J_tilt, J_A = tilt_jacobian(model, full, q_eff, tilt_of(z))
                pred, J, parts = pred + shift, J + J_tilt, [J_A[:, :, tilt_mask]]
            Jc = np.einsum("ndj,njk->ndk", J[:, :, cols], B)
            r = (sw * (pred - y)).ravel()
            Jz = np.concatenate([J[:, :, model.mask], Jc] + parts, axis=2)
            Jz = (sw[:, :, None] * Jz).reshape(len(r), n + m + mt)
            if prior:
                r = np.concatenate([r, prior * z[n:]])
                Jz = np.vstack([Jz, np.hstack([np.zeros((m + mt, n)), prior * np.eye(m + mt)])])
            return r, Jz

        res = levenberg_marquardt(fun_jac, np.concatenate([model.x0, np.zeros(m + mt)]), max_iter=self.max_iter)
        std = np.sqrt(np.clip(np.diag(covariance(res.jac, res.fun, n_rows - n - m - mt)), 0, None))
        self.terms_, self.coef_, self.coef_std_ = terms, res.x[n:n + m].copy(), std[n:n + m]
        self.tilt_ = tilt_of(res.x) if tilt else None
        self.tilt_std_ = tilt_of(std).ravel() if tilt else None
        self._geometric_result(model.with_x(res.x[:n]), std[:n], n_iter=geo.nit + res.nit,
                               history=res.history, success=res.success,
                               message=f"geometry + {m} joint-error terms" + (f" + {mt} tool-tilt terms" if tilt else "")
                               + f"; {res.message}",
                               nfev=geo.nfev + res.nfev, cost=res.cost, optimality=res.optimality)
        self.result_.extra = {
            "nongeometric": term_table(terms, self.coef_, self.coef_std_),
            "nongeometric_model": NONGEOMETRIC_MODEL,
            "dropped_terms": [d for d in report.dropped if d["name"] in term_names or d["name"] in TILT_NAMES],
            "prior_sd_deg": self.prior_sd, "geometric_stage_rmse": sigma,
        }
        if tilt:
            self.result_.extra["tool_tilt"] = tilt_table(self.tilt_, self.tilt_std_)

    def joint_errors(self, joints: np.ndarray) -> np.ndarray:
        """Identified joint deviations dq (N, nj) rad at commanded joints (N, nj) rad (harmonics
        held at the ends of the calibrated ranges)."""
        return self.predictor().joint_errors(np.asarray(joints, dtype=float))

    def predictor(self):
        """The fitted prediction (:class:`JointErrorBlock`): the geometry at the joints corrected by
        the identified terms; plain geometry when no term was identified."""
        if not self.terms_ and self.tilt_ is None:
            return KinematicBlock(self.model_)
        return JointErrorBlock(self.model_, self.terms_, self.coef_, (self.region_.low, self.region_.high),
                               std=self.coef_std_, tilt=self.tilt_, tilt_std=self.tilt_std_)
