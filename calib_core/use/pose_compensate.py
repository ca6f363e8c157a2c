"""Full-pose compensation: joints whose calibrated tool frame (position AND orientation) is a target.

:func:`compensate_poses` is one batched damped-least-squares solve
(:func:`pose_solver.solve_poses`) on the calibrated model: the tool frame is the calibrated
flange frame at the corrected joints ``q + dq(q)`` (a method's joint correction: ``phys``'s
gravity compliance and harmonics, ``bp``'s network; zero for the others) times the tool
(``tcp``, 4x4 in the flange frame). What else a method predicts for its calibrated tool point
(a residual network) enters the position, carried to the TCP, as in :mod:`calib_core.use.compensate`:
``p(q) = flange(q + dq) tcp_t + [tool_positions(q) - flange(q + dq) tool]``, so that at the
model's own tool point the position is exactly ``tool_positions``. A model that predicts the
flange orientation itself (a pose model, or three or more targets: :attr:`CalibratedModel.flange_prediction`
'measured') gives the whole frame: ``R(q) = flange_poses(q) R_tcp`` and
``p(q) = tool_positions(q) + R_flange(q) (tcp_t - tool)``. ``target`` names the model's target
the TCP is measured against (``tool`` above; default the first). The Jacobian is the geometry's
at the corrected joints (analytic); the error is the whole model's.

This is the 6-DoF counterpart of ``compensate.compensate`` for robot programs;
:func:`compensate_frames` gives the same :class:`compensate.Compensation` (with the flags, the
nominal solutions from :func:`nominal_ik.solve_nominal` and the orientation error).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.frames import make_frames
from calib_core.models.kinematics import forward, forward_pose_jacobian
from calib_core.use.compensate import Compensation, check_start
from calib_core.use.model_file import CalibratedModel
from calib_core.use.nominal_ik import nominal_tool_frames, solve_nominal
from calib_core.use.pose_solver import PoseFunction, solve_poses


def default_tcp(model: CalibratedModel, target: str | None = None) -> np.ndarray:
    """The calibrated point of ``target`` (default the first) as a tool frame (4, 4) mm: the flange
    orientation, or a pose model's measured frame (its calibrated tool frame)."""
    return make_frames(model.geometry.tool_rotation, model.tools[model.target_index(target)])


def model_pose_function(model: CalibratedModel, tcp: np.ndarray, target: str | None = None) -> PoseFunction:
    """``pose(q) -> (R, p, J)`` of the calibrated tool frame ``flange(q + dq(q)) @ tcp`` (see the
    module docstring); ``dq`` is the predictor's joint correction where it has one (``phys``'s
    compliance and harmonics, ``bp``'s network), zero otherwise."""
    R_tcp, t_tcp = tcp[:3, :3], tcp[:3, 3]
    tool = model.tools[model.target_index(target)]
    predictor = model.predictor
    shift = getattr(predictor, "joint_errors", None)
    own = getattr(predictor, "model", None) if shift is not None else None
    chain = model.geometry.chain
    kin = own.values[:own.n_kin] if own is not None else model.kinematics
    corrected = not model.is_geometric and model.tool_prediction == "full"
    measured = corrected and model.flange_prediction == "measured"

    def pose(q):
        qc = q + shift(q) if shift is not None else q
        R, p, J = forward_pose_jacobian(chain, kin, qc, t_tcp)
        if measured:        # the model's own flange frame, at its point of the target
            R = model.flange_poses(q)[:, :3, :3]
            p = model.tool_positions(q, target=target) + R @ (t_tcp - tool)
        elif corrected:     # what the joint correction does not explain, carried to the TCP
            p = p + model.tool_positions(q, target=target) - forward(chain, kin, qc, tool)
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
                     orientation_scale: float = 200.0, max_iter: int = 200,
                     target: str | None = None) -> PoseCompensation:
    """Joints (N, nj) rad whose calibrated tool frame is each target frame (N, 4, 4) mm.

    Parameters
    ----------
    start : ndarray (N, nj) rad
        Nominal solutions of the targets (the branch the commands stay on).
    tcp : ndarray (4, 4), optional
        Tool frame in the flange frame (default :func:`default_tcp` of ``target``).
    damping, orientation_scale : float
        See :func:`pose_solver.solve_poses` (mm; mm per rad).
    target : str, optional
        The model's target the TCP is measured against (default the first).
    """
    targets = np.asarray(targets, dtype=float)
    start = np.asarray(start, dtype=float)
    nj = model.robot.n_joints
    if targets.ndim != 3 or targets.shape[1:] != (4, 4) or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets: expected finite frames of shape (N, 4, 4), got {targets.shape}")
    if start.shape != (len(targets), nj):
        raise ValueError(f"start: expected shape ({len(targets)}, {nj}), got {start.shape}")
    tcp = default_tcp(model, target) if tcp is None else np.asarray(tcp, dtype=float)
    limits = model.robot.joint_limits
    sol = solve_poses(model_pose_function(model, tcp, target), targets[:, :3, :3], targets[:, :3, 3], start, limits,
                      damping=damping, orientation_scale=orientation_scale, max_iter=max_iter, stall=50)
    lo, hi = limits.T
    at_limit = np.any((sol.joints <= lo + 1e-9) | (sol.joints >= hi - 1e-9), axis=1)
    return PoseCompensation(targets, start, sol.joints, sol.position_error, sol.rotation_error,
                            sol.converged, at_limit, sol.iterations)


