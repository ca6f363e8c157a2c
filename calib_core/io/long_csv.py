"""Read the long CSV layout: one row per target of a pose, several targets (reflectors) per pose.

::

    q1, q2, q3, q4, q5, q6, target, x, y, z, split
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, SMR1, 2641.5, 162.2, -7.85, train
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, SMR2, 2590.1, 201.7, -12.4, train

Rows with equal joint values form one pose, poses in order of first appearance; every pose has
one row for each target. ``target`` is a name or a number, kept as text (``1`` is target
``"1"``); targets in order of first appearance. An optional ``split`` is the same on every row
of a pose (see :mod:`~calib_core.io.target_rows`). The result is a position
:class:`~calib_core.io.dataset.Dataset` with one row per pose and ``3 K`` columns, so any split
keeps a pose's targets together. Errors name the file's data row (header not counted), line and
column; the data set keeps the row where each pose starts (``source_rows``) for later checks.
"""

from __future__ import annotations

from calib_core.io.csv_cells import (check_some_train, data_rows, header_columns, joint_columns, require_columns,
                                     row_numbers, row_split)
from calib_core.io.dataset import Dataset
from calib_core.io.errors import DatasetError
from calib_core.io.target_rows import group_targets, target_name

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
    rows = []
    for row, line, cells in data_rows(table):
        where = {"row": row, "line": line}
        rows.append((where, tuple(row_numbers(cells, columns, q, where)), target_name(cells[columns["target"]], where),
                     row_numbers(cells, columns, ("x", "y", "z"), where),
                     row_split(cells, columns, where) if has_split else None))
    joints, points, split, targets, first_rows = group_targets(rows, q)
    if split is not None:
        check_some_train(split)
    return Dataset(joints * angle_scale, points * length_scale, "position", split, targets=targets,
                   source_rows=first_rows)
