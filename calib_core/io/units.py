"""The units a data file may declare, and their factors to rad and mm."""

from __future__ import annotations

import math

UNIT_SCALES = {  # factor from the unit to rad or mm
    "angle_unit": {"deg": math.pi / 180.0, "rad": 1.0},
    "length_unit": {"mm": 1.0, "m": 1000.0},
}


def unit_scale(name, unit):
    """Return the factor that turns values in ``unit`` into rad or mm; ``name`` is
    ``'angle_unit'`` or ``'length_unit'``."""
    table = UNIT_SCALES[name]
    if not isinstance(unit, str) or unit not in table:
        choices = " or ".join(repr(key) for key in table)
        raise ValueError(f"{name} must be {choices}, got {unit!r}")
    return table[unit]
