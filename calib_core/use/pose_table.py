"""The use tables of multi-target and pose models: predictions out, target tool frames in.

* :func:`predict_targets_table`: ``armcal predict`` of a multi-target or pose model: every
  target's point and the calibrated flange pose (base frame; orientation as in
  :mod:`calib_core.use.orientation`) per pose;
* :func:`read_target_frames`: target tool frames ``x, y, z`` plus an orientation, and optional
  nominal solutions ``q1..qn``, for ``armcal compensate``.
"""
from __future__ import annotations

import csv
import io

import numpy as np

from calib_core.io.table import read_number_table
from calib_core.models.frames import make_frames
from calib_core.use.compensate import read_table, rounded
from calib_core.use.model_file import CalibratedModel
from calib_core.use.orientation import ANGLES, QUATERNION, orientation_values, read_orientations

FLANGE_COLUMNS = tuple(f"flange_{c}" for c in ("x", "y", "z") + QUATERNION + ANGLES)


def target_columns(model: CalibratedModel) -> list[str]:
    """``x, y, z`` of a one-target model, else ``x[NAME], y[NAME], z[NAME]`` per target."""
    if len(model.targets) == 1:
        return ["x", "y", "z"]
    return [f"{c}[{name}]" for name in model.targets for c in "xyz"]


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
        w.writerow([rounded(v, 9) for v in q] + [rounded(v, 6) for v in points[i]] +
                   [rounded(v, 6) for v in T[i, :3, 3]] + [rounded(v, 12) for v in rotation[i, :4]] +
                   [rounded(v, 9) for v in rotation[i, 4:]] + ["" if inside is None else int(inside[i])])
    return out.getvalue()


def read_target_frames(text: str, n_joints: int, *, angle_unit: str = "deg",
                       length_unit: str = "mm") -> tuple[np.ndarray | None, np.ndarray]:
    """Nominal solutions (N, nj) rad or None, and target tool frames (N, 4, 4) mm (base frame):
    columns ``x, y, z``, an orientation (:func:`orientation.read_orientations`) and optionally
    ``q1..qn``. Errors name the line and the column."""
    joints, points = read_table(text, n_joints, targets=True, angle_unit=angle_unit, length_unit=length_unit)
    return joints, make_frames(read_orientations(read_number_table(text)), points)


__all__ = ["predict_targets_table", "read_target_frames", "target_columns", "FLANGE_COLUMNS"]
