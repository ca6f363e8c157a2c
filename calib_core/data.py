"""Measurement data sets: commanded joint angles with measured cable lengths or positions.

A :class:`Dataset` holds ``N`` poses. Internally joint angles are in radians and lengths in
millimetres; files use degrees and millimetres unless told otherwise.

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

JSON format
-----------
An object with the samples and optional metadata, or a bare list of samples::

    {"measurement": "position", "angle_unit": "deg", "length_unit": "mm",
     "samples": [{"q": [10.0, -7.7, -8.6, 16.0, 49.1, -58.4],
                  "xyz": [2641.5, 162.2, -7.85], "split": "train"}]}

A sample holds ``"q"`` (``n_joints`` numbers) and either ``"L"`` (a number) or ``"xyz"`` (3
numbers; separate ``"x"``, ``"y"``, ``"z"`` keys work too), and optionally ``"split"`` (in all
samples or in none). Unknown keys are errors, so a misspelt ``"angle_units"`` is not silently
ignored.

Errors in the data raise :class:`DatasetError`, which says where: the data row (header not
counted), the file line, the column and, for JSON, the path of the field.
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import os
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

MEASUREMENT_COLUMNS = {"cable": ("L",), "position": ("x", "y", "z")}
SPLIT_VALUES = ("train", "test")

_UNIT_SCALES = {  # factor from the unit to rad or mm
    "angle_unit": {"deg": math.pi / 180.0, "rad": 1.0},
    "length_unit": {"mm": 1.0, "m": 1000.0},
}
_DELIMITERS = (",", ";", "\t")
_DELIMITER_NAMES = {",": "commas", ";": "semicolons", "\t": "tabs", None: "spaces"}
_JSON_TOP_KEYS = ("samples", "measurement", "angle_unit", "length_unit")
_JSON_SAMPLE_KEYS = ("q", "L", "xyz", "x", "y", "z", "split")
_NOT_CSV_OR_JSON = "not a CSV or JSON file"


class DatasetError(ValueError):
    """Bad measurement data, with where it was found.

    ``str(err)`` is a complete message, e.g.
    ``"row 5 (line 6), column 'q3': not a number: 'abc'"``.

    Parameters
    ----------
    reason : str
        What is wrong, without the location.
    row : int or None
        1-based data row (the header is not counted; for JSON the sample number).
    line : int or None
        1-based line in the file.
    column : str or None
        Column name, e.g. ``'q3'``, ``'L'``, ``'split'``.
    field : str or None
        JSON path of the bad value, e.g. ``'samples[3].q[2]'``.
    """

    def __init__(self, reason, *, row=None, line=None, column=None, field=None):
        self.reason = reason
        self.row = row
        self.line = line
        self.column = column
        self.field = field
        where = _location(row, line, column, field)
        super().__init__(f"{where}: {reason}" if where else reason)


def _location(row, line, column, field):
    """Return ``"row 5 (line 6), column 'q3'"``-style text, empty when nothing is known."""
    parts = []
    if row is not None:
        parts.append(f"row {row}" + (f" (line {line})" if line is not None else ""))
    elif line is not None:
        parts.append(f"line {line}")
    if column is not None:
        parts.append(f"column {column!r}")
    if field is not None:
        parts.append(f"field {field}")
    return ", ".join(parts)


@dataclass(frozen=True, eq=False)
class Dataset:
    """Joint angles and the measurements taken at them.

    The arrays are stored as read-only float64 copies.

    Parameters
    ----------
    joints : array-like, shape (N, n_joints)
        Commanded joint angles, rad.
    measurements : array-like, shape (N, m)
        Measured values, mm: cable length ``L`` (m = 1) or tool position ``x, y, z`` (m = 3).
    measurement : {'cable', 'position'}
        Kind of measurement, see ``MEASUREMENT_COLUMNS``.
    split : array-like of str, shape (N,), optional
        ``'train'`` or ``'test'`` per row; None when the data fixes no split.
    """

    joints: np.ndarray
    measurements: np.ndarray
    measurement: str
    split: np.ndarray | None = None

    def __post_init__(self):
        measurement = _check_measurement(self.measurement)
        joints = _check_float_array("joints", self.joints, ("N", "n_joints"))
        m = len(MEASUREMENT_COLUMNS[measurement])
        measurements = _check_float_array("measurements", self.measurements, (len(joints), m))
        split = None if self.split is None else _check_split(self.split, len(joints))
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "measurements", measurements)
        object.__setattr__(self, "split", split)

    def __len__(self) -> int:
        return len(self.joints)

    @property
    def n_joints(self) -> int:
        """Number of joints (columns of ``joints``)."""
        return self.joints.shape[1]

    @property
    def dim(self) -> int:
        """Number of values per measurement: 1 for 'cable', 3 for 'position'."""
        return self.measurements.shape[1]

    def subset(self, index) -> Dataset:
        """Return the rows selected by ``index``, keeping the split.

        Parameters
        ----------
        index : array-like of int, shape (k,), or of bool, shape (N,)
            Row numbers (0-based) or a row mask.

        Returns
        -------
        Dataset
            A new data set with the selected rows in the given order.
        """
        index = np.asarray(index)
        if index.dtype == bool:
            if index.shape != (len(self),):
                raise ValueError(f"a boolean index must have shape ({len(self)},), got {index.shape}")
        elif index.dtype.kind not in "iu" or index.ndim != 1:
            raise ValueError(
                f"index must be a 1-D integer array or a boolean mask of shape ({len(self)},), "
                f"got dtype {index.dtype} and shape {index.shape}"
            )
        split = None if self.split is None else self.split[index]
        return Dataset(self.joints[index], self.measurements[index], self.measurement, split)


def _check_float_array(name, value, shape, *, allow_inf=False):
    """Return ``value`` as a read-only float64 copy of the given shape.

    Parameters
    ----------
    name : str
        Name used in error messages.
    value : array-like
        Real numbers.
    shape : tuple of (int or str)
        Expected shape; a str entry (e.g. ``"N"``) is a free dimension named in messages.
    allow_inf : bool
        Accept ±inf (NaN is never accepted).

    Raises
    ------
    ValueError
        If ``value`` is not real, has another shape, or holds NaN (or inf).
    """
    array = np.asarray(value)
    expected = "(" + ", ".join(str(size) for size in shape) + ")"
    if array.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be a real array of shape {expected}, got dtype {array.dtype}")
    if array.ndim != len(shape) or any(
        isinstance(size, int) and size != got for size, got in zip(shape, array.shape)
    ):
        raise ValueError(f"{name} must have shape {expected}, got {array.shape}")
    bad = np.isnan(array) if allow_inf else ~np.isfinite(array)
    if bad.any():
        position = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be {'free of NaN' if allow_inf else 'finite'}; "
                         f"element {position} is {array[position]}")
    array = array.astype(np.float64)
    array.setflags(write=False)
    return array


def _check_split(value, n):
    """Return ``value`` as a read-only str array of shape (n,) holding 'train' or 'test'."""
    split = np.asarray(value)
    if split.shape != (n,):
        raise ValueError(f"split must have shape ({n},), got {split.shape}")
    bad = np.flatnonzero(~np.isin(split, SPLIT_VALUES))
    if bad.size:
        raise ValueError(f"split must hold only 'train' or 'test'; element {bad[0]} is {split[bad[0]]!r}")
    split = split.astype("<U5")
    split.setflags(write=False)
    return split


def _check_measurement(value):
    """Return ``value`` if it is a key of ``MEASUREMENT_COLUMNS``, else raise ValueError."""
    if not isinstance(value, str) or value not in MEASUREMENT_COLUMNS:
        raise ValueError(f"measurement must be 'cable' or 'position', got {value!r}")
    return value


def _check_count(name, value, minimum):
    """Return ``value`` if it is an int >= ``minimum``, else raise ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _unit_scale(name, unit):
    """Return the factor that turns values in ``unit`` into rad or mm; ``name`` is
    ``'angle_unit'`` or ``'length_unit'``."""
    table = _UNIT_SCALES[name]
    if not isinstance(unit, str) or unit not in table:
        choices = " or ".join(repr(key) for key in table)
        raise ValueError(f"{name} must be {choices}, got {unit!r}")
    return table[unit]


