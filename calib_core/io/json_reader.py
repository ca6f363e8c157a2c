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
ignored. Two more layouts, told by the first sample, as in CSV:

* several targets: every sample has a ``"target"`` (a name or a number) and ``"xyz"``; samples with
  equal ``"q"`` are one pose, which has one sample per target (see
  :mod:`~calib_core.io.target_rows`);
* 6-DoF poses: every sample has ``"xyz"`` and either ``"quat"`` (``[w, x, y, z]``) or ``"rxyz"``
  (degrees, or the ``angle_unit``, ``R = Rz(rz) Ry(ry) Rx(rx)``), the same key in all samples (see
  :mod:`~calib_core.io.orientation`).

Errors raise :class:`~calib_core.io.errors.DatasetError` naming the sample as the row and the
JSON path of the bad value as the field.
"""

from __future__ import annotations

import json
import math
from functools import partial

import numpy as np

from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, MEASUREMENT_COLUMNS, Dataset, check_count, check_measurement
from calib_core.io.errors import DatasetError
from calib_core.io.orientation import (ANGLE_COLUMNS, QUATERNION_COLUMNS, angle_rotations, pose_measurements,
                                       quaternion_rotations)
from calib_core.io.source import load_text
from calib_core.io.target_rows import group_targets, target_name
from calib_core.io.units import unit_scale
from calib_core.io.values import finite, names_text, resolve_measurement, short, split_value

_JSON_TOP_KEYS = ("samples", "measurement", "angle_unit", "length_unit")
_JSON_SAMPLE_KEYS = {   # per layout: one value per pose, several targets, 6-DoF poses
    "wide": ("q", "L", "xyz", "x", "y", "z", "split"),
    "targets": ("q", "target", "xyz", "x", "y", "z", "split"),
    "pose": ("q", "xyz", "x", "y", "z", "quat", "rxyz", "split"),
}
_JSON_ALL_OR_NONE = ("split", "target", "quat", "rxyz")   # keys in every sample or in none
_ORIENTATION_KEYS = {"quat": QUATERNION_COLUMNS, "rxyz": ANGLE_COLUMNS}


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
    measurement : {'cable', 'position', 'pose'}, optional
        Expected kind; its keys must be present in every sample (the other kind's are ignored:
        6-DoF samples read as 'position' give their positions).
    angle_unit : {'deg', 'rad'}, optional
        Unit of ``"q"`` (and of ``"rxyz"``).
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
    first = samples[0] if isinstance(samples[0], dict) else {}
    layout = ("targets" if "target" in first else
              "pose" if measurement == "pose" or first.keys() & _ORIENTATION_KEYS else "wide")
    if layout == "targets" and measurement not in (None, "position"):
        raise DatasetError(f"samples with a 'target' hold positions ('xyz' per target), not measurement "
                           f"{measurement!r}", row=1, field=f"{prefix}[0]")
    if layout == "pose" and measurement == "cable":
        raise DatasetError("samples with 'quat' or 'rxyz' hold poses (or positions), not measurement 'cable'",
                           row=1, field=f"{prefix}[0]")
    joints, measured, split, wheres = [], [], [], []
    q = [f"q{j}" for j in range(1, n_joints + 1)]
    for i, sample in enumerate(samples):
        where = {"row": i + 1, "field": f"{prefix}[{i}]"}
        keys = _json_sample_keys(sample, layout, first, where)
        if layout == "wide":
            measurement = resolve_measurement(keys, measurement, "key", where)
        else:
            resolve_measurement(keys, "position", "key", where)          # x, y, z are there
        joints.append(_json_vector(sample, "q", q, where))
        measured.append(_json_sample_values(sample, layout, measurement, where))
        wheres.append(where)
        if "split" in first:
            split.append(split_value(sample["split"], {**where, "column": "split", "field": f"{where['field']}.split"}))
    if "split" in first and "train" not in split:
        raise DatasetError("no sample has split 'train'; at least one training sample is needed",
                           column="split", field=prefix or None)
    split = split if "split" in first else None
    angle_scale, length_scale = unit_scale("angle_unit", angle_unit), unit_scale("length_unit", length_unit)
    if layout == "targets":
        rows = [(where, tuple(joint), name, xyz, side) for where, joint, (name, xyz), side
                in zip(wheres, joints, measured, split or [None] * len(joints))]
        poses, points, split, targets, first_rows = group_targets(rows, q)
        return Dataset(poses * angle_scale, points * length_scale, "position", split, targets=targets,
                       source_rows=first_rows)
    joints = np.array(joints) * angle_scale
    if layout == "wide":
        return Dataset(joints, np.array(measured) * length_scale, measurement, split)
    xyz = np.array([values[:3] for values in measured]) * length_scale
    if measurement == "position":
        return Dataset(joints, xyz, "position", split)
    orientation = np.array([values[3:] for values in measured])
    key = "quat" if "quat" in first else "rxyz"
    R = (quaternion_rotations(orientation, [{**w, "field": f"{w['field']}.quat"} for w in wheres]) if key == "quat"
         else angle_rotations(orientation * angle_scale))
    return Dataset(joints, pose_measurements(xyz, R), "pose", split, orientation_weight=DEFAULT_ORIENTATION_WEIGHT)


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


def _json_sample_keys(sample, layout, first, where):
    """Check a sample's keys against the layout and the first sample; return them with 'xyz'
    expanded into 'x', 'y', 'z'."""
    if not isinstance(sample, dict):
        raise DatasetError(f"expected an object with 'q' and 'L' or 'xyz', got {short(sample)}", **where)
    for key in _JSON_ALL_OR_NONE:
        if (key in sample) != (key in first):
            raise DatasetError(f"{key!r} must be given in all samples or in none (the first sample "
                               f"{'has' if key in first else 'has no'} {key!r})", **where)
    allowed = _JSON_SAMPLE_KEYS[layout]
    unknown = [key for key in sample if key not in allowed]
    if unknown:
        raise DatasetError(f"unknown key(s) {names_text(unknown)}; expected {names_text(allowed)}", **where)
    if layout == "pose" and not first.keys() & _ORIENTATION_KEYS:
        raise DatasetError("missing key 'quat' ([w, x, y, z]) or 'rxyz' (deg) for measurement 'pose'", **where)
    if "quat" in sample and "rxyz" in sample:
        raise DatasetError("give either 'quat' or 'rxyz', not both", **where)
    keys = set(sample)
    if "xyz" in keys:
        if keys.intersection("xyz"):
            raise DatasetError("give either 'xyz' or 'x', 'y', 'z', not both", **where)
        keys.update("xyz")
    return keys


def _json_sample_values(sample, layout, measurement, where):
    """A sample's measured values: ``[L]`` or ``[x, y, z]`` (one value per pose), ``(target, [x, y,
    z])`` (several targets) or ``[x, y, z, *orientation]`` (6-DoF; positions only when
    ``measurement`` is 'position')."""
    if layout == "wide":
        return _json_measurement(sample, measurement, where)
    xyz = _json_measurement(sample, "position", where)
    if layout == "targets":
        return target_name(sample["target"], {"row": where["row"], "field": f"{where['field']}.target"}), xyz
    if measurement == "position":
        return xyz
    key = "quat" if "quat" in sample else "rxyz"
    return xyz + _json_vector(sample, key, list(_ORIENTATION_KEYS[key]), where)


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
