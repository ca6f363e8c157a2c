"""Full-pose compensation: joints whose calibrated tool frame (position AND orientation) is a target.

:func:`compensate_poses` is one batched damped-least-squares solve
(:func:`pose_solver.solve_poses`) on the calibrated model: the tool frame is the calibrated
flange frame at the corrected joints ``q + dq(q)`` (a method's joint correction: ``phys``'s
gravity compliance and harmonics, ``bp``'s network; zero for the others) times the tool
(``tcp``, 4x4 in the flange frame). What else a method predicts for its calibrated tool point
(a residual network) enters the position, carried to the TCP, as in :mod:`calib_core.use.compensate`:
``p(q) = flange(q + dq) tcp_t + [tool_positions(q) - flange(q + dq) tool]``, so that at the
model's own tool point the position is exactly ``tool_positions``. Orientation has no other
correction (a model file has no non-geometric orientation part). The Jacobian is the
geometry's at the corrected joints (analytic); the error is the whole model's.

This is the 6-DoF counterpart of ``compensate.compensate`` for robot programs, and the place a
multi-target or pose-measurement model plugs in: a model that predicts orientation too only has
to give its own pose function.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.frames import make_frames
from calib_core.models.kinematics import forward, forward_pose_jacobian
from calib_core.use.model_file import CalibratedModel
from calib_core.use.pose_solver import PoseFunction, solve_poses


def default_tcp(model: CalibratedModel) -> np.ndarray:
    """The model's calibrated tool point as a tool frame (4, 4): flange orientation, mm."""
    return make_frames(np.eye(3), model.tool)


def model_pose_function(model: CalibratedModel, tcp: np.ndarray) -> PoseFunction:
    """``pose(q) -> (R, p, J)`` of the calibrated tool frame ``flange(q + dq(q)) @ tcp`` (see the
    module docstring); ``dq`` is the predictor's joint correction where it has one (``phys``'s
    compliance and harmonics, ``bp``'s network), zero otherwise."""
    R_tcp, t_tcp = tcp[:3, :3], tcp[:3, 3]
    predictor = model.predictor
    shift = getattr(predictor, "joint_errors", None)
    own = getattr(predictor, "model", None) if shift is not None else None
    chain = model.geometry.chain
    kin = own.values[:own.n_kin] if own is not None else model.kinematics
    corrected = not model.is_geometric and model.tool_prediction == "full"

    def pose(q):
        qc = q + shift(q) if shift is not None else q
        R, p, J = forward_pose_jacobian(chain, kin, qc, t_tcp)
        if corrected:       # what the joint correction does not explain, carried to the TCP
            p = p + model.tool_positions(q) - forward(chain, kin, qc, model.tool)
        return R @ R_tcp, p, J
    return pose


@dataclass
class PoseCompensation:
    """Joint commands for target tool frames and what the calibrated model says they reach.

    Attributes
    ----------
    targets : ndarray (N, 4, 4) mm
        Wanted tool frames (robot base frame).
    start, joints : ndarray (N, nj) rad
        Nominal solutions the solve started from; the commands.
    position_error, rotation_error : ndarray (N,) mm, rad
        What the calibrated model still predicts between target and reached frame.
    converged : ndarray (N,) bool
    at_limit : ndarray (N,) bool
        A joint sits on its limit.
    iterations : int
    """

    targets: np.ndarray
    start: np.ndarray
    joints: np.ndarray
    position_error: np.ndarray
    rotation_error: np.ndarray
    converged: np.ndarray
    at_limit: np.ndarray
    iterations: int


def compensate_poses(model: CalibratedModel, targets: np.ndarray, start: np.ndarray, *,
                     tcp: np.ndarray | None = None, damping: float = 0.5,
                     orientation_scale: float = 200.0, max_iter: int = 200) -> PoseCompensation:
    """Joints (N, nj) rad whose calibrated tool frame is each target frame (N, 4, 4) mm.

    Parameters
    ----------
    start : ndarray (N, nj) rad
        Nominal solutions of the targets (the branch the commands stay on).
    tcp : ndarray (4, 4), optional
        Tool frame in the flange frame (default :func:`default_tcp`).
    damping, orientation_scale : float
        See :func:`pose_solver.solve_poses` (mm; mm per rad).
    """
    targets = np.asarray(targets, dtype=float)
    start = np.asarray(start, dtype=float)
    nj = model.robot.n_joints
    if targets.ndim != 3 or targets.shape[1:] != (4, 4) or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets: expected finite frames of shape (N, 4, 4), got {targets.shape}")
    if start.shape != (len(targets), nj):
        raise ValueError(f"start: expected shape ({len(targets)}, {nj}), got {start.shape}")
    tcp = default_tcp(model) if tcp is None else np.asarray(tcp, dtype=float)
    limits = model.robot.joint_limits
    sol = solve_poses(model_pose_function(model, tcp), targets[:, :3, :3], targets[:, :3, 3], start, limits,
                      damping=damping, orientation_scale=orientation_scale, max_iter=max_iter, stall=50)
    lo, hi = limits.T
    at_limit = np.any((sol.joints <= lo + 1e-9) | (sol.joints >= hi - 1e-9), axis=1)
    return PoseCompensation(targets, start, sol.joints, sol.position_error, sol.rotation_error,
                            sol.converged, at_limit, sol.iterations)


__all__ = ["PoseCompensation", "compensate_poses", "model_pose_function", "default_tcp"]