# --- reading sources -------------------------------------------------------------------------


def _as_path(source):
    """Return ``source`` as a Path if it names a file: a path object, or a str without newline."""
    if isinstance(source, os.PathLike):
        return Path(source)
    if isinstance(source, str) and "\n" not in source and "\r" not in source:
        return Path(source)
    return None


def _load_text(source):
    """Return the text of ``source``: a path, bytes, text content or a readable file object.

    Raises
    ------
    DatasetError
        If the content is binary (holds NUL) or not UTF-8.
    TypeError
        If ``source`` is of none of these kinds.
    """
    path = _as_path(source)
    if path is not None:
        content = path.read_bytes()
    elif isinstance(source, (str, bytes, bytearray)):
        content = source
    elif hasattr(source, "read"):
        content = source.read()
    else:
        raise TypeError(f"source must be a path, bytes, text or a file object, got {type(source).__name__}")
    if isinstance(content, (bytes, bytearray)):
        try:
            content = bytes(content).decode("utf-8")
        except UnicodeDecodeError:
            raise DatasetError(f"{_NOT_CSV_OR_JSON}: the content is binary or not UTF-8 text") from None
    if "\x00" in content:
        raise DatasetError(f"{_NOT_CSV_OR_JSON}: the content is binary or not UTF-8 text")
    return content.removeprefix("\ufeff")


