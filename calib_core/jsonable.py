"""Plain JSON data from what the library computes (numpy scalars and arrays, non-finite floats)."""
from __future__ import annotations

import numpy as np


def jsonable(value):
    """Plain JSON data: numpy scalars and arrays to Python, NaN and infinities to None.

    Dicts (keys to ``str``), lists and tuples (to lists) are converted recursively; anything
    else is returned as it is.
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
