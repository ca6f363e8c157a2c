"""Unit quaternions ``(w, x, y, z)`` (scalar first) to rotation matrices and back."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def quaternion_rotations(quaternions) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of quaternions (N, 4) ``w, x, y, z`` (normalised first)."""
    q = np.asarray(quaternions, dtype=float)
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


def rotation_quaternions(rotations) -> np.ndarray:
    """Unit quaternions (N, 4) ``w, x, y, z`` with ``w >= 0`` of rotation matrices (N, 3, 3)."""
    q = Rotation.from_matrix(np.asarray(rotations, dtype=float)).as_quat(canonical=True)
    return q[:, [3, 0, 1, 2]]
