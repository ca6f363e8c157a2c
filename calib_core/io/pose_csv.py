"""Read the 6-DoF pose CSV layout: the position and orientation of one measured frame per pose.

::

    q1, q2, q3, q4, q5, q6, x, y, z, qw, qx, qy, qz, split
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, 2641.5, 162.2, -7.85, 0.5, 0.5, -0.5, 0.5, train

The orientation is a unit quaternion ``qw, qx, qy, qz`` (scalar first; a norm off 1 by more than
``QUATERNION_TOLERANCE`` is an error, the others are normalised) or, instead, angles ``rx, ry, rz``
about the fixed axes x, then y, then z, ``R = Rz(rz) Ry(ry) Rx(rx)``, in degrees (the file's
``angle_unit``). The header says which. The result is a ``pose``
:class:`~calib_core.io.dataset.Dataset` at ``DEFAULT_ORIENTATION_WEIGHT``; read as
``measurement='position'`` the orientation columns are ignored.
"""

from __future__ import annotations

import numpy as np

from calib_core.io.csv_cells import (check_some_train, data_rows, header_columns, joint_columns, require_columns,
                                     row_numbers, row_split)
from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, ORIENTATION_SCALE, Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.quaternion import quaternion_rotations
from calib_core.models.frames import abc_to_matrix

QUATERNION_COLUMNS = ("qw", "qx", "qy", "qz")
ANGLE_COLUMNS = ("rx", "ry", "rz")
ORIENTATION_COLUMNS = QUATERNION_COLUMNS + ANGLE_COLUMNS
QUATERNION_TOLERANCE = 1e-3   # largest accepted | |q| - 1 |


def read_pose_table(table, *, measurement, angle_scale, length_scale, n_joints) -> Dataset:
    """A pose data set (or, for ``measurement='position'``, its positions) from a pose CSV table.

    Parameters
    ----------
    table : CsvTable
        The file (see :func:`~calib_core.io.csv_cells.csv_table`).
    measurement : {None, 'pose', 'position'}
        Expected kind; 'cable' is an error.
    angle_scale, length_scale : float
        Factors from the file's units to rad (joints, ``rx, ry, rz``) and mm (``x, y, z``).
    n_joints : int
        Number of joint columns.

    Returns
    -------
    Dataset
        ``measurements`` (N, 12): x, y, z mm and the scaled rotation matrix (see ``Dataset``).

    Raises
    ------
    DatasetError
        Naming the row and column of a bad cell, or the row of a quaternion that is not unit.
    """
    if measurement == "cable":
        raise DatasetError("a CSV with orientation columns holds poses (or positions), not measurement 'cable'",
                           line=table.header_line)
    expected = (f"expected q1..q{n_joints} (n_joints={n_joints}), x, y, z, then qw, qx, qy, qz or rx, ry, rz, "
                "and optionally split")
    q = joint_columns(n_joints)
    known = {name: name for name in (*q, "x", "y", "z", *ORIENTATION_COLUMNS, "split")}
    columns = header_columns(table, known, expected)
    require_columns(columns, q, table.header_line, f" (n_joints={n_joints})")
    require_columns(columns, ("x", "y", "z"), table.header_line)
    orientation = () if measurement == "position" else _orientation_columns(columns, table.header_line)
    wanted = q + ["x", "y", "z"] + list(orientation)
    values, lines, split = [], [], [] if "split" in columns else None
    for row, line, cells in data_rows(table):
        values.append(row_numbers(cells, columns, wanted, {"row": row, "line": line}))
        lines.append(line)
        if split is not None:
            split.append(row_split(cells, columns, {"row": row, "line": line}))
    if split is not None:
        check_some_train(split)
    values = np.array(values)
    joints, xyz = values[:, :n_joints] * angle_scale, values[:, n_joints:n_joints + 3] * length_scale
    if measurement == "position":
        return Dataset(joints, xyz, "position", split)
    angles = values[:, n_joints + 3:]
    R = (_quaternion_matrices(angles, lines) if orientation == QUATERNION_COLUMNS
         else abc_to_matrix(np.degrees(angles * angle_scale)))
    scale = ORIENTATION_SCALE * DEFAULT_ORIENTATION_WEIGHT
    return Dataset(joints, np.hstack([xyz, R.reshape(len(R), 9) * scale]), "pose", split,
                   orientation_weight=DEFAULT_ORIENTATION_WEIGHT)


def _orientation_columns(columns, line):
    """``QUATERNION_COLUMNS`` or ``ANGLE_COLUMNS``, whichever the header holds (all of, and only)."""
    has_quaternion = any(name in columns for name in QUATERNION_COLUMNS)
    has_angles = any(name in columns for name in ANGLE_COLUMNS)
    if has_quaternion and has_angles:
        raise DatasetError("give the orientation as qw, qx, qy, qz or as rx, ry, rz, not both", line=line)
    if not has_quaternion and not has_angles:
        raise DatasetError("missing orientation column(s): qw, qx, qy, qz (quaternion) or rx, ry, rz (deg)",
                           line=line)
    wanted = QUATERNION_COLUMNS if has_quaternion else ANGLE_COLUMNS
    require_columns(columns, wanted, line)
    return wanted


def _quaternion_matrices(quaternions, lines):
    """Rotations (N, 3, 3) of quaternions (N, 4); DatasetError naming the first row whose norm
    is off 1 by more than ``QUATERNION_TOLERANCE``."""
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"the quaternion has norm {norms[i]:.6g}, off 1 by more than {QUATERNION_TOLERANCE:g}; "
                           f"give a unit quaternion ({bad.size} row(s) in all)",
                           row=i + 1, line=lines[i], column="qw..qz")
    return quaternion_rotations(quaternions / norms[:, None])
