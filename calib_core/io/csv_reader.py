"""Read a data set from CSV, in one of three layouts told by the header.

CSV format
----------
One header line, then data rows::

    # comment lines and blank lines are skipped
    q1, q2, q3, q4, q5, q6, x, y, z, split
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, 2641.5, 162.2, -7.85, train

* one row per pose (this module): joint columns ``q1`` .. ``q{n_joints}``; measurement columns
  ``L`` (``'cable'``) or ``x``, ``y``, ``z`` (``'position'``); an optional ``split`` column with
  ``train`` or ``test``;
* one row per target (a ``target`` column): several reflectors per pose, see
  :mod:`~calib_core.io.long_csv`;
* one row per 6-DoF pose (``qw, qx, qy, qz`` or ``rx, ry, rz`` columns): position and
  orientation, see :mod:`~calib_core.io.pose_csv`;
* column names are case-insensitive and may come in any order; cells may be surrounded by
  whitespace;
* the delimiter is ``,``, or ``;`` or a tab when the header uses it more often than ``,``, or
  runs of spaces when the header has none of the three; an error about the header or a
  row's cell count names the delimiter it was read with.

Errors raise :class:`~calib_core.io.errors.DatasetError` naming the data row (header not
counted), the file line and the column.
"""

from __future__ import annotations

import numpy as np

from calib_core.io.csv_cells import (check_some_train, csv_table, data_rows, header_columns, joint_columns,
                                     require_columns, row_numbers, row_split)
from calib_core.io.dataset import MEASUREMENT_COLUMNS, Dataset, check_count, check_measurement
from calib_core.io.long_csv import read_long_table
from calib_core.io.pose_csv import ORIENTATION_COLUMNS, read_pose_table
from calib_core.io.units import unit_scale
from calib_core.io.values import resolve_measurement


def read_csv(source, *, measurement=None, angle_unit="deg", length_unit="mm", n_joints=6) -> Dataset:
    """Read a data set from CSV (format in the module docstring).

    Parameters
    ----------
    source : str, path-like, bytes or file object
        A file path, or the file content as bytes or as a str containing a newline (a str
        without a newline is a path).
    measurement : {'cable', 'position', 'pose'}, optional
        Expected kind; its columns must be present (the other kind's are then ignored: a 6-DoF
        file read as ``'position'`` gives its positions). Inferred from the columns when None.
    angle_unit : {'deg', 'rad'}
        Unit of the ``q`` columns (and of ``rx, ry, rz``).
    length_unit : {'mm', 'm'}
        Unit of the lengths and positions.
    n_joints : int
        Number of joint columns ``q1`` .. ``q{n_joints}``.

    Returns
    -------
    Dataset
        Joint angles in rad, measurements in mm, poses in file order.

    Raises
    ------
    DatasetError
        If the content is not valid; the error names the row, line and column.
    ValueError
        If a keyword has an unknown value.
    """
    scales = {"angle_scale": unit_scale("angle_unit", angle_unit),
              "length_scale": unit_scale("length_unit", length_unit),
              "n_joints": check_count("n_joints", n_joints, 1)}
    if measurement is not None:
        check_measurement(measurement)
    table = csv_table(source)
    names = table.lowered()
    if "target" in names:
        return read_long_table(table, measurement=measurement, **scales)
    if measurement == "pose" or names.intersection(ORIENTATION_COLUMNS):
        return read_pose_table(table, measurement=measurement, **scales)
    return _read_wide_table(table, measurement=measurement, **scales)


def _read_wide_table(table, *, measurement, angle_scale, length_scale, n_joints) -> Dataset:
    """The one-row-per-pose layout of a cable or one-target position data set."""
    measurement, columns = _wide_header(table, n_joints, measurement)
    wanted = joint_columns(n_joints) + list(MEASUREMENT_COLUMNS[measurement])
    values, split = [], [] if "split" in columns else None
    for row, line, cells in data_rows(table):
        values.append(row_numbers(cells, columns, wanted, {"row": row, "line": line}))
        if split is not None:
            split.append(row_split(cells, columns, {"row": row, "line": line}))
    if split is not None:
        check_some_train(split)
    values = np.array(values)
    joints, measurements = values[:, :n_joints] * angle_scale, values[:, n_joints:] * length_scale
    return Dataset(joints, measurements, measurement, split)


def _wide_header(table, n_joints, measurement):
    """Check the header cells; return the measurement kind and ``{column: cell index}``."""
    expected = (
        f"expected q1..q{n_joints} (n_joints={n_joints}), then L (cable) or x, y, z (position), "
        "and optionally split"
    )
    known = {name: name for name in joint_columns(n_joints)}
    known.update({name.lower(): name for columns in MEASUREMENT_COLUMNS.values() for name in columns})
    known["split"] = "split"
    columns = header_columns(table, known, expected)
    require_columns(columns, joint_columns(n_joints), table.header_line, f" (n_joints={n_joints})")
    return resolve_measurement(set(columns), measurement, "column", {"line": table.header_line}), columns
