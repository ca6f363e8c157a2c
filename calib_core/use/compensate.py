"""Predict tool points and compensate targets with a calibrated model.

``compensate`` finds, per target point in the robot base frame, the joint command whose
calibrated prediction (:meth:`CalibratedModel.tool_positions`) reaches it, in two steps, each
damped least squares ``dq = J^T (J J^T + lambda^2 I)^-1 e`` over all targets in one batch with
the joints clipped to the robot's limits:

1. the nominal solution: given per target, or the nominal robot's inverse kinematics (nominal
   kinematics with the calibrated tool point, the TCP the targets are named for) from a start
   pose and from the seed poses (spread over the joint space) whose tool points are nearest the
   target; of the solutions that reach the target, the one nearest the start in joint space;
2. the calibrated correction from there. ``J`` is the calibrated geometry's analytic joint
   Jacobian; a method's non-geometric correction enters through the error ``e`` of the whole
   prediction (a fixed-point iteration: those corrections change slowly with the joints).

So the change reported is from the nominal solution, and each row says what to check: a change
above ``max_change_deg``, a nominal solution that misses its target on the nominal robot by more
than ``nominal_tolerance_mm``, a joint on its limit, a correction that did not converge, a command
outside the calibrated region (``out_of_region``: the calibration was not measured there).

With ``tool`` (3,) mm in the flange frame the targets are for another tool point than the
calibrated one: the prediction uses what transfers (:attr:`CalibratedModel.transfer`). With
``target`` (a multi-target model's target name) the targets are for that target's calibrated
point. Target tool frames (position and orientation) are :func:`pose_compensate.compensate_frames`'s,
which gives a :class:`Compensation` too, with the orientations and the orientation error.

Tables (CSV) use degrees and mm by default: ``q1..qn`` for poses; ``x, y, z`` and optional
``q1..qn`` (nominal solutions) for targets.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from calib_core.io.errors import DatasetError
from calib_core.io.table import read_number_table
from calib_core.io.units import UNIT_SCALES
from calib_core.models.kinematics import forward, forward_jacobian
from calib_core.models.measurement import CalibrationModel, joint_columns
from calib_core.use.model_file import CalibratedModel
from calib_core.use.orientation import QUATERNION, orientation_values
from calib_core.use.pose_solver import damped_step


def _scale(name: str, unit: str) -> float:
    """The factor from ``unit`` to rad or mm; ``name`` is 'angle_unit' or 'length_unit'."""
    table = UNIT_SCALES[name]
    if unit not in table:
        raise ValueError(f"{name}: expected one of {', '.join(table)}, got {unit!r}")
    return table[unit]


def read_table(text: str, n_joints: int, *, targets: bool, angle_unit: str = "deg",
               length_unit: str = "mm") -> tuple[np.ndarray | None, np.ndarray | None]:
    """Joints (N, nj) rad or None and points (N, 3) mm or None from CSV text.

    Poses (``targets=False``) need ``q1..qn``; targets need ``x, y, z`` and may give ``q1..qn``.
    Errors name the line and the column.
    """
    a, s = _scale("angle_unit", angle_unit), _scale("length_unit", length_unit)
    table = read_number_table(text)
    header = table.header
    qcols = [f"q{j + 1}" for j in range(n_joints)]
    has_q = table.has(qcols)
    has_xyz = table.has(list("xyz"))
    if targets and not has_xyz:
        raise DatasetError(f"header: targets need columns x, y, z (and optionally {', '.join(qcols)}); "
                           f"got {', '.join(header)}", line=table.header_line)
    if not targets and not has_q:
        raise DatasetError(f"header: poses need columns {', '.join(qcols)}; got {', '.join(header)}",
                           line=table.header_line)
    partial = [c for c in qcols if c in header]
    if targets and partial and not has_q:
        raise DatasetError(f"header: nominal solutions need all of {', '.join(qcols)}; got {', '.join(partial)}",
                           line=table.header_line)
    data = table.values((qcols if has_q else []) + (list("xyz") if targets else []))
    joints = data[:, :n_joints] * a if has_q else None
    with np.errstate(over="ignore"):
        points = data[:, -3:] * s if targets else None
    if points is not None and not np.all(np.isfinite(points)):
        raise DatasetError(f"a target is too large in {length_unit}", row=int(np.argwhere(~np.isfinite(points))[0, 0]) + 1)
    return joints, points


def rounded(value: float, decimals: int) -> str:
    """The shortest text of ``value`` rounded to ``decimals`` places (no 29.999999999999996 for a
    30 typed in; -0.0 shown as 0.0)."""
    return repr(round(float(value), decimals) + 0.0)


def predict_table(model: CalibratedModel, joints: np.ndarray, tool=None) -> str:
    """CSV ``q1..qn`` (deg, to 1e-9), ``x, y, z`` (mm, base frame, to 1e-6) of the calibrated tool
    points (of ``tool`` (3,) mm when given), and ``in_region`` (1/0; empty for a file without its region)."""
    p = model.tool_positions(joints, tool)
    inside = model.in_region(joints)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([f"q{j + 1}" for j in range(joints.shape[1])] + ["x", "y", "z", "in_region"])
    for i, (q, xyz) in enumerate(zip(np.degrees(joints), p)):
        w.writerow([rounded(v, 9) for v in q] + [rounded(v, 6) for v in xyz] +
                   ["" if inside is None else int(inside[i])])
    return out.getvalue()


FLAGS = ("large_change", "nominal_miss", "at_limit", "not_converged", "out_of_region")
CONVERGED_MM = 0.01          # a remaining predicted error above this is no convergence
CONVERGED_DEG = 1e-4         # a remaining predicted orientation error above this is no convergence


@dataclass
class Compensation:
    """Joint commands for targets and what the calibrated model predicts they reach.

    Attributes
    ----------
    targets : ndarray (N, 3) mm
    start : ndarray (N, nj) rad
        Nominal solutions the correction started from (given, or the nominal inverse kinematics).
    joints : ndarray (N, nj) rad
        Commands.
    reached : ndarray (N, 3) mm
        Calibrated prediction of the tool point at ``joints`` (base frame).
    error : ndarray (N,) mm
        Remaining predicted error ``|target - reached|``.
    at_limit : ndarray (N,) bool
        A joint sits on its limit.
    iterations : int
        Iterations of the slowest target (calibrated correction).
    prediction : str
        'full' or 'geometric' (see :attr:`CalibratedModel.tool_prediction`).
    nominal_error : ndarray (N,) mm
        How far the nominal robot's tool point at ``start`` is from the target.
    nominal_source : str
        'given' or 'computed' (nominal inverse kinematics).
    max_change_deg, nominal_tolerance_mm : float
        The thresholds of the flags.
    in_region : ndarray (N,) bool or None
        The command lies inside the calibrated region (None: the model file has no region).
    tool : ndarray (3,) mm or None
        Another tool point the targets are for (None: the calibrated one).
    target : str or None
        The model's target the TCP is (None: the first, or the only one).
    orientations : ndarray (N, 3, 3) or None
        Wanted tool orientations of target frames (base frame); None for point targets.
    orientation_error : ndarray (N,) deg or None
        Remaining predicted orientation error of target frames.
    """

    targets: np.ndarray
    start: np.ndarray
    joints: np.ndarray
    reached: np.ndarray
    error: np.ndarray
    at_limit: np.ndarray
    iterations: int
    prediction: str
    nominal_error: np.ndarray
    nominal_source: str
    max_change_deg: float = 1.0
    nominal_tolerance_mm: float = 3.0
    in_region: np.ndarray | None = None
    tool: np.ndarray | None = None
    target: str | None = None
    orientations: np.ndarray | None = None
    orientation_error: np.ndarray | None = None

    @property
    def change_deg(self) -> np.ndarray:
        """Command minus nominal solution (N, nj), deg."""
        return np.degrees(self.joints - self.start)

    @property
    def flags(self) -> dict[str, np.ndarray]:
        """Per flag of :data:`FLAGS`, a (N,) bool array."""
        return {"large_change": np.abs(self.change_deg).max(axis=1) > self.max_change_deg,
                "nominal_miss": self.nominal_error > self.nominal_tolerance_mm,
                "at_limit": self.at_limit, "not_converged": ~(self.error <= CONVERGED_MM) | (
                    False if self.orientation_error is None else ~(self.orientation_error <= CONVERGED_DEG)),
                "out_of_region": np.zeros(len(self.targets), bool) if self.in_region is None else ~self.in_region}

    def row_flags(self) -> list[list[str]]:
        flags = self.flags
        return [[f for f in FLAGS if flags[f][i]] for i in range(len(self.targets))]

    def summary(self) -> dict:
        """Counts per flag, the thresholds and where the nominal solutions came from."""
        return {"n_targets": len(self.targets), **{f: int(v.sum()) for f, v in self.flags.items()},
                "max_change_deg": self.max_change_deg, "nominal_tolerance_mm": self.nominal_tolerance_mm,
                "converged_mm": CONVERGED_MM, "nominal": self.nominal_source,
                "region_known": self.in_region is not None,
                "tool": None if self.tool is None else self.tool.tolist(), "target": self.target,
                "frames": self.orientations is not None,
                **({} if self.orientation_error is None else
                   {"converged_deg": CONVERGED_DEG, "max_orientation_error_deg": float(self.orientation_error.max())})}

    def summary_line(self) -> str:
        """One line for a terminal: targets, iterations, largest error, the flag counts."""
        s = self.summary()
        turn = "" if self.orientation_error is None else f" and {float(self.orientation_error.max()):.3g} deg"
        tcp = "" if self.target is None else f" for {self.target}'s point"
        return (f"{s['n_targets']} {'target frames' if s['frames'] else 'targets'}{tcp} ({s['nominal']} nominal solutions), "
                f"{self.iterations} iterations, largest predicted error {float(self.error.max()):.3g} mm{turn}; "
                f"{s['large_change']} change more than "
                f"{self.max_change_deg:g} deg, {s['nominal_miss']} nominal solutions miss their target by more "
                f"than {self.nominal_tolerance_mm:g} mm, {s['at_limit']} at a joint limit, {s['not_converged']} "
                f"not converged (remaining error above {CONVERGED_MM:g} mm"
                + ("" if self.orientation_error is None else f" or {CONVERGED_DEG:g} deg") + "), "
                + (f"{s['out_of_region']} outside the calibrated region" if s["region_known"]
                   else "calibrated region unknown (older model file)"))

    def to_csv(self) -> str:
        """CSV: the target (``x, y, z``, and ``qw, qx, qy, qz`` for frames), the command ``q1..qn``
        (deg), its change ``dq1_deg..``, ``predicted_error_mm`` (and ``predicted_orientation_error_deg``
        for frames), ``at_limit``, ``nominal_error_mm`` and the ``flags`` (``;``-separated)."""
        nj, frames = self.joints.shape[1], self.orientations is not None
        quaternions = orientation_values(self.orientations)[:, :4] if frames else np.zeros((len(self.targets), 0))
        turns = [[repr(float(v))] for v in self.orientation_error] if frames else [[]] * len(self.targets)
        out = io.StringIO()
        w = csv.writer(out, lineterminator="\n")
        w.writerow(["x", "y", "z"] + (list(QUATERNION) if frames else []) + [f"q{j + 1}" for j in range(nj)] +
                   [f"dq{j + 1}_deg" for j in range(nj)] + ["predicted_error_mm"] +
                   (["predicted_orientation_error_deg"] if frames else []) +
                   ["at_limit", "nominal_error_mm", "flags"])
        for t, quat, q, dq, e, turn, lim, en, flags in zip(self.targets, quaternions, np.degrees(self.joints),
                                                           self.change_deg, self.error, turns, self.at_limit,
                                                           self.nominal_error, self.row_flags()):
            w.writerow([repr(float(v)) for v in t] + [repr(float(v)) for v in quat] + [repr(float(v)) for v in q] +
                       [repr(float(v)) for v in dq] + [repr(float(e))] + turn +
                       [int(lim), repr(float(en)), ";".join(flags)])
        return out.getvalue()

    def to_dict(self) -> dict:
        """The rows (``target`` mm; for frames ``orientation`` as ``[qw, qx, qy, qz]`` and
        ``predicted_orientation_error_deg``), the summary and the largest errors."""
        rows = [{"target": t.tolist(), "joints_deg": np.degrees(q).tolist(),
                 "nominal_deg": np.degrees(q0).tolist(), "change_deg": dq.tolist(),
                 "predicted_error_mm": float(e), "nominal_error_mm": float(en), "at_limit": bool(lim),
                 "flags": flags}
                for t, q, q0, dq, e, en, lim, flags in zip(self.targets, self.joints, self.start, self.change_deg,
                                                           self.error, self.nominal_error, self.at_limit,
                                                           self.row_flags())]
        if self.orientations is not None:
            for row, quat, turn in zip(rows, orientation_values(self.orientations)[:, :4], self.orientation_error):
                row.update(orientation=quat.tolist(), predicted_orientation_error_deg=float(turn))
        return {"prediction": self.prediction, "iterations": self.iterations,
                "max_error_mm": float(self.error.max()), "summary": self.summary(), "rows": rows}


def _joint_jacobian(geometry: CalibrationModel, kin: np.ndarray, tool: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """d tool point / d q (N, 3, nj) of ``geometry``'s chain with kinematics ``kin`` and ``tool`` (3,) mm,
    analytic."""
    _, J, _ = forward_jacobian(geometry.chain, kin, joints, tool)
    return J[:, :, joint_columns(geometry)]


def _dls(points, jacobian, targets, q0, lo, hi, *, damping, max_iter, tol, max_step):
    """Damped least squares from q0 (N, nj) to joints whose ``points(q)`` (N, 3) reach ``targets``.

    Only the targets not yet within ``tol`` mm are iterated; returns joints, errors (N,) mm and
    the iterations of the slowest target.
    """
    q = q0.copy()
    lam2 = damping ** 2 * np.eye(3)
    active = np.arange(len(targets))
    it = 0
    while len(active) and it < max_iter:
        qa = q[active]
        e = targets[active] - points(qa)
        moving = np.linalg.norm(e, axis=1) >= tol
        active, qa, e = active[moving], qa[moving], e[moving]
        if not len(active):
            break
        it += 1
        q[active] = np.clip(qa + damped_step(jacobian(qa), e, lam2, max_step), lo, hi)
    return q, np.linalg.norm(targets - points(q), axis=1), it


N_SEEDS = 64        # seed poses spread over the joint space (90 % of each range)
N_NEAREST = 4       # of them, the ones whose nominal tool points are nearest a target are tried
CHUNK = 5000        # targets solved together by the nominal inverse kinematics


def nominal_solutions(model: CalibratedModel, targets: np.ndarray, start_pose: np.ndarray | None = None, *,
                      damping: float = 1.0, max_iter: int = 300, tol: float = 1e-6,
                      max_step: float = 0.2, tool=None) -> tuple[np.ndarray, np.ndarray]:
    """Nominal inverse kinematics: joints (N, nj) rad and their nominal errors (N,) mm.

    The nominal robot is the robot file's kinematics with the calibrated tool point. Each target
    is solved from ``start_pose`` (nj,) rad (default the zero pose within the limits) and from
    the :data:`N_NEAREST` of :data:`N_SEEDS` fixed seed poses whose nominal tool points are
    nearest it; the solution within ``tol`` nearest the start (joint space) is kept, else the
    one nearest the target. ``tool`` (3,) mm: another tool point than the calibrated one.
    """
    nj = model.robot.n_joints
    lo, hi = model.robot.joint_limits.T
    chain, tool = model.geometry.chain, model.tool if tool is None else np.asarray(tool, dtype=float)
    kin = model.geometry.params.nominal[:model.geometry.n_kin]
    ref = np.clip(np.zeros(nj) if start_pose is None else np.asarray(start_pose, float), lo, hi)
    mid, half = (lo + hi) / 2, np.minimum((hi - lo) / 2, np.pi) * 0.9
    seeds = np.random.default_rng(0).uniform(mid - half, mid + half, size=(N_SEEDS, nj))
    seed_points = forward(chain, kin, seeds, tool)
    if len(targets) > CHUNK:          # bounded memory: (N_NEAREST + 1) problems per target
        parts = [nominal_solutions(model, targets[i:i + CHUNK], start_pose, damping=damping, max_iter=max_iter,
                                   tol=tol, max_step=max_step, tool=tool) for i in range(0, len(targets), CHUNK)]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    nearest = np.argsort(np.linalg.norm(targets[:, None, :] - seed_points[None], axis=2), axis=1)[:, :N_NEAREST]
    starts = np.concatenate([np.broadcast_to(ref, (len(targets), 1, nj)), seeds[nearest]], axis=1)
    k = starts.shape[1]
    q, err, _ = _dls(lambda x: forward(chain, kin, x, tool), lambda x: _joint_jacobian(model.geometry, kin, tool, x),
                     np.repeat(targets, k, axis=0), starts.reshape(-1, nj), lo, hi, damping=damping,
                     max_iter=max_iter, tol=tol, max_step=max_step)
    q, err = q.reshape(len(targets), k, nj), err.reshape(len(targets), k)
    distance = np.linalg.norm(q - ref, axis=2)
    score = np.where(err <= 1e3 * tol, distance, np.inf)
    pick = np.where(np.isfinite(score).any(axis=1), np.argmin(score, axis=1), np.argmin(err, axis=1))
    rows = np.arange(len(targets))
    return q[rows, pick], err[rows, pick]


def nominal_errors(model: CalibratedModel, targets: np.ndarray, joints: np.ndarray, tool=None) -> np.ndarray:
    """|nominal robot's tool point at joints - target| (N,) mm (nominal kinematics, the calibrated
    tool or ``tool``)."""
    kin = model.geometry.params.nominal[:model.geometry.n_kin]
    tool = model.tool if tool is None else tool
    return np.linalg.norm(forward(model.geometry.chain, kin, joints, tool) - targets, axis=1)


def check_start(model: CalibratedModel, n_targets: int, start, start_pose) -> tuple:
    """The nominal solutions ``start`` (n_targets, nj) rad and the ``start_pose`` (nj,) rad checked
    (each may be None); ValueError naming the row and the joint outside the limits."""
    nj = model.robot.n_joints
    lo, hi = model.robot.joint_limits.T
    if start_pose is not None:
        start_pose = np.asarray(start_pose, float)
        if start_pose.shape != (nj,) or not np.all(np.isfinite(start_pose)):
            raise ValueError(f"start_pose: expected {nj} finite joint angles, got shape {start_pose.shape}")
        bad = np.flatnonzero((start_pose < lo - 1e-9) | (start_pose > hi + 1e-9))
        if len(bad):
            j = bad[0]
            raise ValueError(f"start_pose, q{j + 1}: {np.degrees(start_pose[j]):.3f} deg is outside the joint limits "
                             f"[{np.degrees(lo[j]):.1f}, {np.degrees(hi[j]):.1f}]")
    if start is None:
        return None, start_pose
    q0 = np.asarray(start, float)
    if q0.shape != (n_targets, nj):
        raise ValueError(f"start: expected shape ({n_targets}, {nj}), got {q0.shape}")
    outside = np.argwhere((q0 < lo - 1e-9) | (q0 > hi + 1e-9))
    if len(outside):
        i, j = outside[0]
        raise ValueError(f"row {i + 1}, column q{j + 1}: nominal solution {np.degrees(q0[i, j]):.3f} deg is "
                         f"outside the joint limits [{np.degrees(lo[j]):.1f}, {np.degrees(hi[j]):.1f}]")
    return q0, start_pose


def compensate(model: CalibratedModel, targets: np.ndarray, start: np.ndarray | None = None, *,
               start_pose: np.ndarray | None = None, damping: float = 1.0, max_iter: int = 100,
               tol: float = 1e-6, max_step: float = 0.2, max_change_deg: float = 1.0,
               nominal_tolerance_mm: float = 3.0, tool=None, target: str | None = None) -> Compensation:
    """Joint commands whose calibrated tool point reaches each target.

    Parameters
    ----------
    targets : ndarray (N, 3) mm, robot base frame
    start : ndarray (N, nj) rad, optional
        Nominal solutions; default :func:`nominal_solutions`.
    start_pose : ndarray (nj,) rad, optional
        Where the nominal inverse kinematics starts and which solution it prefers (default the
        zero pose); only without ``start``.
    damping : float
        lambda of the damped least squares [mm] (default 1).
    max_iter, tol : int, float
        Stop when every remaining error is below ``tol`` mm.
    max_step : float
        Largest joint change per iteration [rad].
    max_change_deg, nominal_tolerance_mm : float
        Thresholds of the ``large_change`` and ``nominal_miss`` flags.
    tool : array-like (3,) mm, optional
        The targets are for this tool point (flange frame) instead of the calibrated one; the
        prediction then uses what transfers (:attr:`CalibratedModel.transfer`).
    target : str, optional
        The targets are for this target's calibrated point (a multi-target model's name; default
        the first, which the result's ``target`` then names); not with ``tool``.
    """
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3 or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets: expected finite points of shape (N, 3), got {targets.shape}")
    lo, hi = model.robot.joint_limits.T
    q0, start_pose = check_start(model, len(targets), start, start_pose)
    if tool is not None:
        tool = np.asarray(tool, dtype=float)
        if tool.shape != (3,) or not np.all(np.isfinite(tool)):
            raise ValueError(f"tool: expected three finite numbers (mm, flange frame), got {tool!r}")
        if target is not None:
            raise ValueError("tool: give another tool point or a target of the model, not both")
    point = model.tools[model.target_index(target)] if tool is None else tool      # the TCP, flange frame
    if tool is None and target is None and len(model.targets) > 1:
        target = model.targets[0]                   # the default, named in the summary
    if q0 is None:
        q0, nominal_error = nominal_solutions(model, targets, start_pose, damping=damping, tool=point)
        source = "computed"
    else:
        nominal_error, source = nominal_errors(model, targets, q0, point), "given"
    q, error, it = _dls(lambda x: model.tool_positions(x, tool, target),
                        lambda x: _joint_jacobian(model.geometry, model.kinematics, point, x), targets,
                        q0, lo, hi, damping=damping, max_iter=max_iter, tol=tol, max_step=max_step)
    at_limit = np.any((q <= lo + 1e-9) | (q >= hi - 1e-9), axis=1)
    return Compensation(targets, q0, q, model.tool_positions(q, tool, target), error, at_limit, it,
                        model.tool_prediction, nominal_error, source, max_change_deg, nominal_tolerance_mm,
                        model.in_region(q), tool, target)


__all__ = ["read_table", "predict_table", "compensate", "nominal_solutions", "nominal_errors", "Compensation",
           "FLAGS", "CONVERGED_MM", "CONVERGED_DEG", "rounded", "check_start"]
