"""Batched forward kinematics and the analytic parameter Jacobian (mm, rad).

Each joint is a chain of elementary transforms (see :mod:`calib_core.models.robots`).
A frame is carried as its three axis columns ``X, Y, Z`` and origin ``o``,
each of shape ``(..., 3)``, so a rotation about one axis touches two columns
and a translation adds one column: no 4x4 products on the hot path.

Leading dimensions broadcast: kinematic vectors of shape ``(P, n_kin)`` and
joints of shape ``(N, n_joints)`` give tool points of shape ``(P, N, 3)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.robots import JOINT_FIELDS, RobotModel

# Elementary transform sequence per joint: (field, kind, axis).
_DH_CHAIN = (("theta", "R", 2), ("d", "T", 2), ("a", "T", 0), ("alpha", "R", 0), ("beta", "R", 1))
_MDH_CHAIN = (("alpha", "R", 0), ("a", "T", 0), ("beta", "R", 1), ("theta", "R", 2), ("d", "T", 2))
# Rotation about axis k mixes columns (i, j): i' = c i + s j, j' = -s i + c j.
_ROT_COLUMNS = {0: (1, 2), 1: (2, 0), 2: (0, 1)}


@dataclass(frozen=True)
class Chain:
    """A robot's elementary-transform program.

    Attributes
    ----------
    steps : tuple of (param_index, joint_index or -1, kind 'R'|'T', axis 0..2)
        ``joint_index`` >= 0 adds that joint's angle to the parameter (theta).
    n_params : int
    """

    steps: tuple
    n_params: int

    @classmethod
    def from_robot(cls, robot: RobotModel) -> "Chain":
        index = {jf: i for i, jf in enumerate(robot.parameter_index)}
        template = _DH_CHAIN if robot.convention == "dh" else _MDH_CHAIN
        steps = []
        for j in range(robot.n_joints):
            for f, kind, axis in template:
                if (j, f) in index:
                    steps.append((index[(j, f)], j if f == "theta" else -1, kind, axis))
        return cls(tuple(steps), len(index))


def _rotate(cols: list, axis: int, angle: np.ndarray) -> list:
    c = np.cos(angle)[..., None]
    s = np.sin(angle)[..., None]
    i, j = _ROT_COLUMNS[axis]
    out = list(cols)
    out[i] = c * cols[i] + s * cols[j]
    out[j] = c * cols[j] - s * cols[i]
    return out


def _run(chain: Chain, kin: np.ndarray, joints: np.ndarray, record: bool):
    """Walk the chain; returns frame columns, origin and, if asked, per-step axes/origins.

    With ``record`` (one parameter set), frames start at full shape (N, 3) so that the
    recorded axes and origins stack into (steps, N, 3) arrays without broadcasting.
    """
    kin = np.asarray(kin, dtype=float)
    joints = np.asarray(joints, dtype=float)
    start = (len(joints), 3) if record else (3,)
    cols = [np.broadcast_to(np.eye(3)[k], start).copy() for k in range(3)]
    origin = np.zeros(start)
    axes, origins = [], []
    for p_index, joint, kind, axis in chain.steps:
        value = kin[..., p_index, None]  # (..., 1) against the N poses
        if joint >= 0:
            value = value + joints[..., joint]
        if record:
            axes.append(cols[axis])
            origins.append(origin)
        if kind == "R":
            cols = _rotate(cols, axis, value)
        else:
            origin = origin + value[..., None] * cols[axis]
    return cols, origin, axes, origins


def _tool_point(cols, origin, tool):
    tool = np.asarray(tool, dtype=float)
    t = tool[..., None, :] if tool.ndim > 1 else tool
    return origin + t[..., 0:1] * cols[0] + t[..., 1:2] * cols[1] + t[..., 2:3] * cols[2]


def forward(chain: Chain, kin: np.ndarray, joints: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """Tool points in the base frame.

    Parameters
    ----------
    kin : ndarray, shape (n_kin,) or (P, n_kin)
    joints : ndarray, shape (N, n_joints), rad
    tool : ndarray, shape (3,) or (P, 3), flange frame [mm]

    Returns
    -------
    ndarray, shape (N, 3) or (P, N, 3), mm
    """
    cols, origin, _, _ = _run(chain, kin, joints, record=False)
    return _tool_point(cols, origin, tool)


def forward_frames(chain: Chain, kin: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Flange poses as homogeneous matrices, shape (..., N, 4, 4), mm."""
    cols, origin, _, _ = _run(chain, kin, joints, record=False)
    shape = np.broadcast_shapes(cols[0].shape, origin.shape)
    T = np.zeros(shape[:-1] + (4, 4))
    for k in range(3):
        T[..., :3, k] = cols[k]
    T[..., :3, 3] = origin
    T[..., 3, 3] = 1.0
    return T


