"""Batched damped least squares over joint angles for 6-DoF tool poses (position and orientation).

One solver for every pose problem: nominal inverse kinematics (:mod:`calib_core.use.nominal_ik`, from
many seeds at once) and full-pose compensation on a calibrated model
(:mod:`calib_core.use.pose_compensate`). A problem is a *pose function* ``pose(q) -> (R, p, J)``
(tool orientation (M, 3, 3), tool point (M, 3) mm and the 6 x nj Jacobian: rows 0-2 mm/rad,
rows 3-5 the angular velocity per joint rate, base frame) and targets. Each iteration is

    e  = [p_target - p(q) ; s * log(R_target R(q)^T)]          (mm; rad scaled by s mm/rad)
    dq = J_s^T (J_s J_s^T + lambda^2 I)^-1 e                    (J_s: J with rows 3-5 times s)

for all unsolved problems in one ``numpy.linalg.solve``; a step is shortened so that no joint
moves more than ``max_step`` and the joints are clipped to their limits. The error is always the
exact one of ``pose``, so a Jacobian that leaves out part of the model (a network's correction)
only slows convergence: the iteration is then a fixed point of the whole model.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

PoseFunction = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class PoseSolution:
    """Joints that put the tool on target poses, and what is left.

    Attributes
    ----------
    joints : ndarray (M, nj) rad
    position_error : ndarray (M,) mm
        ``|p_target - p(joints)|``.
    rotation_error : ndarray (M,) rad
        Angle of ``R_target R(joints)^T``.
    converged : ndarray (M,) bool
        Both errors under the tolerances.
    iterations : int
        Iterations of the slowest problem.
    """

    joints: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray
    converged: np.ndarray
    iterations: int


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (M, 3) rad of ``R_target R^T`` (base frame): the turn that takes R onto R_target."""
    return Rotation.from_matrix(R_target @ np.swapaxes(R, 1, 2)).as_rotvec()


def damped_step(J: np.ndarray, e: np.ndarray, lam2: np.ndarray, max_step: float) -> np.ndarray:
    """The damped least-squares joint step ``J^T (J J^T + lam2)^-1 e`` (M, nj) rad, shortened so
    that no joint moves more than ``max_step`` rad.

    ``J`` (M, k, nj) and ``e`` (M, k) in the error's units (mm), ``lam2`` (k, k) the damping
    ``lambda^2 I`` (mm^2)."""
    A = J @ np.swapaxes(J, 1, 2) + lam2
    dq = np.einsum("mij,mi->mj", J, np.linalg.solve(A, e[:, :, None])[:, :, 0])
    big = np.abs(dq).max(axis=1, keepdims=True)
    return dq * np.minimum(1.0, max_step / np.maximum(big, 1e-300))


def _errors(pose: PoseFunction, q, R_t, p_t, scale):
    R, p, J = pose(q)
    e = np.concatenate([p_t - p, scale * rotation_error(R_t, R)], axis=1)
    return e, J


def solve_poses(pose: PoseFunction, R_target: np.ndarray, p_target: np.ndarray, start: np.ndarray,
                limits: np.ndarray, *, damping: float = 0.5, orientation_scale: float = 200.0,
                max_iter: int = 60, tol_mm: float = 1e-6, tol_rad: float = 1e-9,
                max_step: float = 0.6, stall: int = 12) -> PoseSolution:
    """Joints (M, nj) whose tool pose reaches each target, from ``start``.

    Parameters
    ----------
    pose : callable
        ``pose(q (K, nj)) -> (R (K, 3, 3), p (K, 3) mm, J (K, 6, nj))``.
    R_target, p_target : ndarray (M, 3, 3), (M, 3) mm
        Target tool orientations and points (base frame).
    start : ndarray (M, nj) rad
        Where each problem starts (a nominal solution, a seed).
    limits : ndarray (nj, 2) rad
        Lower and upper joint limits; the joints are kept inside.
    damping : float
        lambda of the damped least squares [mm].
    orientation_scale : float
        Length [mm] that one radian of orientation error counts as (weights the two parts of e).
    tol_mm, tol_rad : float
        A problem is solved when both errors are below these.
    max_step : float
        Largest joint change per iteration [rad].
    stall : int
        A problem whose error has not fallen by 1 % in this many iterations is given up (a start
        caught at a joint limit or in a local minimum; it is reported as not converged).
    """
    R_target = np.asarray(R_target, dtype=float)
    p_target = np.asarray(p_target, dtype=float)
    q = np.array(start, dtype=float)
    lo, hi = np.asarray(limits, dtype=float).T
    q = np.clip(q, lo, hi)
    scale = np.array([1.0, 1.0, 1.0, orientation_scale, orientation_scale, orientation_scale])
    lam2 = damping ** 2 * np.eye(6)
    active = np.arange(len(q))
    best = np.full(len(q), np.inf)       # smallest scaled error so far, and iterations since
    since = np.zeros(len(q), dtype=int)
    it = 0
    while len(active) and it < max_iter:
        e, J = _errors(pose, q[active], R_target[active], p_target[active], orientation_scale)
        size = np.linalg.norm(e, axis=1)
        better = size < 0.99 * best[active]
        best[active] = np.where(better, size, best[active])
        since[active] = np.where(better, 0, since[active] + 1)
        moving = ((np.linalg.norm(e[:, :3], axis=1) >= tol_mm) |
                  (np.linalg.norm(e[:, 3:], axis=1) >= tol_rad * orientation_scale)) & (since[active] < stall)
        active, e, J = active[moving], e[moving], J[moving]
        if not len(active):
            break
        it += 1
        q[active] = np.clip(q[active] + damped_step(J * scale[None, :, None], e, lam2, max_step), lo, hi)
    R, p, _ = pose(q)
    dp = np.linalg.norm(p_target - p, axis=1)
    dr = np.linalg.norm(rotation_error(R_target, R), axis=1)
    return PoseSolution(q, dp, dr, (dp < tol_mm) & (dr < tol_rad), it)


__all__ = ["PoseSolution", "PoseFunction", "damped_step", "rotation_error", "solve_poses"]
