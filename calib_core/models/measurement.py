"""Measurement models: what a sensor reads for given parameters and joints.

* ``cable`` (drawstring encoder): ``L = |p_tool(q) - anchor| + L0``, shape (N, 1).
* ``position`` (laser tracker): ``y = R0 E(r) p_tool(q) + t``, shape (N, 3), where
  ``R0`` is a fixed rotation from a Kabsch fit on nominal FK and ``E(r) =
  Rz(rz) Ry(ry) Rx(rx)`` a small correction, so the tracker frame's six
  unknowns start at (0, 0, 0, t0). K targets (reflectors) have one tool point
  each and one tracker frame: shape (N, 3 K), target k in columns 3k..3k+2.
* ``pose`` (6-DoF tracker): the position as above and the measured frame's
  orientation ``R0 E(r) R_flange(q) E(r_tool)``, its nine entries (row-major)
  times ``ORIENTATION_SCALE * orientation_weight`` (see :mod:`calib_core.io.dataset`),
  shape (N, 12).

A :class:`CalibrationModel` binds a robot, a measurement model, the full
parameter vector (current values) and the identified mask; estimators work on
the identified sub-vector ``x``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calib_core.io.dataset import (DEFAULT_ORIENTATION_WEIGHT, MEASUREMENT_WIDTH, ORIENTATION_SCALE,
                                   READINGS_PER_TARGET)
from calib_core.models import parameters as prm
from calib_core.models.kinematics import Chain, forward_tools, forward_tools_jacobian
from calib_core.models.robots import RobotModel

TOOL_NAMES = ("tool_x", "tool_y", "tool_z")
SETUP_NAMES = {
    "cable": {"anchor": ("anchor_x", "anchor_y", "anchor_z"),
              "cable": ("cable_offset",)},
    "position": {"tracker_rotation": ("tracker_rx", "tracker_ry", "tracker_rz"),
                 "tracker_translation": ("tracker_x", "tracker_y", "tracker_z")},
    "pose": {"tool_rotation": ("tool_rx", "tool_ry", "tool_rz"),
             "tracker_rotation": ("tracker_rx", "tracker_ry", "tracker_rz"),
             "tracker_translation": ("tracker_x", "tracker_y", "tracker_z")},
}


def check_measurement(kind: str) -> str:
    if kind not in MEASUREMENT_WIDTH:
        raise ValueError(f"measurement: expected 'cable', 'position' or 'pose', got {kind!r}")
    return kind


def tool_names(targets: tuple | None) -> dict:
    """The tool groups' parameter names: ``tool_x..`` for one unnamed target, else
    ``tool_x[NAME]..`` per target, as ``{"tool": names}`` in target order."""
    if targets is None:
        return {"tool": TOOL_NAMES}
    return {"tool": tuple(f"{n}[{t}]" for t in targets for n in TOOL_NAMES)}


def skew(w: np.ndarray) -> np.ndarray:
    """Cross-product matrices of vectors (..., 3) -> (..., 3, 3)."""
    S = np.zeros(np.shape(w) + (3,))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -w[..., 2], w[..., 1], -w[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = w[..., 2], -w[..., 1], w[..., 0]
    return S


def _elementary(axis: int, angle: np.ndarray, derivative: bool = False) -> np.ndarray:
    """Rotation matrices about one axis (or their derivative), shape (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    if derivative:
        c, s = -s, c
    R = np.zeros(np.shape(angle) + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., j, i] = s
    R[..., i, j] = -s
    if not derivative:
        R[..., axis, axis] = 1.0
    return R


def tracker_rotation(r: np.ndarray, derivative: int | None = None) -> np.ndarray:
    """``E = Rz(rz) Ry(ry) Rx(rx)``, or dE/dr_k; r shape (..., 3) -> (..., 3, 3)."""
    mats = [_elementary(k, r[..., k], derivative == k) for k in (2, 1, 0)]
    return mats[0] @ mats[1] @ mats[2]


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid transform with ``target ~ R source + t``; points shape (..., N, 3) -> R (..., 3, 3),
    t (..., 3) (one fit per leading index)."""
    cs, ct = source.mean(axis=-2), target.mean(axis=-2)
    H = np.swapaxes(source - cs[..., None, :], -1, -2) @ (target - ct[..., None, :])
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, -1, -2), np.swapaxes(U, -1, -2)
    D = np.ones(H.shape[:-1])
    D[..., 2] = np.sign(np.linalg.det(V @ Ut))
    R = V @ (D[..., :, None] * Ut)
    return R, ct - (R @ cs[..., None])[..., 0]


def multilaterate(points: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Anchor guess from ``L = |p - A|`` (zero offset), linear least squares.

    points (N, 3) mm, lengths (N,) mm -> anchor (3,) mm.
    """
    # |p|^2 - L^2 = 2 p.A - |A|^2 ; unknowns A and c = |A|^2
    M = np.column_stack([2.0 * points, -np.ones(len(points))])
    b = (points ** 2).sum(axis=1) - lengths ** 2
    sol, *_ = np.linalg.lstsq(M, b, rcond=None)
    return sol[:3]


@dataclass(frozen=True)
class CalibrationModel:
    """Robot + measurement model + parameter vector + identified mask.

    Attributes
    ----------
    robot : RobotModel
    measurement : {'cable', 'position'}
    params : ParameterSet
        Names, units, nominal values (data sheet and guesses).
    values : ndarray, shape (n_full,)
        Current parameter values; the start point of a fit (mm, rad).
    mask : ndarray of bool, shape (n_full,)
        Identified parameters.
    base2tracker : ndarray, shape (3, 3)
        Fixed part R0 of the tracker rotation (identity for cable).
    identify_noise : float or None
        Reading noise (mm) at which the mask's near-degenerate parameters were dropped
        (:func:`identifiability.analyse`); None: only exact dependencies were.
    targets : tuple of str or None
        Names of a position model's K targets (None: one unnamed target), as the data's.
    orientation_weight : float
        A pose model's mm per degree of orientation residual (the data's, see
        :mod:`calib_core.io.dataset`).
    """

    robot: RobotModel
    measurement: str
    params: prm.ParameterSet
    values: np.ndarray
    mask: np.ndarray
    base2tracker: np.ndarray
    chain: Chain
    identify_noise: float | None = None
    targets: tuple | None = None
    orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT

    @property
    def dim(self) -> int:
        return MEASUREMENT_WIDTH[self.measurement] * self.n_targets

    @property
    def n_targets(self) -> int:
        return 1 if self.targets is None else len(self.targets)

    @property
    def readings_per_row(self) -> int:
        """Independent readings per row (for residual variances): ``dim``, but 6 for a pose, whose
        nine rotation entries hold three angles (the data set's ``readings_per_row``)."""
        return READINGS_PER_TARGET[self.measurement] * self.n_targets

    @property
    def target_names(self) -> tuple:
        return ("tool",) if self.targets is None else self.targets

    @property
    def tools(self) -> np.ndarray:
        """Current tool points, shape (K, 3) mm in the flange frame."""
        return self.values[self.n_kin:self.n_kin + 3 * self.n_targets].reshape(-1, 3).copy()

    @property
    def tool_rotation(self) -> np.ndarray:
        """A pose model's measured frame in the flange frame, ``E(r_tool)`` (3, 3); else identity."""
        if self.measurement != "pose":
            return np.eye(3)
        return tracker_rotation(self.values[self.n_kin + 3:self.n_kin + 6])

    @property
    def n(self) -> int:
        return int(self.mask.sum())

    @property
    def n_kin(self) -> int:
        return self.chain.n_params

    @property
    def x0(self) -> np.ndarray:
        """Identified entries of the current values, shape (n,)."""
        return self.values[self.mask].copy()

    @property
    def names(self) -> list[str]:
        return [n for n, m in zip(self.params.names, self.mask) if m]

    @property
    def scale(self) -> np.ndarray:
        return self.params.scale[self.mask]

    def full(self, x: np.ndarray) -> np.ndarray:
        """(..., n) identified -> (..., n_full) full vectors."""
        return prm.write(self.values, self.mask, x)

    def with_values(self, values: np.ndarray) -> "CalibrationModel":
        return replace(self, values=np.asarray(values, dtype=float).copy())

    def with_x(self, x: np.ndarray) -> "CalibrationModel":
        return self.with_values(self.full(x))

    def layout(self) -> dict:
        """``{"robot", "parameters"}``: the robot file (mm, deg) and the parameter layout (names,
        units, groups, nominal values, identified flags, the fixed tracker rotation, the targets
        and a pose model's orientation weight), as a model file stores them."""
        p = self.params
        return {"robot": self.robot.to_dict(),
                "parameters": {"names": p.names, "units": p.units, "groups": p.groups, "nominal": p.nominal,
                               "identified": self.mask, "base2tracker_fixed": self.base2tracker,
                               "targets": None if self.targets is None else list(self.targets),
                               "orientation_weight": self.orientation_weight}}

    def with_tool(self, tool) -> "CalibrationModel":
        """The model that predicts the position (or cable length) of tool point ``tool`` (3,) mm in
        the flange frame: the same model with its tool replaced, or for several targets or pose
        data a one-target position model with this geometry and tracker frame."""
        tool = np.asarray(tool, dtype=float)
        if self.measurement == "pose" or self.n_targets > 1:
            return self.position_model().with_tool(tool)
        values = self.values.copy()
        values[self.n_kin:self.n_kin + 3] = tool
        return self.with_values(values)

    def position_model(self, target: str | None = None) -> "CalibrationModel":
        """A one-target position model of ``target`` (default the first): this geometry, that
        target's tool point and the tracker frame (the measured orientation dropped)."""
        if self.measurement == "cable":
            return self
        names = self.target_names
        k = 0 if target is None else names.index(target)
        tool_at = self.n_kin + 3 * k
        keep = np.r_[np.arange(self.n_kin), np.arange(tool_at, tool_at + 3), np.arange(len(self.values) - 6,
                                                                                   len(self.values))]
        p = self.params
        params = prm.ParameterSet(tuple(TOOL_NAMES[i - tool_at] if tool_at <= i < tool_at + 3 else p.names[i]
                                        for i in keep),
                                  tuple(p.units[i] for i in keep), tuple(p.groups[i] for i in keep),
                                  p.nominal[keep], p.scale[keep], p.fitted[keep])
        return replace(self, measurement="position", params=params, values=self.values[keep].copy(),
                       mask=self.mask[keep].copy(), targets=None)

    def with_mask(self, mask: np.ndarray) -> "CalibrationModel":
        return replace(self, mask=np.asarray(mask, dtype=bool).copy())

    def _split(self, v: np.ndarray):
        """kin (..., n_kin), tools (..., K, 3), the rest (..., n_setup)."""
        k, t = self.n_kin, self.n_kin + 3 * self.n_targets
        return v[..., :k], v[..., k:t].reshape(v.shape[:-1] + (self.n_targets, 3)), v[..., t:]

    def _tracker(self, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tracker rotation (..., 3, 3) and translation (..., 3) from the last six setup values."""
        return self.base2tracker @ tracker_rotation(rest[..., -6:-3]), rest[..., -3:]

    def predict_full(self, values: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Measurements for full vectors (..., n_full) and joints (N, nj) -> (..., N, dim)."""
        kin, tools, rest = self._split(np.asarray(values, dtype=float))
        R, p = forward_tools(self.chain, kin, joints, tools)          # (..., N, 3, 3), (..., N, K, 3)
        if self.measurement == "cable":
            anchor, offset = rest[..., None, :3], rest[..., None, 3:4]
            return np.linalg.norm(p[..., 0, :] - anchor, axis=-1, keepdims=True) + offset
        M, t = self._tracker(rest)
        y = np.einsum("...ij,...nkj->...nki", M, p) + t[..., None, None, :]
        y = y.reshape(y.shape[:-2] + (3 * self.n_targets,))
        if self.measurement == "position":
            return y
        frame = M[..., None, :, :] @ R @ tracker_rotation(rest[..., :3])[..., None, :, :]
        scale = ORIENTATION_SCALE * self.orientation_weight
        return np.concatenate([y, scale * frame.reshape(frame.shape[:-2] + (9,))], axis=-1)

    def predict(self, x: np.ndarray | None, joints: np.ndarray) -> np.ndarray:
        """Measurements for identified vectors x (..., n) (None: current values)."""
        return self.predict_full(self.values if x is None else self.full(x), joints)

    def jacobian_full(self, values: np.ndarray, joints: np.ndarray):
        """Prediction (N, dim) and its Jacobian (N, dim, n_full) for one full vector."""
        kin, tools, rest = self._split(np.asarray(values, dtype=float))
        P, J_kin, R, W = forward_tools_jacobian(self.chain, kin, joints, tools)
        n, K = len(joints), self.n_targets
        if self.measurement == "cable":
            diff = P[:, 0] - rest[:3]
            dist = np.linalg.norm(diff, axis=1)
            u = diff / dist[:, None]
            J = np.concatenate([np.einsum("ni,nik->nk", u, J_kin[:, 0]),
                                np.einsum("ni,nik->nk", u, R), -u, np.ones((n, 1))], axis=1)
            return (dist + rest[3])[:, None], J[:, None, :]
        M, t = self._tracker(rest)
        r = rest[-6:-3]
        dM = np.stack([self.base2tracker @ tracker_rotation(r, derivative=k) for k in range(3)])
        J = np.zeros((n, self.dim, len(self.values)))
        kin_end, tool_end = self.n_kin, self.n_kin + 3 * K
        for k in range(K):
            rows = slice(3 * k, 3 * k + 3)
            J[:, rows, :kin_end] = np.einsum("ij,njk->nik", M, J_kin[:, k])
            J[:, rows, kin_end + 3 * k:kin_end + 3 * k + 3] = np.einsum("ij,njk->nik", M, R)
            J[:, rows, -6:-3] = np.einsum("kij,nj->nik", dM, P[:, k])
            J[:, rows, -3:] = np.eye(3)
        y = (np.einsum("ij,nkj->nki", M, P) + t).reshape(n, 3 * K)
        if self.measurement == "position":
            return y, J
        E_tool = tracker_rotation(rest[:3])
        dE_tool = np.stack([tracker_rotation(rest[:3], derivative=k) for k in range(3)])
        A = R @ E_tool                                             # (N, 3, 3) flange @ tool frame
        frame = M @ A
        scale = ORIENTATION_SCALE * self.orientation_weight
        d_kin = np.einsum("ab,nibc,ncd->niad", M, skew(np.swapaxes(W, 1, 2)), A)   # (N, n_kin, 3, 3)
        J[:, 3:, :kin_end] = scale * np.moveaxis(d_kin.reshape(n, kin_end, 9), 1, 2)
        d_tool = np.einsum("ab,nbc,kcd->nkad", M, R, dE_tool)
        J[:, 3:, tool_end:tool_end + 3] = scale * np.moveaxis(d_tool.reshape(n, 3, 9), 1, 2)
        d_tracker = np.einsum("kab,nbd->nkad", dM, A)
        J[:, 3:, -6:-3] = scale * np.moveaxis(d_tracker.reshape(n, 3, 9), 1, 2)
        return np.concatenate([y, scale * frame.reshape(n, 9)], axis=1), J

    def jacobian(self, x: np.ndarray | None, joints: np.ndarray):
        """Prediction (N, dim) and Jacobian (N, dim, n) in the identified parameters."""
        pred, J = self.jacobian_full(self.values if x is None else self.full(x), joints)
        return pred, J[:, :, self.mask]


def joint_columns(model: CalibrationModel) -> np.ndarray:
    """Indices (nj,) of each joint's theta offset in the full parameter vector."""
    cols = {joint: p_index for p_index, joint, _, _ in model.chain.steps if joint >= 0}
    return np.array([cols[j] for j in range(len(cols))])


def joint_jacobian(model: CalibrationModel, joints: np.ndarray):
    """Prediction (N, dim) and ``d measurement / d q`` (N, dim, nj) at the current values.

    A joint angle enters the chain exactly as its theta offset does, so the
    theta columns of the full measurement Jacobian (``jacobian_full``: tool
    point Jacobian through the cable unit vector or the tracker rotation) are
    the joint columns.
    """
    pred, J = model.jacobian_full(model.values, joints)
    return pred, J[:, :, joint_columns(model)]


def euler_zyx(E: np.ndarray) -> np.ndarray:
    """(rx, ry, rz) rad with ``tracker_rotation(r) = E`` for a rotation E (3, 3)."""
    return np.array([np.arctan2(E[2, 1], E[2, 2]), -np.arcsin(np.clip(E[2, 0], -1.0, 1.0)),
                     np.arctan2(E[1, 0], E[0, 0])])


def nearest_rotation(A: np.ndarray) -> np.ndarray:
    """The rotations nearest (Frobenius) to matrices A (..., 3, 3)."""
    U, _, Vt = np.linalg.svd(A)
    D = np.ones(A.shape[:-1])
    D[..., 2] = np.sign(np.linalg.det(U @ Vt))
    return (U * D[..., None, :]) @ Vt


GUESS_ROUNDS = 30


def guess_setup(chain: Chain, kin: np.ndarray, joints: np.ndarray, points: np.ndarray, tools: np.ndarray,
                given: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tracker frame and the tool points not ``given`` from measured points on nominal kinematics.

    points (N, K, 3) mm tracker frame; tools (K, 3) start values; given (K,) bool keeps those.
    Alternates a Kabsch fit of the frame's rotation with a joint linear least-squares fit of its
    translation and the free tool points (which are strongly coupled: a tool point along the
    flange axis and the tracker's distance), ``GUESS_ROUNDS`` rounds -> R0 (3, 3), t0 (3,),
    tools (K, 3).
    """
    tools = np.array(tools, dtype=float)
    R_f, origin = forward_tools(chain, kin, joints, np.zeros((1, 3)))
    origin = origin[:, 0]
    n, K = points.shape[:2]
    free = np.flatnonzero(~given)
    for _ in range(GUESS_ROUNDS if free.size else 1):
        predicted = origin[:, None, :] + np.einsum("nij,kj->nki", R_f, tools)
        R0, t0 = kabsch(predicted.reshape(-1, 3), points.reshape(-1, 3))
        if not free.size:
            break
        # R0^T y_nk - o_n = R_n t_k + u (u = R0^T t0), linear in the free t_k and u
        rhs = points @ R0 - origin[:, None, :] - np.einsum("nij,kj->nki", R_f, np.where(given[:, None], tools, 0))
        A = np.zeros((n, K, 3, 3 * free.size + 3))
        for column, k in enumerate(free):
            A[:, k, :, 3 * column:3 * column + 3] = R_f
        A[..., -3:] = np.eye(3)
        solution, *_ = np.linalg.lstsq(A.reshape(-1, A.shape[-1]), rhs.reshape(-1), rcond=None)
        tools[free] = solution[:-3].reshape(-1, 3)
    predicted = origin[:, None, :] + np.einsum("nij,kj->nki", R_f, tools)
    R0, t0 = kabsch(predicted.reshape(-1, 3), points.reshape(-1, 3))
    return R0, t0, tools


def build_model(robot: RobotModel, measurement: str, joints: np.ndarray, measurements: np.ndarray,
                *, tool=None, fit_tool: bool = True, anchor=None, fix_anchor: bool = False,
                fit_offset: bool = True, fit_kinematics: bool = True, targets: tuple | None = None,
                orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT) -> CalibrationModel:
    """A model at its start point: nominal kinematics, setup unknowns initialised.

    Parameters
    ----------
    joints : ndarray, shape (N, nj), rad
        Training joints, used to initialise the setup (Kabsch or multilateration).
    measurements : ndarray, shape (N, dim), mm
    tool : array-like (3,) or dict of str to (3,), optional
        Tool point guess in the flange frame [mm], or one per target name. One target: default
        the robot file's. Several targets, or pose data: a target without a guess gets one
        from the data (:func:`guess_setup`).
    anchor : array-like (3,), optional
        Cable anchor in the base frame [mm]; default a multilateration guess.
    fix_anchor, fit_tool, fit_offset, fit_kinematics : bool
        Which groups are candidates for identification.
    targets : tuple of str, optional
        A position model's target names (the data's).
    orientation_weight : float
        mm per degree of a pose data set's orientation columns.

    The mask starts as the fitted candidates; :mod:`identifiability` reduces it.
    """
    check_measurement(measurement)
    chain = Chain.from_robot(robot)
    kin = prm.kinematic_parameters(robot, fitted=fit_kinematics)
    names = ("tool",) if targets is None else tuple(targets)
    given = tool if isinstance(tool, dict) else ({} if tool is None else {names[0]: tool})
    unknown = set(given) - set(names)
    if unknown:
        raise ValueError(f"tool: no target named {sorted(unknown)[0]!r}; the data has {', '.join(names)}")
    tools = np.array([np.asarray(given.get(n, robot.tool), dtype=float) for n in names])
    is_given = np.array([n in given for n in names])
    if measurement == "position" and len(names) == 1:
        is_given[:] = True               # one reflector: the robot file's tool point, as ever
    R0 = np.eye(3)
    if measurement == "cable":
        _, p = forward_tools(chain, kin.nominal, joints, tools)
        p_nominal = p[:, 0]
        lengths = np.asarray(measurements, dtype=float).reshape(len(joints))
        anchor = multilaterate(p_nominal, lengths) if anchor is None else np.asarray(anchor, float)
        offset = float(np.mean(lengths - np.linalg.norm(p_nominal - anchor, axis=1))) if fit_offset else 0.0
        values = {"tool": tools.ravel(), "anchor": anchor, "cable": offset}
        fitted = {"tool": fit_tool, "anchor": not fix_anchor, "cable": fit_offset}
    else:
        measurements = np.asarray(measurements, dtype=float)
        points = measurements[:, :3 * len(names)].reshape(len(joints), len(names), 3)
        R0, t0, tools = guess_setup(chain, kin.nominal, joints, points, tools, is_given)
        values = {"tool": tools.ravel(), "tracker_rotation": np.zeros(3), "tracker_translation": t0}
        fitted = {"tool": fit_tool, "tracker_rotation": True, "tracker_translation": True,
                  "tool_rotation": True}
        if measurement == "pose":
            frames = measurements[:, 3:].reshape(-1, 3, 3) / (ORIENTATION_SCALE * orientation_weight)
            R_f, _ = forward_tools(chain, kin.nominal, joints, np.zeros((1, 3)))
            E_tool = nearest_rotation(np.einsum("nji,jk,nkl->il", R_f, R0.T, frames))
            values["tool_rotation"] = euler_zyx(E_tool)
    groups = {**tool_names(targets), **SETUP_NAMES[measurement]}
    setup = prm.setup_parameters(groups, values, fitted)
    params = prm.concat(kin, setup)
    return CalibrationModel(robot=robot, measurement=measurement, params=params,
                            values=params.nominal.copy(), mask=params.fitted.copy(),
                            base2tracker=R0, chain=chain, targets=targets,
                            orientation_weight=float(orientation_weight))
