"""Checks of the values read from a data file, shared by the CSV and JSON readers."""

from __future__ import annotations

import math

from calib_core.io.dataset import MEASUREMENT_COLUMNS, SPLIT_VALUES
from calib_core.io.errors import DatasetError


def short(value):
    """Return ``repr(value)``, cut to about 40 characters."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def names_text(names):
    """Return ``"'a', 'b'"`` for ``['a', 'b']``."""
    return ", ".join(repr(name) for name in names)


def finite(number, original, where):
    """Return ``number`` if finite; else raise DatasetError saying NaN or infinite."""
    if math.isnan(number):
        raise DatasetError(f"NaN is not allowed: {short(original)}", **where)
    if math.isinf(number):
        raise DatasetError(f"infinite value is not allowed: {short(original)}", **where)
    return number


def split_value(value, where):
    """Return ``value`` as 'train' or 'test' (case-insensitive); else raise DatasetError."""
    if not isinstance(value, str) or value.strip().lower() not in SPLIT_VALUES:
        raise DatasetError(f"split must be 'train' or 'test', got {short(value)}", **where)
    return value.strip().lower()


def resolve_measurement(present, measurement, noun, where):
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
        raise DatasetError(f"missing {noun}(s) {names_text(missing)} for measurement {measurement!r}", **where)
    return measurement
