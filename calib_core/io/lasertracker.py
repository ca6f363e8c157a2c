"""Readers for the laser-tracker folder format (whitespace tables, no header).

``joints_deg.txt`` (N, 6) in degrees and ``smr<k>_mm.txt`` (N, 3) in mm in the
tracker frame, rows matching; see ../shared/data/irb120-lasertracker. One
reflector gives a one-target position data set, several (``smr="all"`` or
``"1,3"``) one with a target ``SMR<k>`` per reflector.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from calib_core.io.dataset import Dataset


def folder_reflectors(folder: str | Path) -> list[int]:
    """Reflector numbers k of the folder's ``smr<k>_mm.txt`` files, ascending."""
    found = [re.fullmatch(r"smr(\d+)_mm\.txt", p.name) for p in Path(folder).iterdir()]
    return sorted(int(m.group(1)) for m in found if m)


def parse_smr(value, folder: str | Path) -> list[int] | int:
    """``--smr``: an int, ``"all"`` or a list ``"1,3"`` -> the reflector number(s) of ``folder``.

    An int (or one number) stays an int (a one-target data set); ValueError naming ``smr``
    for a number the folder lacks or bad text."""
    available = folder_reflectors(folder)
    if isinstance(value, int) and not isinstance(value, bool):
        wanted, single = [value], True
    elif isinstance(value, str) and value.strip().lower() == "all":
        wanted, single = available, False
    else:
        parts = [p.strip() for p in str(value).split(",")]
        if not all(p.isdigit() for p in parts):
            raise ValueError(f"smr: expected a reflector number, 'all' or a list such as '1,3', got {value!r}")
        wanted, single = [int(p) for p in parts], len(parts) == 1
        if len(set(wanted)) != len(wanted):
            raise ValueError(f"smr: a reflector is listed twice in {value!r}")
    missing = [k for k in wanted if k not in available]
    if missing or not wanted:
        raise ValueError(f"smr: {folder} has no smr{missing[0] if missing else ''}_mm.txt; it has "
                         f"{', '.join(f'smr{k}' for k in available) or 'no reflector file'}")
    return wanted[0] if single else wanted


def read_lasertracker(folder: str | Path, smr=1) -> Dataset:
    """Joints and reflector positions as a ``position`` Dataset (rad, mm).

    ``smr``: a reflector number (one target), ``"all"`` or a list ``"1,3"`` / ``[1, 3]``
    (targets ``SMR1``, ``SMR3``, columns side by side)."""
    folder = Path(folder)
    chosen = parse_smr(smr if not isinstance(smr, (list, tuple)) else ",".join(map(str, smr)), folder)
    joints = np.radians(np.loadtxt(folder / "joints_deg.txt", ndmin=2))
    numbers = [chosen] if isinstance(chosen, int) else chosen
    blocks = []
    for k in numbers:
        points = np.loadtxt(folder / f"smr{k}_mm.txt", ndmin=2)
        if len(joints) != len(points):
            raise ValueError(f"{folder}: {len(joints)} joint rows but {len(points)} rows of smr{k}")
        blocks.append(points)
    targets = None if isinstance(chosen, int) else tuple(f"SMR{k}" for k in numbers)
    return Dataset(joints=joints, measurements=np.concatenate(blocks, axis=1), measurement="position",
                   targets=targets)


def to_cable(dataset: Dataset, anchor) -> Dataset:
    """Cable lengths ``|y - anchor|`` from a one-target position Dataset; anchor (3,) mm, same frame."""
    if dataset.n_targets != 1:
        raise ValueError("to_cable: a cable reads one target; pick one with Dataset.target(name)")
    lengths = np.linalg.norm(dataset.measurements - np.asarray(anchor, dtype=float), axis=1)
    return Dataset(joints=dataset.joints, measurements=lengths[:, None], measurement="cable",
                   split=dataset.split)
