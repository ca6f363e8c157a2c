"""Shared fixtures: the real measurements beside the repo, skipped when absent."""
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
LASERTRACKER = SHARED_DATA / "irb120-lasertracker"


@pytest.fixture(scope="session")
def lasertracker_dir() -> Path:
    if not (LASERTRACKER / "joints_deg.txt").is_file():
        pytest.skip(f"real data not found at {LASERTRACKER} (../shared is not beside the repo)")
    return LASERTRACKER


@pytest.fixture(scope="session")
def real_position(lasertracker_dir):
    from calib_core.lasertracker import read_lasertracker
    return read_lasertracker(lasertracker_dir, smr=1)
