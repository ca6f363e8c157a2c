"""The tool's tilt under its own weight: a small rotation of the tool points about the flange.

The wrist and the tool mount give a little under the payload, and the load's wrench in the
flange frame is linear in the direction of gravity there, ``g_f = R_flange^T g`` (``g`` the unit
vector down the robot base's z axis: the arm stands on the floor). To first order the tool then
turns by ``w = A g_f`` rad (A (3, 3), any stiffness and centre of mass), so a tool point ``t``
(mm, flange frame) sits at ``t + w x t``. One reflector on the flange axis barely sees it;
several reflectors on one tool see it as the rotation of their triad (``phys``'s ``tool_tilt``).

The nine coefficients, row-major ``A[i, j]`` (rad per unit of ``g_f[j]``, the tilt about the flange
axis i), are named :data:`TILT_NAMES`. Tracker (``position``) measurements only: the shift of
target k is ``M R_flange (w x t_k)`` in the tracker frame (M its rotation).
"""
from __future__ import annotations

import numpy as np

from calib_core.models.kinematics import forward_tools, forward_tools_jacobian
from calib_core.models.measurement import CalibrationModel, tracker_rotation

TILT_NAMES = tuple(f"tilt_{axis}_g{component}" for axis in "xyz" for component in "xyz")
GRAVITY = np.array([0.0, 0.0, -1.0])      # unit vector of gravity in the robot base frame


def check_position(model: CalibrationModel) -> None:
    """Raise ValueError unless the model measures tracker positions."""
    if model.measurement != "position":
        raise ValueError(f"tool_tilt: needs position measurements (tracker points), not {model.measurement!r}")


def _tilt(R: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gravity in the flange frame g_f (N, 3) and the tilt w = A g_f (N, 3) rad for flange rotations R (N, 3, 3)."""
    g_f = np.einsum("nji,j->ni", R, GRAVITY)
    return g_f, g_f @ A.T


def _moved(R: np.ndarray, w: np.ndarray, tools: np.ndarray) -> np.ndarray:
    """``R (w x t_k)`` (N, K, 3) mm, base frame, for flange rotations R (N, 3, 3), tilts w (N, 3)
    rad and tool points (K, 3) mm."""
    return np.cross(w[:, None, :], tools[None]) @ np.swapaxes(R, 1, 2)


def tilt_shift(model: CalibrationModel, values: np.ndarray, joints: np.ndarray, A: np.ndarray) -> np.ndarray:
    """What the tilt A (3, 3) rad adds to the measurements (N, 3K) mm at full values and joints (N, nj) rad."""
    check_position(model)
    kin, tools, rest = model._split(np.asarray(values, dtype=float))
    R, _ = forward_tools(model.chain, kin, joints, tools)
    M, _ = model._tracker(rest)
    _, w = _tilt(R, A)
    return (_moved(R, w, tools) @ M.T).reshape(len(joints), 3 * len(tools))


def tilt_points(R: np.ndarray, A: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """The shift (N, 3) mm in the base frame of tool point ``tool`` (3,) mm at flange rotations R (N, 3, 3)."""
    _, w = _tilt(R, A)
    return _moved(R, w, np.asarray(tool, dtype=float)[None])[:, 0]


def tilt_jacobian(model: CalibrationModel, values: np.ndarray, joints: np.ndarray, A: np.ndarray):
    """The shift of :func:`tilt_shift` (N, 3K), its derivative (N, 3K, n_full) with respect to the
    model's full values and (N, 3K, 9) with respect to A's entries (row-major, :data:`TILT_NAMES`).

    With ``Delta_k = R (w x t_k)`` and ``w = A R^T g``: a parameter that turns the flange by
    ``W_m`` (base frame, :func:`~.kinematics.forward_tools_jacobian`) moves it by
    ``W_m x Delta_k + R (t_k x (A R^T (W_m x g)))``; ``d Delta_k / d t_k = R [w]x``; the tracker
    rotation acts on ``Delta_k`` as on the points.
    """
    check_position(model)
    values = np.asarray(values, dtype=float)
    kin, tools, rest = model._split(values)
    _, _, R, W = forward_tools_jacobian(model.chain, kin, joints, tools)
    M, _ = model._tracker(rest)
    n, K, n_kin = len(joints), len(tools), model.n_kin
    g_f, w = _tilt(R, A)
    Rt = np.swapaxes(R, 1, 2)
    delta = _moved(R, w, tools)                                                       # (N, K, 3) base
    J = np.zeros((n, 3 * K, len(values)))
    J_A = np.zeros((n, 3 * K, 9))
    Wm = np.swapaxes(W, 1, 2)                                                          # (N, n_kin, 3)
    dw = np.cross(Wm, GRAVITY) @ R @ A.T                                               # A R^T (W_m x g)
    r = rest[-6:-3]
    dM = np.stack([model.base2tracker @ tracker_rotation(r, derivative=k) for k in range(3)])
    MR = M @ R                                                                         # (N, 3, 3)
    cross_w = np.cross(w[:, :, None], np.eye(3)[None], axis=1)                         # [w]x
    for k in range(K):
        rows = slice(3 * k, 3 * k + 3)
        d_kin = np.cross(Wm, delta[:, k, None, :]) + np.cross(tools[k], dw) @ Rt       # (N, n_kin, 3)
        J[:, rows, :n_kin] = np.swapaxes(d_kin @ M.T, 1, 2)
        J[:, rows, n_kin + 3 * k:n_kin + 3 * k + 3] = MR @ cross_w
        J[:, rows, -6:-3] = np.einsum("jab,nb->naj", dM, delta[:, k])
        lever = MR @ np.cross(np.eye(3), tools[k]).T                                   # column i: M R (e_i x t_k)
        J_A[:, rows] = (lever[:, :, :, None] * g_f[:, None, None, :]).reshape(n, 3, 9)
    shift = (delta @ M.T).reshape(n, 3 * K)
    return shift, J, J_A
