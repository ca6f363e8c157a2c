"""Orientations in the use tables: a unit quaternion or XYZ fixed-axis angles.

An orientation is written as a unit quaternion ``qw, qx, qy, qz`` (scalar first, ``qw >= 0``) and
as ``rx, ry, rz`` (deg, XYZ fixed axes: ``R = Rz(rz) Ry(ry) Rx(rx)``, the angles of
:func:`frames.matrix_to_abc`); a table read gives one of the two (the header says which).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.io.errors import DatasetError
from calib_core.io.orientation import ANGLE_COLUMNS as ANGLES
from calib_core.io.orientation import QUATERNION_COLUMNS as QUATERNION
from calib_core.io.orientation import QUATERNION_TOLERANCE, rotation_quaternions
from calib_core.io.table import NumberTable
from calib_core.models.frames import abc_to_matrix, matrix_to_abc


def orientation_values(R: np.ndarray) -> np.ndarray:
    """``qw, qx, qy, qz, rx, ry, rz`` (N, 7) of rotations (N, 3, 3); angles deg, qw >= 0."""
    return np.column_stack([rotation_quaternions(R), matrix_to_abc(R)])


def has_orientation(table: NumberTable) -> bool:
    """The table's header gives an orientation (``qw..qz`` or ``rx..rz``)."""
    return table.has(QUATERNION) or table.has(ANGLES)


def read_orientations(table: NumberTable) -> np.ndarray:
    """Rotations (N, 3, 3) from ``qw, qx, qy, qz`` (normalised; refused when the norm is not within
    :data:`~calib_core.io.orientation.QUATERNION_TOLERANCE` of 1) or ``rx, ry, rz`` (deg); errors name the line and the column."""
    if table.has(QUATERNION) and table.has(ANGLES):
        raise DatasetError("header: give the orientation once, as qw, qx, qy, qz or as rx, ry, rz",
                           line=table.header_line)
    if table.has(ANGLES):
        return abc_to_matrix(table.values(ANGLES))
    if not table.has(QUATERNION):
        raise DatasetError(f"header: an orientation needs {', '.join(QUATERNION)} or {', '.join(ANGLES)} (deg); "
                           f"got {', '.join(table.header)}", line=table.header_line)
    q = table.values(QUATERNION)
    norm = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(~(np.abs(norm - 1.0) <= QUATERNION_TOLERANCE))
    if len(bad):
        raise DatasetError(f"qw, qx, qy, qz: not a unit quaternion (norm {norm[bad[0]]:.6g})",
                           row=int(bad[0]) + 1, line=int(table.lines[bad[0]]))
    q = q / norm[:, None]
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()


__all__ = ["QUATERNION", "ANGLES", "orientation_values", "has_orientation", "read_orientations"]
