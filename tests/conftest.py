"""Shared fixtures: the real measurements beside the repo.

Absent, the tests that need them skip with the reason, except under CI (``CI=true``, as
``.ci/run`` is run) or ``ARMCAL_REQUIRE_DATA=1``: there a missing ../shared fails them.
"""
import os
from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
LASERTRACKER = SHARED_DATA / "irb120-lasertracker"


@pytest.fixture(scope="session")
def lasertracker_dir() -> Path:
    if not (LASERTRACKER / "joints_deg.txt").is_file():
        reason = f"real data not found at {LASERTRACKER} (../shared is not beside the repo)"
        if os.environ.get("CI") == "true" or os.environ.get("ARMCAL_REQUIRE_DATA") == "1":
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)
    return LASERTRACKER


@pytest.fixture(scope="session")
def real_position(lasertracker_dir):
    from calib_core.io.lasertracker import read_lasertracker
    return read_lasertracker(lasertracker_dir, smr=1)
