"""Orientation columns of the use tables: predicted flange poses out, target tool frames in.

An orientation is written as a unit quaternion ``qw, qx, qy, qz`` (scalar first) and as
``rx, ry, rz`` (deg, XYZ fixed axes: ``R = Rz(rz) Ry(ry) Rx(rx)``, the angles of
:func:`frames.matrix_to_abc`); a table read gives one of the two (the header says which).

* :func:`predict_targets_table`: ``armcal predict`` of a multi-target or pose model: every
  target's point and the calibrated flange pose (base frame, mm and deg) per pose;
* :func:`read_target_frames`: target tool frames ``x, y, z`` plus an orientation, and optional
  nominal solutions ``q1..qn``, for ``armcal compensate``.
"""
from __future__ import annotations

import csv
import io

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.io.errors import DatasetError
from calib_core.io.table import read_number_table
from calib_core.models.frames import abc_to_matrix, make_frames, matrix_to_abc
from calib_core.use.compensate import _rounded, read_table
from calib_core.use.model_file import CalibratedModel

QUATERNION = ("qw", "qx", "qy", "qz")
ANGLES = ("rx", "ry", "rz")
FLANGE_COLUMNS = tuple(f"flange_{c}" for c in ("x", "y", "z") + QUATERNION + ANGLES)
UNIT_TOLERANCE = 1e-3        # a quaternion whose norm is farther from 1 than this is refused


def target_columns(model: CalibratedModel) -> list[str]:
    """``x, y, z`` of a one-target model, else ``x[NAME], y[NAME], z[NAME]`` per target."""
    if len(model.targets) == 1:
        return ["x", "y", "z"]
    return [f"{c}[{name}]" for name in model.targets for c in "xyz"]


def orientation_values(R: np.ndarray) -> np.ndarray:
    """``qw, qx, qy, qz, rx, ry, rz`` (N, 7) of rotations (N, 3, 3); angles deg, qw >= 0."""
    x, y, z, w = Rotation.from_matrix(R).as_quat().T
    q = np.column_stack([w, x, y, z]) * np.where(w < 0, -1.0, 1.0)[:, None]
    return np.column_stack([q, matrix_to_abc(R)])


def predict_targets_table(model: CalibratedModel, joints: np.ndarray) -> str:
    """CSV ``q1..qn`` (deg), the targets' points (:func:`target_columns`, mm, base frame), the
    flange pose ``flange_x, flange_y, flange_z`` (mm), ``flange_qw..qz``, ``flange_rx..rz`` (deg)
    and ``in_region`` (1/0; empty for a file without its region); mm to 1e-6, deg to 1e-9."""
    points = model.target_positions(joints).reshape(len(joints), -1)
    T = model.flange_poses(joints)
    rotation = orientation_values(T[:, :3, :3])
    inside = model.in_region(joints)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow([f"q{j + 1}" for j in range(joints.shape[1])] + target_columns(model) + list(FLANGE_COLUMNS)
               + ["in_region"])
    for i, q in enumerate(np.degrees(joints)):
        w.writerow([_rounded(v, 9) for v in q] + [_rounded(v, 6) for v in points[i]] +
                   [_rounded(v, 6) for v in T[i, :3, 3]] + [_rounded(v, 12) for v in rotation[i, :4]] +
                   [_rounded(v, 9) for v in rotation[i, 4:]] + ["" if inside is None else int(inside[i])])
    return out.getvalue()


def has_orientation(text: str) -> bool:
    """The table's header gives an orientation (``qw..qz`` or ``rx..rz``)."""
    table = read_number_table(text)
    return table.has(QUATERNION) or table.has(ANGLES)


def read_target_frames(text: str, n_joints: int, *, angle_unit: str = "deg",
                       length_unit: str = "mm") -> tuple[np.ndarray | None, np.ndarray]:
    """Nominal solutions (N, nj) rad or None, and target tool frames (N, 4, 4) mm (base frame).

    Columns ``x, y, z``, then ``qw, qx, qy, qz`` (normalised; refused when the norm is not
    within :data:`UNIT_TOLERANCE` of 1) or ``rx, ry, rz`` (deg, XYZ fixed axes), and optionally
    ``q1..qn``. Errors name the line and the column.
    """
    joints, points = read_table(text, n_joints, targets=True, angle_unit=angle_unit, length_unit=length_unit)
    table = read_number_table(text)
    if table.has(QUATERNION) and table.has(ANGLES):
        raise DatasetError("header: give the orientation once, as qw, qx, qy, qz or as rx, ry, rz",
                           line=table.header_line)
    if table.has(QUATERNION):
        q = table.values(QUATERNION)
        norm = np.linalg.norm(q, axis=1)
        bad = np.flatnonzero(~(np.abs(norm - 1.0) <= UNIT_TOLERANCE))
        if len(bad):
            raise DatasetError(f"qw, qx, qy, qz: not a unit quaternion (norm {norm[bad[0]]:.6g})",
                               row=int(bad[0]) + 1, line=int(table.lines()[bad[0]]))
        q = q / norm[:, None]
        R = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    elif table.has(ANGLES):
        R = abc_to_matrix(table.values(ANGLES))
    else:
        raise DatasetError(f"header: target frames need {', '.join(QUATERNION)} or {', '.join(ANGLES)} (deg) "
                           f"beside x, y, z; got {', '.join(table.header)}", line=table.header_line)
    return joints, make_frames(R, points)


__all__ = ["predict_targets_table", "read_target_frames", "has_orientation", "orientation_values",
           "target_columns", "FLANGE_COLUMNS"]