def forward_jacobian(chain: Chain, kin: np.ndarray, joints: np.ndarray, tool: np.ndarray):
    """Tool points and their analytic derivatives, for one parameter set.

    Parameters
    ----------
    kin : ndarray, shape (n_kin,)
    joints : ndarray, shape (N, n_joints), rad
    tool : ndarray, shape (3,), flange frame [mm]

    Returns
    -------
    p : ndarray, shape (N, 3), mm
    J_kin : ndarray, shape (N, 3, n_kin)
        d p / d kin (mm per mm or mm per rad). The theta column of a joint is
        also the derivative with respect to that joint's angle.
    R_flange : ndarray, shape (N, 3, 3)
        Flange orientation; d p / d tool = R_flange.
    """
    p, J, R, _ = forward_tools_jacobian(chain, kin, joints, np.asarray(tool, dtype=float)[None])
    return p[:, 0], J[:, 0], R


def forward_tools(chain: Chain, kin: np.ndarray, joints: np.ndarray, tools: np.ndarray):
    """Flange orientations and several tool points in the base frame.

    kin (n_kin,) or (P, n_kin); joints (N, n_joints) rad; tools (K, 3) or (P, K, 3) mm in the
    flange frame -> R (..., N, 3, 3) and points (..., N, K, 3) mm.
    """
    cols, origin, _, _ = _run(chain, kin, joints, record=False)
    R = np.stack(np.broadcast_arrays(*cols), axis=-1)
    tools = np.asarray(tools, dtype=float)
    points = [_tool_point(cols, origin, tools[..., k, :]) for k in range(tools.shape[-2])]   # forward's arithmetic
    return R, np.stack(np.broadcast_arrays(*points), axis=-2)


def forward_tools_jacobian(chain: Chain, kin: np.ndarray, joints: np.ndarray, tools: np.ndarray):
    """Several tool points, their analytic derivatives and the flange's angular ones, one parameter set.

    Parameters
    ----------
    kin : ndarray, shape (n_kin,)
    joints : ndarray, shape (N, n_joints), rad
    tools : ndarray, shape (K, 3), flange frame [mm]

    Returns
    -------
    p : ndarray, shape (N, K, 3), mm
    J_kin : ndarray, shape (N, K, 3, n_kin)
        d p / d kin (mm per mm or mm per rad).
    R_flange : ndarray, shape (N, 3, 3)
        Flange orientation; d p_k / d tool_k = R_flange.
    W_kin : ndarray, shape (N, 3, n_kin)
        The flange's rotation per unit of each parameter (rad per rad, 0 for lengths), base frame:
        ``dR_flange = [W_kin[:, :, i]]x R_flange d kin_i``.
    """
    cols, origin, axes, origins = _run(chain, kin, joints, record=True)
    n, columns = len(joints), [step[0] for step in chain.steps]
    tools = np.asarray(tools, dtype=float).reshape(-1, 3)
    p = np.stack([_tool_point(cols, origin, tool) for tool in tools], axis=1)
    J = np.zeros((n, len(tools), 3, chain.n_params))
    for k in range(len(tools)):
        J[:, k][:, :, columns] = _step_derivatives(chain, p[:, k], axes, origins).transpose(1, 2, 0)
    W = np.zeros((n, 3, chain.n_params))
    rotations = [i for i, (_, _, kind, _) in enumerate(chain.steps) if kind == "R"]
    W[:, :, [columns[i] for i in rotations]] = np.stack([axes[i] for i in rotations]).transpose(1, 2, 0)
    return p, J, np.stack(cols, axis=-1), W


