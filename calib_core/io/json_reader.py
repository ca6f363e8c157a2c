"""Read a data set from JSON.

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

Errors raise :class:`~calib_core.io.errors.DatasetError` naming the sample as the row and the
JSON path of the bad value as the field.
"""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np

from calib_core.io.dataset import MEASUREMENT_COLUMNS, Dataset, check_count, check_measurement
from calib_core.io.errors import DatasetError
from calib_core.io.source import load_text
from calib_core.io.units import unit_scale
from calib_core.io.values import finite, names_text, resolve_measurement, short, split_value

_JSON_TOP_KEYS = ("samples", "measurement", "angle_unit", "length_unit")
_JSON_SAMPLE_KEYS = ("q", "L", "xyz", "x", "y", "z", "split")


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
    n_joints = check_count("n_joints", n_joints, 1)
    for name, unit in (("angle_unit", angle_unit), ("length_unit", length_unit)):
        if unit is not None:
            unit_scale(name, unit)
    if measurement is not None:
        check_measurement(measurement)
    text = load_text(source)
    try:
        document = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DatasetError(f"not valid JSON: {exc.msg} (column {exc.colno})", line=exc.lineno) from None
    samples, prefix, meta = _json_document(document)
    angle_unit = _json_option(meta, "angle_unit", angle_unit, "deg", partial(unit_scale, "angle_unit"))
    length_unit = _json_option(meta, "length_unit", length_unit, "mm", partial(unit_scale, "length_unit"))
    measurement = _json_option(meta, "measurement", measurement, None, check_measurement)
    joints, measurements, split = [], [], []
    has_split = isinstance(samples[0], dict) and "split" in samples[0]
    for i, sample in enumerate(samples):
        where = {"row": i + 1, "field": f"{prefix}[{i}]"}
        keys = _json_sample_keys(sample, has_split, where)
        measurement = resolve_measurement(keys, measurement, "key", where)
        joints.append(_json_vector(sample, "q", [f"q{j}" for j in range(1, n_joints + 1)], where))
        measurements.append(_json_measurement(sample, measurement, where))
        if has_split:
            field = f"{where['field']}.split"
            split.append(split_value(sample["split"], {**where, "column": "split", "field": field}))
    if has_split and "train" not in split:
        raise DatasetError("no sample has split 'train'; at least one training sample is needed",
                           column="split", field=prefix or None)
    joints = np.array(joints) * unit_scale("angle_unit", angle_unit)
    measurements = np.array(measurements) * unit_scale("length_unit", length_unit)
    return Dataset(joints, measurements, measurement, split if has_split else None)


def _json_document(document):
    """Return ``(samples, path prefix, metadata dict)`` of a parsed JSON document."""
    if isinstance(document, list):
        samples, prefix, meta = document, "", {}
    elif isinstance(document, dict):
        unknown = [key for key in document if key not in _JSON_TOP_KEYS]
        if unknown:
            raise DatasetError(
                f"unknown key(s) {names_text(unknown)}; expected 'samples' and optionally "
                "'measurement', 'angle_unit', 'length_unit'"
            )
        if "samples" not in document:
            raise DatasetError("missing key 'samples'", field="samples")
        samples, prefix, meta = document["samples"], "samples", document
        if not isinstance(samples, list):
            raise DatasetError(f"expected a list of samples, got {short(samples)}", field="samples")
    else:
        raise DatasetError(
            f"expected a JSON object with 'samples' or a list of samples, got {short(document)}"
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
        raise DatasetError(f"expected an object with 'q' and 'L' or 'xyz', got {short(sample)}", **where)
    unknown = [key for key in sample if key not in _JSON_SAMPLE_KEYS]
    if unknown:
        raise DatasetError(f"unknown key(s) {names_text(unknown)}; expected {names_text(_JSON_SAMPLE_KEYS)}", **where)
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
        got = f"a list of {len(value)}" if isinstance(value, list) else short(value)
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
        raise DatasetError(f"not a number: {short(value)}", **where)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    return finite(number, value, where)