def _content_lines(text):
    """Return ``[(line_number, line), ...]`` without blank lines and '#' comment lines."""
    lines = (line.rstrip("\n") for line in io.StringIO(text, newline=None))
    return [
        (number, line)
        for number, line in enumerate(lines, start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]


def _short(value):
    """Return ``repr(value)``, cut to about 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _names(names):
    """Return ``"'a', 'b'"`` for ``['a', 'b']``."""
    return ", ".join(repr(name) for name in names)


def _finite(number, original, where):
    """Return ``number`` if finite; else raise DatasetError saying NaN or infinite."""
    if math.isnan(number):
        raise DatasetError(f"NaN is not allowed: {_short(original)}", **where)
    if math.isinf(number):
        raise DatasetError(f"infinite value is not allowed: {_short(original)}", **where)
    return number


def _split_value(value, where):
    """Return ``value`` as 'train' or 'test' (case-insensitive); else raise DatasetError."""
    if not isinstance(value, str) or value.strip().lower() not in SPLIT_VALUES:
        raise DatasetError(f"split must be 'train' or 'test', got {_short(value)}", **where)
    return value.strip().lower()


def _resolve_measurement(present, measurement, noun, where):
    """Return the measurement kind given the column (or key) names ``present``.

    With ``measurement=None`` the kind whose columns appear is chosen; the chosen kind's columns
    must all be present. Columns of the other kind are ignored when ``measurement`` is given.
    """
    if measurement is None:
        kinds = [kind for kind, columns in MEASUREMENT_COLUMNS.items() if present.intersection(columns)]
        if len(kinds) > 1:
            raise DatasetError(
                f"both measurement {noun}s are present, 'L' (cable) and 'x', 'y', 'z' (position); "
                "pass measurement='cable' or measurement='position'",
                **where,
            )
        if not kinds:
            raise DatasetError(
                f"missing measurement {noun}(s): 'L' (cable) or 'x', 'y', 'z' (position)", **where
            )
        measurement = kinds[0]
    missing = [column for column in MEASUREMENT_COLUMNS[measurement] if column not in present]
    if missing:
        raise DatasetError(f"missing {noun}(s) {_names(missing)} for measurement {measurement!r}", **where)
    return measurement


# --- CSV -------------------------------------------------------------------------------------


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
    angle_scale = _unit_scale("angle_unit", angle_unit)
    length_scale = _unit_scale("length_unit", length_unit)
    n_joints = _check_count("n_joints", n_joints, 1)
    if measurement is not None:
        _check_measurement(measurement)
    lines = _content_lines(_load_text(source))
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
                f"expected {len(names)} cells separated by {_DELIMITER_NAMES[delimiter]} (as in the header), "
                f"got {len(cells)}", row=row, line=line
            )
        for k, name in enumerate(wanted):
            values[row - 1, k] = _csv_number(cells[columns[name]], {"row": row, "line": line, "column": name})
        if split is not None:
            split.append(_split_value(cells[columns["split"]], {"row": row, "line": line, "column": "split"}))
    if split is not None and "train" not in split:
        raise DatasetError("no row has split 'train'; at least one training row is needed", column="split")
    joints, measurements = values[:, :n_joints] * angle_scale, values[:, n_joints:] * length_scale
    return Dataset(joints, measurements, measurement, split)


def _header_delimiter(header):
    """The delimiter of a header line: ``,``, ``;`` or tab, whichever it holds most (``,`` on a
    tie), or None (runs of spaces) when it holds none of them but several words."""
    delimiter = max(_DELIMITERS, key=header.count)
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
        raise DatasetError(f"not a number: {_short(cell)}", **where) from None
    return _finite(number, cell, where)


def _csv_header(names, n_joints, measurement, line, delimiter=","):
    """Check the header cells; return the measurement kind and ``{column: cell index}``."""
    expected = (
        f"expected q1..q{n_joints} (n_joints={n_joints}), then L (cable) or x, y, z (position), "
        "and optionally split"
    )
    if all(_is_number(name) for name in names):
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
        other = sorted({_DELIMITER_NAMES[d] for d in (*_DELIMITERS, None) if d != delimiter
                        and any((d or " ") in cell for cell in unknown)})
        hint = (f"; the header was split at {_DELIMITER_NAMES[delimiter]}, but the cells hold {' and '.join(other)}: "
                "use one delimiter (commas, semicolons, tabs or spaces) throughout") if other else ""
        raise DatasetError(f"unknown column(s) {_names(unknown)}; {expected}{hint}", line=line)
    missing = [f"q{j}" for j in range(1, n_joints + 1) if f"q{j}" not in columns]
    if missing:
        raise DatasetError(f"missing column(s) {_names(missing)} (n_joints={n_joints})", line=line)
    return _resolve_measurement(set(columns), measurement, "column", {"line": line}), columns


def _is_number(text):
    """Return True if ``float(text)`` succeeds."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_csv(dataset, path_or_file, *, angle_unit="deg", length_unit="mm") -> None:
    """Write a data set as CSV that :func:`read_csv` reads back.

    Values are written with ``repr``, so they round-trip exactly in rad and mm (in deg or m to
    within about one unit in the last place).

    Parameters
    ----------
    dataset : Dataset
        Data to write; the header is ``q1..q{n_joints}``, the measurement columns, and ``split``
        when ``dataset.split`` is set.
    path_or_file : str, path-like or text file object
        Where to write; a file object should be opened with ``newline=""``.
    angle_unit : {'deg', 'rad'}
        Unit of the written joint angles.
    length_unit : {'mm', 'm'}
        Unit of the written measurements.
    """
    angle_scale = _unit_scale("angle_unit", angle_unit)
    length_scale = _unit_scale("length_unit", length_unit)
    header = [f"q{j}" for j in range(1, dataset.n_joints + 1)]
    header += MEASUREMENT_COLUMNS[dataset.measurement]
    values = np.hstack([dataset.joints / angle_scale, dataset.measurements / length_scale]).tolist()
    rows = [[repr(value) for value in row] for row in values]
    if dataset.split is not None:
        header.append("split")
        for row, split in zip(rows, dataset.split.tolist()):
            row.append(split)
    if isinstance(path_or_file, (str, os.PathLike)):
        with open(path_or_file, "w", newline="", encoding="utf-8") as file:
            _write_rows(file, header, rows)
    else:
        _write_rows(path_or_file, header, rows)


def _write_rows(file, header, rows):
    """Write the header and rows to an open text file."""
    writer = csv.writer(file, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)


# --- JSON ------------------------------------------------------------------------------------


def read_json(source, *, measurement=None, angle_unit=None, length_unit=None, n_joints=6) -> Dataset:
    """Read a data set from JSON (format in the module docstring).

    Keywords win when given; when left at None the document's own ``"measurement"``,
    ``"angle_unit"`` and ``"length_unit"`` keys are used, and failing those the measurement is
    inferred from the first sample and the units are deg and mm.

    Parameters
    ----------
    source : str, path-like, bytes or file object
        A file path, or the file content as bytes or as a str containing a newline (a str
        without a newline is a path).
    measurement : {'cable', 'position'}, optional
        Expected kind; its keys must be present in every sample (the other kind's are ignored).
    angle_unit : {'deg', 'rad'}, optional
        Unit of ``"q"``.
    length_unit : {'mm', 'm'}, optional
        Unit of ``"L"`` and ``"xyz"``.
    n_joints : int
        Length of each ``"q"``.

    Returns
    -------
    Dataset
        Joint angles in rad, measurements in mm, rows in sample order.

    Raises
    ------
    DatasetError
        If the content is not valid; the error names the sample as ``row`` (1-based) and the
        JSON path as ``field``, e.g. ``samples[3].q[2]`` with row 4 and column 'q3'.
    ValueError
        If a keyword has an unknown value.
    """
    n_joints = _check_count("n_joints", n_joints, 1)
    for name, unit in (("angle_unit", angle_unit), ("length_unit", length_unit)):
        if unit is not None:
            _unit_scale(name, unit)
    if measurement is not None:
        _check_measurement(measurement)
    text = _load_text(source)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"not valid JSON: {exc.msg} (column {exc.colno})", line=exc.lineno) from None
    samples, prefix, meta = _json_document(document)
    angle_unit = _json_option(meta, "angle_unit", angle_unit, "deg", partial(_unit_scale, "angle_unit"))
    length_unit = _json_option(meta, "length_unit", length_unit, "mm", partial(_unit_scale, "length_unit"))
    measurement = _json_option(meta, "measurement", measurement, None, _check_measurement)
    joints, measurements, split = [], [], []
    has_split = isinstance(samples[0], dict) and "split" in samples[0]
    for i, sample in enumerate(samples):
        where = {"row": i + 1, "field": f"{prefix}[{i}]"}
        keys = _json_sample_keys(sample, has_split, where)
        measurement = _resolve_measurement(keys, measurement, "key", where)
        joints.append(_json_vector(sample, "q", [f"q{j}" for j in range(1, n_joints + 1)], where))
        measurements.append(_json_measurement(sample, measurement, where))
        if has_split:
            field = f"{where['field']}.split"
            split.append(_split_value(sample["split"], {**where, "column": "split", "field": field}))
    if has_split and "train" not in split:
        raise DatasetError("no sample has split 'train'; at least one training sample is needed",
                           column="split", field=prefix or None)
    joints = np.array(joints) * _unit_scale("angle_unit", angle_unit)
    measurements = np.array(measurements) * _unit_scale("length_unit", length_unit)
    return Dataset(joints, measurements, measurement, split if has_split else None)