def forward_pose_jacobian(chain: Chain, kin: np.ndarray, joints: np.ndarray, tool: np.ndarray):
    """Tool frames and their geometric joint Jacobian, for one parameter set.

    The tool frame has the flange's orientation and its origin at ``tool``.

    Parameters
    ----------
    kin : ndarray, shape (n_kin,)
    joints : ndarray, shape (N, n_joints), rad
    tool : ndarray, shape (3,), flange frame [mm]

    Returns
    -------
    R : ndarray, shape (N, 3, 3)
        Flange (= tool) orientation in the base frame.
    p : ndarray, shape (N, 3), mm
        Tool point in the base frame.
    J : ndarray, shape (N, 6, n_joints)
        Rows 0-2 d p / d q (mm/rad), rows 3-5 the angular velocity per joint rate (rad/rad),
        both in the base frame.
    """
    cols, origin, axes, origins = _run(chain, kin, joints, record=True)
    p = _tool_point(cols, origin, tool)
    moved = _step_derivatives(chain, p, axes, origins)
    n_joints = 1 + max(joint for _, joint, _, _ in chain.steps)
    J = np.zeros((len(joints), 6, n_joints))
    for (_, joint, _, _), dp, w in zip(chain.steps, moved, axes):
        if joint < 0:
            continue
        J[:, :3, joint] += dp
        J[:, 3:, joint] += w
    return np.stack(cols, axis=-1), p, J


def _step_derivatives(chain: Chain, p: np.ndarray, axes: list, origins: list) -> np.ndarray:
    """d p / d (each step's value), shape (steps, N, 3): ``w x (p - o)`` (mm/rad) for a rotation
    about the world axis ``w`` through ``o``, ``w`` (mm/mm) for a translation along it.

    ``p`` (N, 3) mm is the tool point; ``axes`` and ``origins`` are ``_run``'s records, one
    (N, 3) array per step. A joint's angle enters its theta step, so the theta rows are the joint
    columns too."""
    w = np.stack(axes)                      # (steps, N, 3) world axis of each step
    v = p - np.stack(origins)               # (steps, N, 3) lever from each step's origin
    rot = np.array([kind == "R" for _, _, kind, _ in chain.steps])
    cross = w[rot]
    lever = v[rot]
    moved = w.copy()
    moved[rot] = np.stack([cross[..., 1] * lever[..., 2] - cross[..., 2] * lever[..., 1],
                           cross[..., 2] * lever[..., 0] - cross[..., 0] * lever[..., 2],
                           cross[..., 0] * lever[..., 1] - cross[..., 1] * lever[..., 0]], axis=-1)
    return moved


def joint_axes(chain: Chain, kin: np.ndarray, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A point on each joint's axis and the axis direction, for one parameter set.

    Returns
    -------
    points : ndarray, shape (N, n_joints, 3), mm
        The frame origin where the joint turns (DH: frame i-1's origin; MDH: frame i's).
    axes : ndarray, shape (N, n_joints, 3)
        Unit axis of each joint in the base frame.
    """
    _, _, axes, origins = _run(chain, kin, joints, record=True)
    index = [k for k, (_, joint, _, _) in enumerate(chain.steps) if joint >= 0]
    order = np.argsort([chain.steps[k][1] for k in index])
    picked = [index[i] for i in order]
    return (np.stack([origins[k] for k in picked], axis=1), np.stack([axes[k] for k in picked], axis=1))


__all__ = ["Chain", "forward", "forward_frames", "forward_jacobian", "forward_pose_jacobian", "joint_axes", "JOINT_FIELDS"]
