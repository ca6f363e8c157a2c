"""Readers for the laser-tracker folder format (whitespace tables, no header).

``joints_deg.txt`` (N, 6) in degrees and ``smr<k>_mm.txt`` (N, 3) in mm in the
tracker frame, rows matching; see ../shared/data/irb120-lasertracker.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from calib_core.io.dataset import Dataset


def read_lasertracker(folder: str | Path, smr: int = 1) -> Dataset:
    """Joints and one reflector's positions as a ``position`` Dataset (rad, mm)."""
    folder = Path(folder)
    joints = np.radians(np.loadtxt(folder / "joints_deg.txt", ndmin=2))
    points = np.loadtxt(folder / f"smr{smr}_mm.txt", ndmin=2)
    if len(joints) != len(points):
        raise ValueError(f"{folder}: {len(joints)} joint rows but {len(points)} rows of smr{smr}")
    return Dataset(joints=joints, measurements=points, measurement="position")


def to_cable(dataset: Dataset, anchor) -> Dataset:
    """Cable lengths ``|y - anchor|`` from a position Dataset; anchor (3,) mm, same frame."""
    lengths = np.linalg.norm(dataset.measurements - np.asarray(anchor, dtype=float), axis=1)
    return Dataset(joints=dataset.joints, measurements=lengths[:, None], measurement="cable",
                   split=dataset.split)
