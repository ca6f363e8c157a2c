"""Calibration methods by key; each module holds one method in the shared contract."""
from __future__ import annotations

from calib_core.methods.registry import (BASE_METHODS, REGISTRY, algorithm_keys, calibrator_class,
    make_calibrator)

__all__ = ["BASE_METHODS", "REGISTRY", "algorithm_keys", "calibrator_class", "make_calibrator"]
