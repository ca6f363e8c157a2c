"""Read a data set from CSV.

CSV format
----------
One header line, then one data row per pose::

    # comment lines and blank lines are skipped
    q1, q2, q3, q4, q5, q6, x, y, z, split
    10.0, -7.7, -8.6, 16.0, 49.1, -58.4, 2641.5, 162.2, -7.85, train

* joint columns ``q1`` .. ``q{n_joints}``; measurement columns ``L`` (``'cable'``) or ``x``,
  ``y``, ``z`` (``'position'``); an optional ``split`` column with ``train`` or ``test``;
* column names are case-insensitive and may come in any order; cells may be surrounded by
  whitespace;
* the delimiter is ``,``, or ``;`` or a tab when the header uses it more often than ``,``, or
  runs of spaces when the header has none of the three; an error about the header or a
  row's cell count names the delimiter it was read with.

Errors raise :class:`~calib_core.io.errors.DatasetError` naming the data row (header not
counted), the file line and the column.
"""

from __future__ import annotations

import csv

import numpy as np

from calib_core.io.dataset import MEASUREMENT_COLUMNS, Dataset, check_count, check_measurement
from calib_core.io.errors import DatasetError
from calib_core.io.source import content_lines, load_text
from calib_core.io.units import unit_scale
from calib_core.io.values import finite, names_text, resolve_measurement, short, split_value

DELIMITERS = (",", ";", "\t")
DELIMITER_NAMES = {",": "commas", ";": "semicolons", "\t": "tabs", None: "spaces"}


def read_csv(source, *, measurement=None, angle_unit="deg", length_unit="mm", n_joints=6) -> Dataset:
    """Read a data set from CSV (format in the module docstring).

    Parameters
    ----------
    source : str, path-like, bytes or file object
        A file path, or the file content as bytes or as a str containing a newline (a str
        without a newline is a path).
    measurement : {'cable', 'position'}, optional
        Expected kind; its columns must be present (the other kind's are then ignored).
        Inferred from the columns when None.
    angle_unit : {'deg', 'rad'}
        Unit of the ``q`` columns.
    length_unit : {'mm', 'm'}
        Unit of the measurement columns.
    n_joints : int
        Number of joint columns ``q1`` .. ``q{n_joints}``.

    Returns
    -------
    Dataset
        Joint angles in rad, measurements in mm, rows in file order.

    Raises
    ------
    DatasetError
        If the content is not valid; the error names the row, line and column.
    ValueError
        If a keyword has an unknown value.
    """
    angle_scale = unit_scale("angle_unit", angle_unit)
    length_scale = unit_scale("length_unit", length_unit)
    n_joints = check_count("n_joints", n_joints, 1)
    if measurement is not None:
        check_measurement(measurement)
    lines = content_lines(load_text(source))
    if not lines:
        raise DatasetError("empty file: no header and no data rows")
    header_line, header = lines[0]
    delimiter = _header_delimiter(header)
    names = _csv_cells(header, delimiter, {"line": header_line})
    measurement, columns = _csv_header(names, n_joints, measurement, header_line, delimiter)
    if len(lines) == 1:
        raise DatasetError("no data rows after the header", line=header_line)
    wanted = [f"q{j}" for j in range(1, n_joints + 1)] + list(MEASUREMENT_COLUMNS[measurement])
    values = np.empty((len(lines) - 1, len(wanted)))
    split = [] if "split" in columns else None
    for row, (line, text) in enumerate(lines[1:], start=1):
        cells = _csv_cells(text, delimiter, {"row": row, "line": line})
        if len(cells) != len(names):
            raise DatasetError(
                f"expected {len(names)} cells separated by {DELIMITER_NAMES[delimiter]} (as in the header), "
                f"got {len(cells)}", row=row, line=line
            )
        for k, name in enumerate(wanted):
            values[row - 1, k] = _csv_number(cells[columns[name]], {"row": row, "line": line, "column": name})
        if split is not None:
            split.append(split_value(cells[columns["split"]], {"row": row, "line": line, "column": "split"}))
    if split is not None and "train" not in split:
        raise DatasetError("no row has split 'train'; at least one training row is needed", column="split")
    joints, measurements = values[:, :n_joints] * angle_scale, values[:, n_joints:] * length_scale
    return Dataset(joints, measurements, measurement, split)


def _header_delimiter(header):
    """The delimiter of a header line: ``,``, ``;`` or tab, whichever it holds most (``,`` on a
    tie), or None (runs of spaces) when it holds none of them but several words."""
    delimiter = max(DELIMITERS, key=header.count)
    if not header.count(delimiter) and len(header.split()) > 1:
        return None
    return delimiter


def _csv_cells(text, delimiter, where):
    """Return the whitespace-stripped cells of one CSV line (``delimiter`` None: runs of spaces)."""
    if delimiter is None:
        return text.split()
    try:
        cells = next(csv.reader([text], delimiter=delimiter, strict=True))
    except csv.Error as exc:
        raise DatasetError(f"cannot parse the line as CSV: {exc}", **where) from None
    return [cell.strip() for cell in cells]


def _csv_number(cell, where):
    """Return the float in ``cell``; raise DatasetError if it is not a finite number."""
    try:
        number = float(cell)
    except ValueError:
        raise DatasetError(f"not a number: {short(cell)}", **where) from None
    return finite(number, cell, where)


def _csv_header(names, n_joints, measurement, line, delimiter=","):
    """Check the header cells; return the measurement kind and ``{column: cell index}``."""
    expected = (
        f"expected q1..q{n_joints} (n_joints={n_joints}), then L (cable) or x, y, z (position), "
        "and optionally split"
    )
    if all(is_number(name) for name in names):
        raise DatasetError(f"no header: the first line holds numbers; {expected}", line=line)
    known = {f"q{j}": f"q{j}" for j in range(1, n_joints + 1)}
    known.update({name.lower(): name for columns in MEASUREMENT_COLUMNS.values() for name in columns})
    known["split"] = "split"
    columns, unknown = {}, []
    for index, cell in enumerate(names):
        if not cell:
            raise DatasetError(f"header cell {index + 1} is empty; {expected}", line=line)
        name = known.get(cell.lower())
        if name is None:
            unknown.append(cell)
        elif name in columns:
            raise DatasetError(f"duplicate column {name!r}", line=line, column=name)
        else:
            columns[name] = index
    if unknown:
        other = sorted({DELIMITER_NAMES[d] for d in (*DELIMITERS, None) if d != delimiter
                        and any((d or " ") in cell for cell in unknown)})
        hint = (f"; the header was split at {DELIMITER_NAMES[delimiter]}, but the cells hold {' and '.join(other)}: "
                "use one delimiter (commas, semicolons, tabs or spaces) throughout") if other else ""
        raise DatasetError(f"unknown column(s) {names_text(unknown)}; {expected}{hint}", line=line)
    missing = [f"q{j}" for j in range(1, n_joints + 1) if f"q{j}" not in columns]
    if missing:
        raise DatasetError(f"missing column(s) {names_text(missing)} (n_joints={n_joints})", line=line)
    return resolve_measurement(set(columns), measurement, "column", {"line": line}), columns


def is_number(text):
    """Return True if ``float(text)`` succeeds."""
    try:
        float(text)
    except ValueError:
        return False
    return True
