"""Read the long CSV layout: one row per target of a pose, several targets (reflectors) per pose.

::

    q1, q2, q3, q4, q5, q6, target, x, y, z, split
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, SMR1, 2641.5, 162.2, -7.85, train
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, SMR2, 2590.1, 201.7, -12.4, train

Rows with equal joint values form one pose, poses in order of first appearance; every pose has
one row for each target. ``target`` is a name or a number, kept as text (``1`` is target
``"1"``); targets in order of first appearance. An optional ``split`` is the same on every row
of a pose. The result is a position :class:`~calib_core.io.dataset.Dataset` with one row per
pose and ``3 K`` columns, so any split keeps a pose's targets together. Errors name the file's
data row (header not counted), line and column.
"""

from __future__ import annotations

import numpy as np

from calib_core.io.csv_cells import (check_some_train, data_rows, header_columns, joint_columns, require_columns,
                                     row_numbers, row_split)
from calib_core.io.dataset import MAX_TARGET_NAME, MAX_TARGETS, Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.values import names_text, short

LONG_COLUMNS = ("target", "x", "y", "z")


def read_long_table(table, *, measurement, angle_scale, length_scale, n_joints) -> Dataset:
    """A position data set with a target per column block from a long CSV table.

    Parameters
    ----------
    table : CsvTable
        The file (see :func:`~calib_core.io.csv_cells.csv_table`).
    measurement : {None, 'position'}
        Expected kind; any other is an error.
    angle_scale, length_scale : float
        Factors from the file's units to rad and mm.
    n_joints : int
        Number of joint columns.

    Returns
    -------
    Dataset
        ``measurements`` (N poses, 3 K) mm, ``targets`` the K names.

    Raises
    ------
    DatasetError
        Naming the row and column of a bad cell, a repeated or missing target, or a split that
        differs within a pose.
    """
    if measurement not in (None, "position"):
        raise DatasetError(f"a CSV with a target column holds positions (x, y, z per target), "
                           f"not measurement {measurement!r}", line=table.header_line, column="target")
    expected = f"expected q1..q{n_joints} (n_joints={n_joints}), target, x, y, z, and optionally split"
    q = joint_columns(n_joints)
    columns = header_columns(table, {name: name for name in (*q, *LONG_COLUMNS, "split")}, expected)
    require_columns(columns, q + list(LONG_COLUMNS), table.header_line, f" (n_joints={n_joints})")
    has_split = "split" in columns
    poses, targets, first, splits, cells_of = {}, {}, [], [], {}
    points = []
    for row, line, cells in data_rows(table):
        where = {"row": row, "line": line}
        joints = tuple(row_numbers(cells, columns, q, where))
        name = _target_name(cells[columns["target"]], where)
        xyz = row_numbers(cells, columns, ("x", "y", "z"), where)
        split = row_split(cells, columns, where) if has_split else None
        i = poses.setdefault(joints, len(poses))
        if i == len(first):
            first.append(row)
            splits.append(split)
        elif split != splits[i]:
            raise DatasetError(f"split {split!r}, but row {first[i]} of the same pose (equal {q[0]}..{q[-1]}) "
                               f"has {splits[i]!r}; all rows of a pose share the split", column="split", **where)
        k = targets.setdefault(name, len(targets))
        if len(targets) > MAX_TARGETS:
            raise DatasetError(f"target {short(name)} is target {len(targets)}; at most {MAX_TARGETS}",
                               column="target", **where)
        if (i, k) in cells_of:
            raise DatasetError(f"target {name!r} again for the pose of row {first[i]} (row {cells_of[i, k]} has "
                               f"equal {q[0]}..{q[-1]} and this target); each pose has one row per target",
                               column="target", **where)
        cells_of[i, k] = row
        points.append((i, k, xyz))
    _check_complete(cells_of, first, list(targets), table)
    measurements = np.empty((len(poses), len(targets), 3))
    index = np.array([(i, k) for i, k, _ in points])
    measurements[index[:, 0], index[:, 1]] = [xyz for _, _, xyz in points]
    split = None
    if has_split:
        check_some_train(splits)
        split = splits
    return Dataset(np.array(list(poses)) * angle_scale, measurements.reshape(len(poses), -1) * length_scale,
                   "position", split, targets=tuple(targets))


def _target_name(cell, where):
    """The target name in ``cell`` (non-empty text of at most ``MAX_TARGET_NAME`` characters)."""
    if not cell:
        raise DatasetError("empty target: give a name or a number", column="target", **where)
    if len(cell) > MAX_TARGET_NAME:
        raise DatasetError(f"a target name of {len(cell)} characters; at most {MAX_TARGET_NAME}",
                           column="target", **where)
    return cell


def _check_complete(cells_of, first, targets, table):
    """Raise DatasetError naming the first row of the first pose that lacks a target."""
    for i, row in enumerate(first):
        for k, name in enumerate(targets):
            if (i, k) not in cells_of:
                raise DatasetError(
                    f"the pose of this row has no row for target {name!r}; every pose needs one row for "
                    f"each target ({names_text(targets)})",
                    row=row, line=table.body[row - 1][0], column="target")
