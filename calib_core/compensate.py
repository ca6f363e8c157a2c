"""Predict tool points and compensate targets with a calibrated model.

``compensate`` finds, per target point in the robot base frame, the joint command whose
calibrated prediction (:meth:`CalibratedModel.tool_positions`) reaches it: damped least squares
``dq = J^T (J J^T + lambda^2 I)^-1 e`` from the nominal solution (or the zero pose), all targets
in one batch, joints clipped to the robot's limits. ``J`` is the calibrated geometry's analytic
joint Jacobian; a method's non-geometric correction enters through the error ``e`` of the whole
prediction (a fixed-point iteration: those corrections change slowly with the joints).

Tables (CSV) use degrees and mm by default: ``q1..qn`` for poses; ``x, y, z`` and optional
``q1..qn`` (nominal solutions) for targets.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from .data import DatasetError
from .kinematics import forward_jacobian
from .model_file import CalibratedModel

ANGLE_SCALES = {"deg": np.pi / 180.0, "rad": 1.0}
LENGTH_SCALES = {"mm": 1.0, "m": 1000.0}


def _scale(table: dict, unit: str, name: str) -> float:
    if unit not in table:
        raise ValueError(f"{name}: expected one of {', '.join(table)}, got {unit!r}")
    return table[unit]


def read_table(text: str, n_joints: int, *, targets: bool, angle_unit: str = "deg",
               length_unit: str = "mm") -> tuple[np.ndarray | None, np.ndarray | None]:
    """Joints (N, nj) rad or None and points (N, 3) mm or None from CSV text.

    Poses (``targets=False``) need ``q1..qn``; targets need ``x, y, z`` and may give ``q1..qn``.
    Errors name the line and the column.
    """
    a, s = _scale(ANGLE_SCALES, angle_unit, "angle_unit"), _scale(LENGTH_SCALES, length_unit, "length_unit")
    lines = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip() and not line.startswith("#")]
    if not lines:
        raise DatasetError("the file is empty")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    qcols = [f"q{j + 1}" for j in range(n_joints)]
    has_q = all(c in header for c in qcols)
    has_xyz = all(c in header for c in "xyz")
    if targets and not has_xyz:
        raise DatasetError(f"header: targets need columns x, y, z (and optionally {', '.join(qcols)}); "
                           f"got {', '.join(header)}", line=lines[0][0])
    if not targets and not has_q:
        raise DatasetError(f"header: poses need columns {', '.join(qcols)}; got {', '.join(header)}",
                           line=lines[0][0])
    partial = [c for c in qcols if c in header]
    if targets and partial and not has_q:
        raise DatasetError(f"header: nominal solutions need all of {', '.join(qcols)}; got {', '.join(partial)}",
                           line=lines[0][0])
    wanted = (qcols if has_q else []) + (list("xyz") if targets else [])
    rows = []
    for k, (line_no, line) in enumerate(lines[1:]):
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) != len(header):
            raise DatasetError(f"expected {len(header)} cells, got {len(cells)}", row=k + 1, line=line_no)
        row = []
        for c in wanted:
            cell = cells[header.index(c)]
            try:
                value = float(cell)
            except ValueError:
                raise DatasetError(f"expected a number, got {cell!r}", row=k + 1, line=line_no, column=c) from None
            if not np.isfinite(value):
                raise DatasetError(f"must be a finite number, got {cell!r}", row=k + 1, line=line_no, column=c)
            row.append(value)
        rows.append(row)
    if not rows:
        raise DatasetError("the file has a header but no rows")
    data = np.array(rows)
    joints = data[:, :n_joints] * a if has_q else None
    with np.errstate(over="ignore"):
        points = data[:, -3:] * s if targets else None
    if points is not None and not np.all(np.isfinite(points)):
        raise DatasetError(f"a target is too large in {length_unit}", row=int(np.argwhere(~np.isfinite(points))[0, 0]) + 1)
    return joints, points


def _rounded(value: float, decimals: int) -> str:
    """The shortest text of ``value`` rounded to ``decimals`` places (no 29.999999999999996 for a
    30 typed in; -0.0 shown as 0.0)."""
    return repr(round(float(value), decimals) + 0.0)


def predict_table(model: CalibratedModel, joints: np.ndarray) -> str:
    """CSV ``q1..qn`` (deg, to 1e-9), ``x, y, z`` (mm, base frame, to 1e-6) of the calibrated tool points."""
    p = model.tool_positions(joints)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([f"q{j + 1}" for j in range(joints.shape[1])] + ["x", "y", "z"])
    for q, xyz in zip(np.degrees(joints), p):
        w.writerow([_rounded(v, 9) for v in q] + [_rounded(v, 6) for v in xyz])
    return out.getvalue()


@dataclass
class Compensation:
    """Joint commands for targets and what the calibrated model predicts they reach.

    Attributes
    ----------
    joints : ndarray (N, nj) rad
        Commands.
    start : ndarray (N, nj) rad
        Nominal solutions (or the zero pose) they started from.
    reached : ndarray (N, 3) mm
        Calibrated prediction of the tool point at ``joints`` (base frame).
    error : ndarray (N,) mm
        Remaining predicted error ``|target - reached|``.
    at_limit : ndarray (N,) bool
        A joint sits on its limit.
    iterations : int
        Iterations of the slowest target.
    """

    targets: np.ndarray
    start: np.ndarray
    joints: np.ndarray
    reached: np.ndarray
    error: np.ndarray
    at_limit: np.ndarray
    iterations: int
    prediction: str

    def to_csv(self) -> str:
        nj = self.joints.shape[1]
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(["x", "y", "z"] + [f"q{j + 1}" for j in range(nj)] +
                   [f"dq{j + 1}_deg" for j in range(nj)] + ["predicted_error_mm", "at_limit"])
        for t, q, q0, e, lim in zip(self.targets, np.degrees(self.joints), np.degrees(self.start),
                                    self.error, self.at_limit):
            w.writerow([repr(float(v)) for v in t] + [repr(float(v)) for v in q] +
                       [repr(float(v)) for v in q - q0] + [repr(float(e)), int(lim)])
        return out.getvalue()

    def to_dict(self) -> dict:
        return {"prediction": self.prediction, "iterations": self.iterations,
                "max_error_mm": float(self.error.max()), "rows": [
                    {"target": t.tolist(), "joints_deg": np.degrees(q).tolist(),
                     "change_deg": np.degrees(q - q0).tolist(), "predicted_error_mm": float(e),
                     "at_limit": bool(lim)}
                    for t, q, q0, e, lim in zip(self.targets, self.joints, self.start, self.error, self.at_limit)]}


def _joint_jacobian(model: CalibratedModel, joints: np.ndarray) -> np.ndarray:
    """d tool point / d q (N, 3, nj) of the calibrated geometry, analytic."""
    _, J, _ = forward_jacobian(model.geometry.chain, model.kinematics, joints, model.tool)
    cols = {joint: p for p, joint, _, _ in model.geometry.chain.steps if joint >= 0}
    return J[:, :, [cols[j] for j in range(len(cols))]]


def compensate(model: CalibratedModel, targets: np.ndarray, start: np.ndarray | None = None, *,
               damping: float = 1.0, max_iter: int = 100, tol: float = 1e-6,
               max_step: float = 0.2) -> Compensation:
    """Joint commands whose calibrated tool point reaches each target.

    Parameters
    ----------
    targets : ndarray (N, 3) mm, robot base frame
    start : ndarray (N, nj) rad, optional
        Nominal solutions; default the zero pose clipped to the limits.
    damping : float
        lambda of the damped least squares [mm] (default 1).
    max_iter, tol : int, float
        Stop when every remaining error is below ``tol`` mm.
    max_step : float
        Largest joint change per iteration [rad].
    """
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3 or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets: expected finite points of shape (N, 3), got {targets.shape}")
    nj = model.robot.n_joints
    lo, hi = model.robot.joint_limits.T
    q0 = np.clip(np.zeros((len(targets), nj)), lo, hi) if start is None else np.asarray(start, float)
    if q0.shape != (len(targets), nj):
        raise ValueError(f"start: expected shape ({len(targets)}, {nj}), got {q0.shape}")
    outside = np.argwhere((q0 < lo - 1e-9) | (q0 > hi + 1e-9))
    if len(outside):
        i, j = outside[0]
        raise ValueError(f"row {i + 1}, column q{j + 1}: nominal solution {np.degrees(q0[i, j]):.3f} deg is "
                         f"outside the joint limits [{np.degrees(lo[j]):.1f}, {np.degrees(hi[j]):.1f}]")
    q = q0.copy()
    lam2 = damping ** 2
    active = np.arange(len(targets))      # targets not yet within tol: only these are iterated
    it = 0
    while len(active) and it < max_iter:
        qa = q[active]
        e = targets[active] - model.tool_positions(qa)
        moving = np.linalg.norm(e, axis=1) >= tol
        active, qa, e = active[moving], qa[moving], e[moving]
        if not len(active):
            break
        it += 1
        J = _joint_jacobian(model, qa)
        A = J @ np.swapaxes(J, 1, 2) + lam2 * np.eye(3)
        dq = np.einsum("nij,ni->nj", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
        big = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, max_step / np.maximum(big, 1e-300))
        q[active] = np.clip(qa + dq, lo, hi)
    reached = model.tool_positions(q)
    error = np.linalg.norm(targets - reached, axis=1)
    at_limit = np.any((q <= lo + 1e-9) | (q >= hi - 1e-9), axis=1)
    return Compensation(targets, q0, q, reached, error, at_limit, it, model.tool_prediction)


__all__ = ["read_table", "predict_table", "compensate", "Compensation"]
