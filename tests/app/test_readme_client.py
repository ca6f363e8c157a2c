"""The README's complete client script, taken from README.md and run as written against a real
``armcal serve --demo``: once on data where em is clearly best, once on data where the three
runs tie (then ``best_job_id`` is None and the script must still run)."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from calib_core.io.writer import write_csv
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

from .conftest import REPO, Service


def readme_script() -> str:
    """The first ``python`` block under the README's "Python client" heading."""
    text = (REPO / "README.md").read_text()
    section = text.split("\n## Python client\n", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "no python block in the README's 'Python client' section"
    return match.group(1)


# the demo's 14 runs, then three per script, on a 2-core machine shared with other work
pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """``armcal serve --demo`` with two workers, after the demo's runs (every method) finished."""
    svc = Service(tmp_path_factory.mktemp("readme-demo"), "--demo")
    svc.start_worker(workers=2)
    jobs = svc.client.get("/jobs", params={"limit": 100}).json()["data"]
    assert len(jobs) == 14
    for job in jobs:
        assert svc.wait_job(job["id"], timeout=400)["status"] == "succeeded"
    yield svc
    svc.stop()


def write_days(folder, n_poses: int, seed: int, nongeometric: bool) -> None:
    """cell3.csv and cell3-next-day.csv: two sessions of one simulated robot and setup."""
    data, _ = simulate(replace(PRESETS["laser-tracker"], n_poses=2 * n_poses), seed=seed, nongeometric=nongeometric)
    write_csv(data.subset(np.arange(n_poses)), folder / "cell3.csv")
    write_csv(data.subset(np.arange(n_poses, 2 * n_poses)), folder / "cell3-next-day.csv")


def run_script(demo, folder) -> str:
    (folder / "script.py").write_text(readme_script())
    env = {**os.environ, "ARMCAL_URL": demo.url}
    env.pop("ARMCAL_API_TOKEN", None)
    try:
        done = subprocess.run([sys.executable, "script.py"], cwd=folder, env=env, capture_output=True, text=True,
                              timeout=400)
    except subprocess.TimeoutExpired as exc:
        jobs = demo.client.get("/jobs", params={"limit": 5}).json()["data"]
        raise AssertionError(f"the README's script did not finish in 400 s:\n{exc.stdout}\njobs: {jobs}") from None
    assert done.returncode == 0, f"the README's script failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    assert (folder / "model.json").is_file() and "armcal_flange" in (folder / "arm.urdf").read_text()
    return done.stdout


def script_table(demo) -> dict:
    """The /compare answer of the script's three jobs (the newest session's)."""
    session = demo.client.get("/sessions").json()["data"][1]       # the script uploads cell3 then its next day
    assert session["name"] == "cell 3"
    jobs = sorted(demo.client.get("/jobs", params={"session_id": session["id"]}).json()["data"], key=lambda j: j["id"])
    assert [j["algorithm"] for j in jobs] == ["lm", "ann", "em"]            # the script's order
    return demo.client.get("/compare", params={"job_ids": ",".join(str(j["id"]) for j in jobs)}).json()


def test_readme_script_runs_against_the_demo(demo, tmp_path):
    write_days(tmp_path, 150, seed=2, nongeometric=True)     # compliance and harmonics: em beyond noise
    stdout = run_script(demo, tmp_path)
    table = script_table(demo)
    assert table["verdict"] == "best" and table["best_job_id"] == table["leader_job_id"], table
    leader = next(r for r in table["rows"] if r["job_id"] == table["leader_job_id"])
    assert re.search(rf"^{leader['algorithm']} [0-9.]+ best$", stdout, re.M), stdout
    assert "tied:" not in stdout


def test_readme_script_runs_on_a_tie(demo, tmp_path):
    write_days(tmp_path, 120, seed=2, nongeometric=False)    # geometry and noise only: lm and em tie
    stdout = run_script(demo, tmp_path)
    table = script_table(demo)
    assert table["verdict"] == "tied" and table["best_job_id"] is None, table
    tied = [r["algorithm"] for r in table["rows"] if r["job_id"] in table["tied_job_ids"]]
    assert len(tied) >= 2 and f"tied: {tied}" in stdout, stdout
