"""Random measurement poses of a robot: joint bounds, the feasibility of a pose (tool point above
the floor, cable length in range) and uniform sampling of feasible poses; shared by the
simulation and the planner."""
from __future__ import annotations

import numpy as np

from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.robots import RobotModel


def pose_bounds(robot: RobotModel, limit_share: float = 0.9) -> np.ndarray:
    """Joint bounds (2, nj) rad: ``limit_share`` of each joint's range, the last joint within +-180 deg."""
    lo, hi = robot.joint_limits.T * limit_share
    lo[-1], hi[-1] = max(lo[-1], -np.pi), min(hi[-1], np.pi)
    return np.array([lo, hi])


def feasible(robot: RobotModel, q: np.ndarray, tool, min_height: float, anchor=None,
             cable_range=None) -> np.ndarray:
    """Which poses q (N, nj) rad put the nominal tool point (3,), or every one of several (K, 3),
    above ``min_height`` (mm, base z) and, with an ``anchor``, the (first) tool point's cable
    length inside ``cable_range`` (mm): bool (N,)."""
    tools = np.asarray(tool, dtype=float).reshape(-1, 3)
    _, p = forward_tools(Chain.from_robot(robot), robot.parameter_vector, q, tools)    # (N, K, 3)
    ok = np.all(p[:, :, 2] > min_height, axis=1)
    if anchor is not None:
        L = np.linalg.norm(p[:, 0] - np.asarray(anchor, dtype=float), axis=1)
        ok &= (L > cable_range[0]) & (L < cable_range[1])
    return ok


def sample_poses(robot: RobotModel, n: int, rng: np.random.Generator, tool, min_height: float,
                 anchor=None, cable_range=None, limit_share: float = 0.9) -> np.ndarray:
    """``n`` uniform poses (n, nj) rad inside :func:`pose_bounds` that are :func:`feasible`
    (``tool``: a point (3,) or several (K, 3), mm in the flange frame)."""
    lo, hi = pose_bounds(robot, limit_share)
    poses = np.empty((0, robot.n_joints))
    for _ in range(1000):
        if len(poses) >= n:
            break
        q = rng.uniform(lo, hi, size=(4 * n, robot.n_joints))
        poses = np.vstack([poses, q[feasible(robot, q, tool, min_height, anchor, cable_range)]])
    if len(poses) < n:
        raise ValueError("no poses satisfy the floor height and cable range: check --floor, "
                         "--anchor and --cable-range")
    return poses[:n]