def _json_document(document):
    """Return ``(samples, path prefix, metadata dict)`` of a parsed JSON document."""
    if isinstance(document, list):
        samples, prefix, meta = document, "", {}
    elif isinstance(document, dict):
        unknown = [key for key in document if key not in _JSON_TOP_KEYS]
        if unknown:
            raise DatasetError(
                f"unknown key(s) {_names(unknown)}; expected 'samples' and optionally "
                "'measurement', 'angle_unit', 'length_unit'"
            )
        if "samples" not in document:
            raise DatasetError("missing key 'samples'", field="samples")
        samples, prefix, meta = document["samples"], "samples", document
        if not isinstance(samples, list):
            raise DatasetError(f"expected a list of samples, got {_short(samples)}", field="samples")
    else:
        raise DatasetError(
            f"expected a JSON object with 'samples' or a list of samples, got {_short(document)}"
        )
    if not samples:
        raise DatasetError("no samples", field=prefix or None)
    return samples, prefix, meta


def _json_option(meta, key, keyword, default, check):
    """Return ``keyword`` if given, else the document's ``meta[key]`` if present, else ``default``.

    ``check(value)`` validates the document's value; its ValueError becomes a DatasetError
    naming the field ``key``.
    """
    if keyword is not None:
        return keyword
    if key not in meta:
        return default
    try:
        check(meta[key])
    except ValueError as exc:
        raise DatasetError(str(exc), field=key) from None
    return meta[key]


