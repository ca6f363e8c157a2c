"""Planning a pose session and a several-target session through the real service (HTTP on
127.0.0.1, SQLite, a Huey worker): inline and as a plan job, the plan the ``armcal plan`` command
gives for the same data, every target above the floor, the CSV download, bad options named.

The several-target data are the real IRB120 laser-tracker poses (SMR1-3, SMR1's tool point given);
the pose data are simulated (``target_data.pose_csv``).
"""
from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import numpy as np
import pytest

from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.measurement import build_model
from calib_core.models.robots import load_robot

from .conftest import REPO, Service
from .target_data import lasertracker, long_csv, pose_csv
from .test_targets import TOOL

INLINE_MAX = 2000           # n x candidates above this run as a plan job on the worker
CANDIDATES = 400
INLINE_N, JOB_N = 4, 8      # 1600 inline, 3200 a plan job


@pytest.fixture(scope="module")
def svc(tmp_path_factory):
    service = Service(tmp_path_factory.mktemp("planning-targets"), plan_inline_max=INLINE_MAX)
    service.start_worker()
    yield service
    service.stop()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("files")
    return {"smr": long_csv(folder / "smr.csv", step=16), "pose": pose_csv(folder / "poses.csv", n=60)}


@pytest.fixture(scope="module")
def sessions(svc, files):
    smr = svc.upload(files["smr"].read_bytes(), filename="smr.csv", robot="irb120_mdh", tools=TOOL)
    pose = svc.upload(files["pose"].read_bytes(), filename="poses.csv", orientation_weight="2.5")
    assert smr.status_code == 201 and pose.status_code == 201, (smr.text, pose.text)
    return {"smr": smr.json()["id"], "pose": pose.json()["id"]}


def _plan(svc, session_id: int, **body):
    body = {"candidates": CANDIDATES, "seed": 1, **body}
    before = len(svc.client.get("/plans", params={"session_id": session_id}).json()["data"])
    r = svc.client.post(f"/sessions/{session_id}/plan", json=body, timeout=300)
    jobs = len(svc.client.get("/plans", params={"session_id": session_id}).json()["data"]) - before
    assert jobs == (body["n"] * body["candidates"] > INLINE_MAX), jobs          # the path the test means
    return r


def _command(*args) -> dict:
    """``armcal plan ... --json`` (the command line's plan of the same data)."""
    done = subprocess.run([sys.executable, "-m", "calib_core", "plan", "--candidates", str(CANDIDATES), "--seed", "1",
                           "--json", *args], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.parametrize("n", [INLINE_N, JOB_N], ids=["inline", "plan-job"])
def test_a_pose_session_is_planned_as_the_command_plans_it(svc, files, sessions, n):
    """n poses whose information (all six readings of a pose, at the session's orientation weight)
    beats as many random poses, the same poses ``armcal plan --measurement pose`` gives."""
    r = _plan(svc, sessions["pose"], n=n)
    assert r.status_code == 200, r.text
    plan = r.json()
    assert np.array(plan["joints_deg"]).shape == (n, 6) and plan["n_existing"] == 60
    assert (plan["measurement"], plan["readings_per_pose"], plan["orientation_weight"]) == ("pose", 6, 2.5)
    assert {"tool_rx", "tool_ry", "tool_rz"} <= set(plan["names"])
    assert plan["plan"]["log_det"] > plan["random"]["log_det"]
    assert plan["plan"]["mean_relative_sd"] < plan["random"]["mean_relative_sd"]
    command = _command("--measurement", "pose", "--existing", str(files["pose"]), "--orientation-weight", "2.5",
                       "--n", str(n))
    np.testing.assert_allclose(plan["joints_deg"], command["joints_deg"], atol=1e-6)
    assert plan["plan"]["log_det"] == pytest.approx(command["plan"]["log_det"], rel=1e-9)


@pytest.mark.parametrize("n", [INLINE_N, JOB_N], ids=["inline", "plan-job"])
def test_a_several_target_session_plans_every_target_above_the_floor(svc, files, sessions, n):
    """Every target's tool point (SMR1's given, the others guessed from the data) stays above the
    floor, and the plan is the command's with the same tool point."""
    floor = 300.0
    r = _plan(svc, sessions["smr"], n=n, floor=floor)
    assert r.status_code == 200, r.text
    plan = r.json()
    assert plan["targets"] == ["SMR1", "SMR2", "SMR3"] and plan["readings_per_pose"] == 9
    assert {"tool_x[SMR1]", "tool_x[SMR3]"} <= set(plan["names"])
    assert plan["plan"]["log_det"] > plan["random"]["log_det"]
    data, robot = lasertracker(step=16), load_robot("irb120_mdh")
    tools = build_model(robot, "position", data.joints, data.measurements, tool={"SMR1": (0.3, -4.0, 124.0)},
                        targets=data.targets).tools
    _, points = forward_tools(Chain.from_robot(robot), robot.parameter_vector, np.radians(plan["joints_deg"]), tools)
    assert points[:, :, 2].min() > floor, points[:, :, 2].min(axis=0)
    command = _command("--measurement", "position", "--robot", "irb120_mdh", "--existing", str(files["smr"]),
                       "--tool", TOOL, "--floor", str(floor), "--n", str(n))
    np.testing.assert_allclose(plan["joints_deg"], command["joints_deg"], atol=1e-6)


@pytest.mark.parametrize("n", [INLINE_N, JOB_N], ids=["inline", "plan-job"])
def test_the_csv_download_of_a_pose_plan(svc, sessions, n):
    plan = _plan(svc, sessions["pose"], n=n, seed=2).json()
    r = _plan(svc, sessions["pose"], n=n, seed=2, format="csv")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    assert f'filename="session{sessions["pose"]}-plan{n}.csv"' in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == [f"q{j}" for j in range(1, 7)] and len(rows) == n + 1
    np.testing.assert_allclose(np.array(rows[1:], dtype=float), plan["joints_deg"], atol=1e-6)


@pytest.mark.parametrize("body, field", [({"n": 0}, "n"), ({"n": INLINE_N, "criterion": "E"}, "criterion"),
                                         ({"n": INLINE_N, "model": "neural"}, "model"),
                                         ({"n": INLINE_N, "colour": 1}, "colour"),
                                         ({"n": INLINE_N, "floor": 2000}, "floor"),
                                         ({"n": JOB_N, "floor": 2000}, "floor")])
def test_a_bad_plan_option_of_a_pose_session_is_named(svc, sessions, body, field):
    r = svc.client.post(f"/sessions/{sessions['pose']}/plan", json={"candidates": CANDIDATES, **body}, timeout=300)
    assert r.status_code == 422 and field in r.text, r.text