def compensate_frames(model: CalibratedModel, frames: np.ndarray, start: np.ndarray | None = None, *,
                      target: str | None = None, start_pose: np.ndarray | None = None,
                      max_change_deg: float = 1.0, nominal_tolerance_mm: float = 3.0,
                      **solve_options) -> Compensation:
    """Joint commands whose calibrated tool frame (:func:`default_tcp` of ``target``) is each target
    frame (N, 4, 4) mm, base frame, with the flags of :class:`compensate.Compensation`.

    ``start`` (N, nj) rad: nominal solutions; default the nominal robot's
    (:func:`nominal_ik.solve_nominal` with this tool frame, nearest ``start_pose``; a frame it
    cannot reach starts from ``start_pose`` and is flagged ``nominal_miss``). ``solve_options``
    go to :func:`compensate_poses` (``damping``, ``orientation_scale``, ``max_iter``).
    """
    frames = np.asarray(frames, dtype=float)
    if frames.ndim != 3 or frames.shape[1:] != (4, 4) or not np.all(np.isfinite(frames)):
        raise ValueError(f"targets: expected finite frames of shape (N, 4, 4), got {frames.shape}")
    q0, start_pose = check_start(model, len(frames), start, start_pose)
    tcp = default_tcp(model, target)
    if target is None and len(model.targets) > 1:
        target = model.targets[0]                   # the default, named in the summary
    lo, hi = model.robot.joint_limits.T
    source = "given" if q0 is not None else "computed"
    if q0 is None:
        reference = np.clip(np.zeros(len(lo)) if start_pose is None else start_pose, lo, hi)
        nominal = solve_nominal(model.robot, tcp, frames, reference=reference)
        q0 = np.where(nominal.found[:, None], nominal.joints, reference)
    reached_nominal = nominal_tool_frames(model.robot, tcp, q0)
    nominal_error = np.linalg.norm(reached_nominal[:, :3, 3] - frames[:, :3, 3], axis=1)
    comp = compensate_poses(model, frames, q0, tcp=tcp, target=target, **solve_options)
    _, reached, _ = model_pose_function(model, tcp, target)(comp.joints)
    return Compensation(frames[:, :3, 3], q0, comp.joints, reached, comp.position_error, comp.at_limit,
                        comp.iterations, model.tool_prediction, nominal_error, source, max_change_deg,
                        nominal_tolerance_mm, model.in_region(comp.joints), None, target, frames[:, :3, :3],
                        np.degrees(comp.rotation_error))


__all__ = ["PoseCompensation", "compensate_poses", "compensate_frames", "model_pose_function", "default_tcp"]
