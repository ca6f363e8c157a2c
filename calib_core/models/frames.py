"""Rigid frames as 4x4 homogeneous matrices (mm), and the option text that names one.

``X,Y,Z[,A,B,C]`` (mm, deg) is a frame whose rotation is ``Rz(A) Ry(B) Rx(C)`` (the ZYX Euler
angles KUKA writes as A, B, C); it names a tool (TCP in the flange frame) or a work object /
base (program frame in the robot base frame).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def make_frames(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Frames (..., 4, 4) from rotations (..., 3, 3) and origins (..., 3) mm."""
    R = np.asarray(R, dtype=float)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid frames (..., 4, 4)."""
    R = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_frames(R, -np.einsum("...ij,...j->...i", R, T[..., :3, 3]))


def frame_from_xyzabc(values) -> np.ndarray:
    """A frame (4, 4) from ``x, y, z`` mm and optional ``a, b, c`` deg (``Rz(a) Ry(b) Rx(c)``)."""
    v = np.asarray(values, dtype=float)
    R = np.eye(3) if len(v) == 3 else Rotation.from_euler("ZYX", v[3:6], degrees=True).as_matrix()
    return make_frames(R, v[:3])


def abc_to_matrix(abc_deg: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) of ISO 9283 angles a, b, c (deg) about x, y, z: ``Rz(c) Ry(b) Rx(a)``."""
    abc = np.asarray(abc_deg, dtype=float)
    return Rotation.from_euler("ZYX", abc[:, ::-1], degrees=True).as_matrix()


def matrix_to_abc(R: np.ndarray) -> np.ndarray:
    """ISO 9283 angles a, b, c (N, 3) deg of rotations (N, 3, 3)."""
    return Rotation.from_matrix(R).as_euler("ZYX", degrees=True)[:, ::-1]


def parse_frame(text: str, name: str) -> np.ndarray:
    """``X,Y,Z`` or ``X,Y,Z,A,B,C`` (mm, deg) as a frame (4, 4); ValueError naming the option."""
    try:
        values = [float(v) for v in str(text).split(",")]
    except ValueError:
        values = []
    if len(values) not in (3, 6) or not np.all(np.isfinite(values)):
        raise ValueError(f"{name}: expected X,Y,Z or X,Y,Z,A,B,C (mm, deg), got {text!r}")
    return frame_from_xyzabc(values)


__all__ = ["make_frames", "invert", "frame_from_xyzabc", "parse_frame", "abc_to_matrix", "matrix_to_abc"]