def _json_sample_keys(sample, has_split, where):
    """Check a sample's keys; return them with 'xyz' expanded into 'x', 'y', 'z'."""
    if not isinstance(sample, dict):
        raise DatasetError(f"expected an object with 'q' and 'L' or 'xyz', got {_short(sample)}", **where)
    unknown = [key for key in sample if key not in _JSON_SAMPLE_KEYS]
    if unknown:
        raise DatasetError(f"unknown key(s) {_names(unknown)}; expected {_names(_JSON_SAMPLE_KEYS)}", **where)
    if ("split" in sample) != has_split:
        raise DatasetError("'split' must be given in all samples or in none (the first sample "
                           f"{'has' if has_split else 'has no'} 'split')", **where)
    keys = set(sample)
    if "xyz" in keys:
        if keys.intersection("xyz"):
            raise DatasetError("give either 'xyz' or 'x', 'y', 'z', not both", **where)
        keys.update("xyz")
    return keys


def _json_measurement(sample, measurement, where):
    """Return the measured values of a sample as a list of m floats."""
    if measurement == "position" and "xyz" in sample:
        return _json_vector(sample, "xyz", ["x", "y", "z"], where)
    return [
        _json_number(sample[name], {"row": where["row"], "column": name, "field": f"{where['field']}.{name}"})
        for name in MEASUREMENT_COLUMNS[measurement]
    ]


