"""Write a data set as CSV that :func:`~calib_core.io.csv_reader.read_csv` reads back.

The layout follows the data set: one row per pose for a cable or one-target position data set;
the long layout (one row per pose and target, a ``target`` column) when the data set names its
targets; the quaternion layout (``x, y, z, qw, qx, qy, qz``) for a pose data set.
"""

from __future__ import annotations

import csv
import os

import numpy as np

from calib_core.io.dataset import MEASUREMENT_COLUMNS
from calib_core.io.long_csv import LONG_COLUMNS
from calib_core.io.pose_csv import QUATERNION_COLUMNS
from calib_core.io.quaternion import rotation_quaternions
from calib_core.io.units import unit_scale


def write_csv(dataset, path_or_file, *, angle_unit="deg", length_unit="mm") -> None:
    """Write a data set as CSV that :func:`read_csv` reads back.

    Values are written with ``repr``, so they round-trip exactly in rad and mm (in deg or m to
    within about one unit in the last place; a pose's orientation, written as a unit quaternion,
    to about 1e-15). A pose data set's ``orientation_weight`` is a fitting choice, not data: it
    is not written, and the reader sets the default.

    Parameters
    ----------
    dataset : Dataset
        Data to write; the header is ``q1..q{n_joints}``, the measurement columns (see the module
        text), and ``split`` when ``dataset.split`` is set.
    path_or_file : str, path-like or text file object
        Where to write; a file object should be opened with ``newline=""``.
    angle_unit : {'deg', 'rad'}
        Unit of the written joint angles.
    length_unit : {'mm', 'm'}
        Unit of the written positions and lengths.

    Raises
    ------
    ValueError
        If a data set with named targets has two rows with the same joints (the long layout
        groups rows by their joints).
    """
    angle_scale = unit_scale("angle_unit", angle_unit)
    length_scale = unit_scale("length_unit", length_unit)
    joints = dataset.joints / angle_scale
    if dataset.targets is not None:
        header, values, split = _long_rows(dataset, joints, length_scale)
    else:
        header = [f"q{j}" for j in range(1, dataset.n_joints + 1)]
        if dataset.measurement == "pose":
            header += ["x", "y", "z", *QUATERNION_COLUMNS]
            measured = np.hstack([dataset.measurements[:, :3] / length_scale,
                                  rotation_quaternions(dataset.rotations())])
        else:
            header += MEASUREMENT_COLUMNS[dataset.measurement]
            measured = dataset.measurements / length_scale
        values, split = np.hstack([joints, measured]).tolist(), dataset.split
    rows = [[value if isinstance(value, str) else repr(value) for value in row] for row in values]
    if split is not None:
        header.append("split")
        for row, side in zip(rows, split.tolist()):
            row.append(side)
    if isinstance(path_or_file, (str, os.PathLike)):
        with open(path_or_file, "w", newline="", encoding="utf-8") as file:
            _write_rows(file, header, rows)
    else:
        _write_rows(path_or_file, header, rows)


def _long_rows(dataset, joints, length_scale):
    """Header, values (one list per pose and target, the target name in place) and split."""
    _check_distinct_joints(dataset.joints)
    n, k = len(dataset), dataset.n_targets
    points = dataset.points() / length_scale                                # (N, K, 3)
    header = [f"q{j}" for j in range(1, dataset.n_joints + 1)] + list(LONG_COLUMNS)
    values = [[*joints[i].tolist(), name, *points[i, t].tolist()]
              for i in range(n) for t, name in enumerate(dataset.targets)]
    split = None if dataset.split is None else np.repeat(dataset.split, k)
    return header, values, split


def _check_distinct_joints(joints):
    """Raise ValueError naming two rows of ``joints`` (N, n_joints) that are equal."""
    _, first, inverse = np.unique(joints, axis=0, return_index=True, return_inverse=True)
    repeated = np.flatnonzero(first[np.asarray(inverse).ravel()] != np.arange(len(joints)))
    if repeated.size:
        i = int(repeated[0])
        j = int(first[np.asarray(inverse).ravel()[i]])
        raise ValueError(f"rows {j + 1} and {i + 1} have the same joints: the long CSV (one row per target) "
                         "groups rows by their joints, so each pose of a data set with targets must be distinct")


def _write_rows(file, header, rows):
    """Write the header and rows to an open text file."""
    writer = csv.writer(file, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
