"""Measurement models: what a sensor reads for given parameters and joints.

* ``cable`` (drawstring encoder): ``L = |p_tool(q) - anchor| + L0``, shape (N, 1).
* ``position`` (laser tracker): ``y = R0 E(r) p_tool(q) + t``, shape (N, 3), where
  ``R0`` is a fixed rotation from a Kabsch fit on nominal FK and ``E(r) =
  Rz(rz) Ry(ry) Rx(rx)`` a small correction, so the tracker frame's six
  unknowns start at (0, 0, 0, t0).

A :class:`CalibrationModel` binds a robot, a measurement model, the full
parameter vector (current values) and the identified mask; estimators work on
the identified sub-vector ``x``.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from calib_core.models import parameters as prm
from calib_core.models.kinematics import Chain, forward, forward_jacobian
from calib_core.models.robots import RobotModel

MEASUREMENTS = {"cable": 1, "position": 3}
SETUP_NAMES = {
    "cable": {"tool": ("tool_x", "tool_y", "tool_z"),
              "anchor": ("anchor_x", "anchor_y", "anchor_z"),
              "cable": ("cable_offset",)},
    "position": {"tool": ("tool_x", "tool_y", "tool_z"),
                 "tracker_rotation": ("tracker_rx", "tracker_ry", "tracker_rz"),
                 "tracker_translation": ("tracker_x", "tracker_y", "tracker_z")},
}


def check_measurement(kind: str) -> str:
    if kind not in MEASUREMENTS:
        raise ValueError(f"measurement: expected 'cable' or 'position', got {kind!r}")
    return kind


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
    """Rigid transform with ``target ~ R source + t``; points shape (N, 3)."""
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    H = (source - cs).T @ (target - ct)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, ct - R @ cs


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
    """

    robot: RobotModel
    measurement: str
    params: prm.ParameterSet
    values: np.ndarray
    mask: np.ndarray
    base2tracker: np.ndarray
    chain: Chain
    identify_noise: float | None = None

    @property
    def dim(self) -> int:
        return MEASUREMENTS[self.measurement]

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
        units, groups, nominal values, identified flags, the fixed tracker rotation), as a model
        file stores them."""
        p = self.params
        return {"robot": self.robot.to_dict(),
                "parameters": {"names": p.names, "units": p.units, "groups": p.groups, "nominal": p.nominal,
                               "identified": self.mask, "base2tracker_fixed": self.base2tracker}}

    def with_tool(self, tool) -> "CalibrationModel":
        """The same model with the tool point (3,) mm in the flange frame replaced."""
        values = self.values.copy()
        values[self.n_kin:self.n_kin + 3] = np.asarray(tool, dtype=float)
        return self.with_values(values)

    def with_mask(self, mask: np.ndarray) -> "CalibrationModel":
        return replace(self, mask=np.asarray(mask, dtype=bool).copy())

    def _split(self, v: np.ndarray):
        k = self.n_kin
        return v[..., :k], v[..., k:k + 3], v[..., k + 3:]

    def predict_full(self, values: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """Measurements for full vectors (..., n_full) and joints (N, nj) -> (..., N, dim)."""
        kin, tool, rest = self._split(np.asarray(values, dtype=float))
        p = forward(self.chain, kin, joints, tool)
        if self.measurement == "cable":
            anchor, offset = rest[..., None, :3], rest[..., None, 3:4]
            return np.linalg.norm(p - anchor, axis=-1, keepdims=True) + offset
        M = self.base2tracker @ tracker_rotation(rest[..., :3])
        return p @ np.swapaxes(M, -1, -2) + rest[..., None, 3:6]

    def predict(self, x: np.ndarray | None, joints: np.ndarray) -> np.ndarray:
        """Measurements for identified vectors x (..., n) (None: current values)."""
        return self.predict_full(self.values if x is None else self.full(x), joints)

    def jacobian_full(self, values: np.ndarray, joints: np.ndarray):
        """Prediction (N, dim) and its Jacobian (N, dim, n_full) for one full vector."""
        kin, tool, rest = self._split(np.asarray(values, dtype=float))
        p, J_kin, R = forward_jacobian(self.chain, kin, joints, tool)
        n = len(joints)
        if self.measurement == "cable":
            diff = p - rest[:3]
            dist = np.linalg.norm(diff, axis=1)
            u = diff / dist[:, None]
            J = np.concatenate([np.einsum("ni,nik->nk", u, J_kin),
                                np.einsum("ni,nik->nk", u, R), -u, np.ones((n, 1))], axis=1)
            return (dist + rest[3])[:, None], J[:, None, :]
        r = rest[:3]
        M = self.base2tracker @ tracker_rotation(r)
        dM = np.stack([self.base2tracker @ tracker_rotation(r, derivative=k) for k in range(3)])
        J = np.concatenate([
            np.einsum("ij,njk->nik", M, J_kin),
            np.einsum("ij,njk->nik", M, R),
            np.einsum("kij,nj->nik", dM, p),
            np.broadcast_to(np.eye(3), (n, 3, 3)),
        ], axis=2)
        return p @ M.T + rest[3:6], J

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


def build_model(robot: RobotModel, measurement: str, joints: np.ndarray, measurements: np.ndarray,
                *, tool=None, fit_tool: bool = True, anchor=None, fix_anchor: bool = False,
                fit_offset: bool = True, fit_kinematics: bool = True) -> CalibrationModel:
    """A model at its start point: nominal kinematics, setup unknowns initialised.

    Parameters
    ----------
    joints : ndarray, shape (N, nj), rad
        Training joints, used to initialise the setup (Kabsch or multilateration).
    measurements : ndarray, shape (N, dim), mm
    tool : array-like (3,), optional
        Tool point guess in the flange frame [mm]; default the robot file's.
    anchor : array-like (3,), optional
        Cable anchor in the base frame [mm]; default a multilateration guess.
    fix_anchor, fit_tool, fit_offset, fit_kinematics : bool
        Which groups are candidates for identification.

    The mask starts as the fitted candidates; :mod:`identifiability` reduces it.
    """
    check_measurement(measurement)
    chain = Chain.from_robot(robot)
    tool = robot.tool if tool is None else np.asarray(tool, dtype=float)
    kin = prm.kinematic_parameters(robot, fitted=fit_kinematics)
    p_nominal = forward(chain, kin.nominal, joints, tool)
    R0 = np.eye(3)
    if measurement == "cable":
        lengths = np.asarray(measurements, dtype=float).reshape(len(joints))
        anchor = multilaterate(p_nominal, lengths) if anchor is None else np.asarray(anchor, float)
        offset = float(np.mean(lengths - np.linalg.norm(p_nominal - anchor, axis=1))) if fit_offset else 0.0
        values = {"tool": tool, "anchor": anchor, "cable": offset}
        fitted = {"tool": fit_tool, "anchor": not fix_anchor, "cable": fit_offset}
    else:
        R0, t0 = kabsch(p_nominal, np.asarray(measurements, dtype=float))
        values = {"tool": tool, "tracker_rotation": np.zeros(3), "tracker_translation": t0}
        fitted = {"tool": fit_tool, "tracker_rotation": True, "tracker_translation": True}
    setup = prm.setup_parameters(SETUP_NAMES[measurement], values, fitted)
    params = prm.concat(kin, setup)
    return CalibrationModel(robot=robot, measurement=measurement, params=params,
                            values=params.nominal.copy(), mask=params.fitted.copy(),
                            base2tracker=R0, chain=chain)