def _json_vector(sample, key, columns, where):
    """Return ``sample[key]``, a list of ``len(columns)`` numbers, as floats."""
    path = f"{where['field']}.{key}"
    if key not in sample:
        raise DatasetError(f"missing key {key!r}", row=where["row"], field=path)
    value = sample[key]
    if not isinstance(value, list) or len(value) != len(columns):
        got = f"a list of {len(value)}" if isinstance(value, list) else _short(value)
        raise DatasetError(
            f"expected a list of {len(columns)} numbers, got {got}", row=where["row"], field=path
        )
    return [
        _json_number(item, {"row": where["row"], "column": column, "field": f"{path}[{k}]"})
        for k, (item, column) in enumerate(zip(value, columns))
    ]


def _json_number(value, where):
    """Return the JSON number ``value`` as a finite float; else raise DatasetError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DatasetError(f"not a number: {_short(value)}", **where)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    return _finite(number, value, where)


# --- any format ------------------------------------------------------------------------------


def read_dataset(source, *, filename=None, **kw) -> Dataset:
    """Read a data set from CSV or JSON.

    The format follows the suffix (``.csv``, ``.json``) of ``filename`` or else of the source
    path; otherwise the content decides: JSON if its first non-space character is ``{`` or
    ``[``, CSV if its first line holds a ``,``, ``;`` or tab, or is a space-separated header
    (with ``q1``) or row of numbers.

    Parameters
    ----------
    source : str, path-like, bytes or file object
        As for :func:`read_csv`.
    filename : str, optional
        Name of the file the content came from (e.g. an upload), used for its suffix.
    **kw
        Passed to :func:`read_csv` or :func:`read_json`.

    Returns
    -------
    Dataset

    Raises
    ------
    DatasetError
        If the content is neither CSV nor JSON, or is not valid.
    """
    path = _as_path(source) if filename is None else Path(filename)
    suffix = "" if path is None else path.suffix.lower()
    text = _load_text(source)
    reader = {".csv": read_csv, ".json": read_json}.get(suffix) or _sniff_reader(text)
    return reader(io.StringIO(text), **kw)


def _sniff_reader(text):
    """Return read_json or read_csv according to the content; raise DatasetError if neither."""
    if text.lstrip()[:1] in ("{", "["):
        return read_json
    lines = _content_lines(text)
    if not lines or any(delimiter in lines[0][1] for delimiter in _DELIMITERS) or _spaced_table(lines[0][1]):
        return read_csv
    raise DatasetError(
        f"{_NOT_CSV_OR_JSON}: the first line has no ',', ';' or tab, is no space-separated header "
        "(q1 q2 ...) or row of numbers, and the content does not start with '{' or '['",
        line=lines[0][0],
    )


def _spaced_table(line):
    """True for a first line that is a space-separated header holding ``q1`` or a row of numbers."""
    words = line.split()
    return len(words) > 1 and ("q1" in (w.lower() for w in words) or all(_is_number(w) for w in words))


# --- splits and checks -----------------------------------------------------------------------


def split_indices(n, *, test_fraction=0.2, seed=0, split=None) -> tuple[np.ndarray, np.ndarray]:
    """Split row numbers ``0 .. n-1`` into training and test rows.

    Parameters
    ----------
    n : int
        Number of rows, >= 1.
    test_fraction : float
        Share of test rows, ``0 <= test_fraction < 1``; ``ceil(test_fraction * n)`` rows are
        drawn (982 rows at 0.2: 197 test). Ignored when ``split`` is given.
    seed : int or numpy.random.Generator
        Seed of ``numpy.random.default_rng``. Ignored when ``split`` is given.
    split : array-like of str, shape (n,), optional
        A fixed split (e.g. ``Dataset.split``), used as is.

    Returns
    -------
    train, test : ndarray of int
        Sorted, disjoint row numbers that together cover ``0 .. n-1``; ``train`` is not empty.

    Raises
    ------
    ValueError
        If ``test_fraction`` is out of range or leaves no training row, or ``split`` is invalid
        or has no 'train' entry.
    """
    n = _check_count("n", n, 1)
    if split is not None:
        split = _check_split(split, n)
        train, test = np.flatnonzero(split == "train"), np.flatnonzero(split == "test")
        if train.size == 0:
            raise ValueError("split has no 'train' entry; at least one training row is needed")
        return train, test
    is_real = isinstance(test_fraction, numbers.Real) and not isinstance(test_fraction, bool)
    if not is_real or not 0 <= test_fraction < 1:
        raise ValueError(f"test_fraction must be a number with 0 <= test_fraction < 1, got {test_fraction!r}")
    n_test = int(np.ceil(float(test_fraction) * n - 1e-9))  # 0.2 * 120 is 24, not 25
    if n_test >= n:
        raise ValueError(f"test_fraction={test_fraction!r} leaves no training row out of n={n}")
    permutation = np.random.default_rng(seed).permutation(n)
    return np.sort(permutation[n_test:]), np.sort(permutation[:n_test])


def check_dataset(dataset, *, joint_limits=None, n_parameters=None, joint_names=None) -> None:
    """Check that a data set suits a robot and an identification.

    Parameters
    ----------
    dataset : Dataset
        Data to check.
    joint_limits : array-like, shape (n_joints, 2), optional
        ``[lower, upper]`` per joint, rad (±inf for an unlimited joint).
    n_parameters : int, optional
        Number of parameters to identify; the readings of the training rows (rows whose split
        is not 'test', or all rows without a split; ``dim`` readings per row: 1 cable length or
        3 position coordinates) must be at least as many.
    joint_names : sequence of str, optional
        Column names used in messages, default ``q1 .. q{n_joints}``.

    Raises
    ------
    DatasetError
        If a joint angle lies outside its limits (naming the first such row and column), or
        there are too few training readings.
    ValueError
        If an argument has a wrong shape or value.
    """
    names = [f"q{j}" for j in range(1, dataset.n_joints + 1)] if joint_names is None else list(joint_names)
    if len(names) != dataset.n_joints:
        raise ValueError(f"joint_names must have {dataset.n_joints} names, got {len(names)}")
    if joint_limits is not None:
        _check_within_limits(dataset.joints, _check_joint_limits(joint_limits, dataset.n_joints), names)
    if n_parameters is not None:
        _check_enough_rows(dataset, _check_count("n_parameters", n_parameters, 0))


def _check_joint_limits(value, n_joints):
    """Return joint limits as a read-only float64 array of shape (n_joints, 2), rad.

    Raises
    ------
    ValueError
        If the shape differs, a limit is NaN, or a lower limit exceeds its upper limit.
    """
    limits = _check_float_array("joint_limits", value, (n_joints, 2), allow_inf=True)
    bad = np.flatnonzero(limits[:, 0] > limits[:, 1])
    if bad.size:
        raise ValueError(f"joint_limits row {bad[0] + 1} has lower > upper: {limits[bad[0]].tolist()}")
    return limits


def _check_within_limits(joints, limits, names):
    """Raise DatasetError naming the first row and column of ``joints`` outside ``limits``.

    Parameters
    ----------
    joints : ndarray, shape (N, n_joints)
        Joint angles, rad.
    limits : ndarray, shape (n_joints, 2)
        ``[lower, upper]`` per joint, rad.
    names : list of str
        Column names of the joints.
    """
    outside = (joints < limits[:, 0]) | (joints > limits[:, 1])
    rows = np.flatnonzero(outside.any(axis=1))
    if rows.size == 0:
        return
    i = rows[0]
    j = np.flatnonzero(outside[i])[0]
    value, (lower, upper) = np.rad2deg(joints[i, j]), np.rad2deg(limits[j])
    excess = f"{lower - value:.3g} deg below" if value < lower else f"{value - upper:.3g} deg above"
    raise DatasetError(
        f"{value:.6g} deg is outside the robot's limits [{lower:.6g}, {upper:.6g}] deg "
        f"({excess} the limit; {rows.size} row(s) in all are outside the limits)",
        row=int(i) + 1,
        column=names[j],
    )


def rows_needed(n_parameters: int, dim: int) -> int:
    """Fewest rows (poses) whose ``dim`` readings each reach ``n_parameters`` readings."""
    return -(-int(n_parameters) // int(dim))


def readings_text(n_rows: int, dim: int, rows: str = "rows") -> str:
    """``'30 rows (90 readings, 3 per row)'`` or ``'96 rows (96 readings)'`` (``rows`` names them)."""
    return f"{n_rows} {rows} ({n_rows * dim} readings{f', {dim} per row' if dim > 1 else ''})"


def _check_enough_rows(dataset, n_parameters):
    """Raise DatasetError if the training rows give fewer readings than ``n_parameters``."""
    if dataset.split is None:
        n_train, note = len(dataset), ""
    else:
        n_train = int(np.count_nonzero(dataset.split != "test"))
        note = " (rows with split 'test' not counted)"
    if n_train * dataset.dim < n_parameters:
        raise DatasetError(
            f"too few readings: {readings_text(n_train, dataset.dim)} for training but {n_parameters} "
            f"parameters to identify; need at least {rows_needed(n_parameters, dataset.dim)} training rows "
            f"({n_parameters} readings){note}"
        )


def check_measurement_values(dataset) -> None:
    """Raise DatasetError naming the first row with a cable length that is not positive (mm)."""
    if dataset.measurement != "cable" or not len(dataset):
        return
    bad = np.flatnonzero(dataset.measurements[:, 0] <= 0)
    if bad.size:
        i = int(bad[0])
        raise DatasetError(f"a cable length must be positive, got {dataset.measurements[i, 0]:g} mm "
                           f"({bad.size} row(s) in all)", row=i + 1, column="L")


def check_distinct_poses(dataset, n_parameters: int) -> None:
    """Raise DatasetError when the distinct poses give fewer readings than ``n_parameters``.

    Repeated poses add no rank: 120 copies of one pose identify nothing, yet a fit on them
    reaches a training error of 0. A pose gives ``dataset.dim`` readings (1 cable length, 3
    coordinates). The message names the first repeated row and its original.
    """
    unique, first, inverse = np.unique(dataset.joints, axis=0, return_index=True, return_inverse=True)
    if len(unique) * dataset.dim >= n_parameters:
        return
    inverse = np.asarray(inverse).ravel()
    repeated = np.flatnonzero(first[inverse] != np.arange(len(dataset)))
    where = {}
    if repeated.size:
        i = int(repeated[0])
        where = {"row": i + 1}
        note = f"it repeats row {int(first[inverse[i]]) + 1}; "
    else:
        note = ""
    readings = f" ({len(unique) * dataset.dim} readings)" if dataset.dim > 1 else ""
    raise DatasetError(f"{note}only {len(unique)} distinct pose(s){readings} among {len(dataset)} rows, "
                       f"{rows_needed(n_parameters, dataset.dim)} needed ({n_parameters} readings) to identify "
                       f"the parameters (the data has no rank)", **where)


def check_units(dataset, *, angle_unit: str, length_unit: str) -> None:
    """Raise DatasetError when the values do not look like their declared units.

    Joint angles of a calibration session span tens of degrees: all within +-pi in a file declared
    in degrees means radians. A cable length or a position under 10 mm everywhere in a file
    declared in mm means metres; over 100 m in a file declared in metres means mm.
    """
    if not len(dataset):
        return
    peak_rad = float(np.max(np.abs(dataset.joints)))
    if angle_unit == "deg" and np.degrees(peak_rad) <= np.pi + 1e-9 and np.degrees(np.ptp(dataset.joints)) > 0:
        raise DatasetError(f"every joint angle lies within +-{np.degrees(peak_rad):.3g}, inside +-pi: "
                           "the angles look like radians, not the declared degrees; give angle_unit=rad "
                           "(or confirm the units are intended)", column="q1..q6")
    if angle_unit == "rad" and peak_rad > 4 * np.pi:
        raise DatasetError(f"a joint angle of {peak_rad:.4g} rad is beyond 2 turns: the angles look like "
                           "degrees, not the declared radians; give angle_unit=deg "
                           "(or confirm the units are intended)", column="q1..q6")
    peak_mm = float(np.max(np.abs(dataset.measurements)))
    columns = "L" if dataset.measurement == "cable" else "x,y,z"
    if length_unit == "mm" and peak_mm < 10.0:
        raise DatasetError(f"every measurement is under {peak_mm:.3g} mm: the lengths look like metres, not "
                           "the declared mm; give length_unit=m (or confirm the units are intended)",
                           column=columns)
    if length_unit == "m" and peak_mm > 1e5:
        raise DatasetError(f"a measurement of {peak_mm / 1000:.4g} m is beyond 100 m: the lengths look like "
                           "mm, not the declared metres; give length_unit=mm "
                           "(or confirm the units are intended)", column=columns)


def training_rows(dataset, test_fraction: float = 0.2) -> int:
    """Rows a run trains on: the split column's 'train' rows, else ``n - ceil(test_fraction n)``."""
    if dataset.split is not None:
        return int(np.count_nonzero(dataset.split != "test"))
    return len(dataset) - int(np.ceil(test_fraction * len(dataset)))
