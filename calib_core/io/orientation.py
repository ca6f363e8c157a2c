"""A 6-DoF file's orientations: unit quaternions or fixed-axis angles to rotation matrices, and
the rows of a ``pose`` data set built from them.

A quaternion is ``w, x, y, z`` (scalar first); one whose norm is off 1 by more than
``QUATERNION_TOLERANCE`` is an error, the others are normalised. Angles ``rx, ry, rz`` turn about
the fixed axes x, then y, then z: ``R = Rz(rz) Ry(ry) Rx(rx)``.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, ORIENTATION_SCALE
from calib_core.io.errors import DatasetError
from calib_core.models.frames import abc_to_matrix

QUATERNION_COLUMNS = ("qw", "qx", "qy", "qz")
ANGLE_COLUMNS = ("rx", "ry", "rz")
QUATERNION_TOLERANCE = 1e-3   # largest accepted | |q| - 1 |


def quaternion_rotations(quaternions, wheres, column="qw..qz") -> np.ndarray:
    """Rotations (N, 3, 3) of quaternions (N, 4) ``w, x, y, z``.

    ``wheres[i]`` locates row i (``DatasetError`` keywords); the first row whose norm is off 1 by
    more than ``QUATERNION_TOLERANCE`` raises a DatasetError naming it and ``column``.
    """
    q = np.asarray(quaternions, dtype=float)
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"the quaternion has norm {norms[i]:.6g}, off 1 by more than {QUATERNION_TOLERANCE:g}; "
                           f"give a unit quaternion ({bad.size} row(s) in all)", column=column, **wheres[i])
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()          # scipy: scalar last; it normalises


def angle_rotations(angles) -> np.ndarray:
    """Rotations (N, 3, 3) ``Rz(rz) Ry(ry) Rx(rx)`` of angles (N, 3) ``rx, ry, rz`` rad."""
    return abc_to_matrix(np.degrees(np.asarray(angles, dtype=float)))


def rotation_quaternions(rotations) -> np.ndarray:
    """Unit quaternions (N, 4) ``w, x, y, z`` with ``w >= 0`` of rotation matrices (N, 3, 3)."""
    q = Rotation.from_matrix(np.asarray(rotations, dtype=float)).as_quat(canonical=True)
    return q[:, [3, 0, 1, 2]]


def pose_measurements(xyz, rotations) -> np.ndarray:
    """A ``pose`` data set's rows (N, 12) at ``DEFAULT_ORIENTATION_WEIGHT`` from positions (N, 3)
    mm and rotations (N, 3, 3)."""
    R = np.asarray(rotations, dtype=float)
    return np.hstack([xyz, R.reshape(len(R), 9) * (ORIENTATION_SCALE * DEFAULT_ORIENTATION_WEIGHT)])
