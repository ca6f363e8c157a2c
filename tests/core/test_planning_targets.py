"""Planning for several targets and for pose data: a pose's information is that of all its readings
(every target's three, or a pose's position and orientation at the orientation weight), every target
stays above the floor, the plan counts readings per pose right, existing multi-target data give the
targets and their tool points; the armcal plan options --tool NAME=X,Y,Z and --measurement pose."""
import csv
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from calib_core.analysis.observability import indices
from calib_core.calibrate import estimate_orientation_weight
from calib_core.io.dataset import Dataset
from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.robots import load_robot
from calib_core.planning.optimal_poses import (PlanningRows, PlanSetup, format_plan, plan_poses, planning_model,
                                               pose_rows, random_poses)
from calib_core.planning.readings import nominal_readings
from calib_core.runspec import Setup

ROBOT = load_robot("irb120")
NAMES = ("SMR1", "SMR2", "SMR3")
TOOLS = np.array([[0.0, -4.0, 123.0], [75.0, 88.0, 216.0], [151.0, -4.0, 125.0]])
THREE = PlanSetup("position", Setup(tools=tuple(zip(NAMES, map(tuple, TOOLS)))), model="geometric")


def _one(k: int) -> PlanSetup:
    return PlanSetup("position", Setup(tool=tuple(TOOLS[k])), model="geometric")


def _pose(weight) -> PlanSetup:
    return PlanSetup("pose", Setup(tool=tuple(TOOLS[0]), orientation_weight=weight), model="geometric")


def _block(setup, q, names):
    """Information of poses q about ``names`` (the rows' other columns dropped)."""
    model = planning_model(ROBOT, setup, q)
    model = model.with_mask(model.params.fitted)
    G = pose_rows(model, q)
    cols = [model.names.index(n) for n in names]
    G = G[:, :, cols].reshape(-1, len(cols))
    return G.T @ G


def test_three_target_information_is_the_sum_of_each_targets():
    """The kinematic and tracker block of a pose's information with three targets is the sum of
    the one-target plans' (each target's three readings count, with its own tool point)."""
    q = random_poses(ROBOT, THREE, 25, seed=3, n_candidates=100)
    model = planning_model(ROBOT, THREE, q)
    assert model.targets == NAMES and model.dim == 9
    np.testing.assert_allclose(model.tools, TOOLS)
    shared = [n for n in model.params.names if not n.startswith("tool")]
    single = sum(_block(_one(k), q, shared) for k in range(3))
    np.testing.assert_allclose(_block(THREE, q, shared), single, rtol=1e-8, atol=1e-8)
    assert not np.allclose(_block(_one(0), q, shared), single, rtol=0.1)


def test_pose_rows_weigh_the_orientation_by_the_orientation_weight():
    q = random_poses(ROBOT, _pose(1.0), 12, seed=1, n_candidates=100)
    unit, heavy = (planning_model(ROBOT, _pose(w), q) for w in (1.0, 3.0))
    assert heavy.orientation_weight == 3.0 and unit.names == heavy.names
    assert "tool_rx" in unit.names and unit.dim == 12
    G1, G3 = PlanningRows(unit)(q), PlanningRows(heavy)(q)
    np.testing.assert_allclose(G3[:, :3], G1[:, :3], atol=1e-9)
    np.testing.assert_allclose(G3[:, 3:], 3.0 * G1[:, 3:], atol=1e-9)
    # a small rotation of the flange of theta deg moves the orientation rows by about weight * theta
    dq = np.zeros_like(q)
    dq[:, 5] = np.radians(0.01)
    moved = heavy.predict(None, q + dq) - heavy.predict(None, q)
    assert np.linalg.norm(moved[:, 3:], axis=1) == pytest.approx(np.full(len(q), 0.03), rel=1e-3)


def test_a_pose_counts_its_readings_in_the_plan():
    pose = plan_poses(ROBOT, _pose(2.0), 10, seed=0, n_candidates=300, refine=False)
    assert pose.readings_per_pose == 6 and pose.orientation_weight == 2.0 and pose.measurement == "pose"
    assert "pose data: 6 readings per pose (3 position, 3 orientation at 2 mm per degree)" in format_plan(pose)
    model = planning_model(ROBOT, _pose(2.0), pose.joints)
    G = pose_rows(model, pose.joints).reshape(-1, model.n)
    assert pose.names == model.names
    assert indices(G)["log_det"] == pytest.approx(pose.plan_indices["log_det"], rel=1e-6)
    assert pose.plan_indices["O1"] == pytest.approx(indices(G)["O1"] * np.sqrt(2.0), rel=1e-6)  # 12 rows, 6 readings
    three = plan_poses(ROBOT, THREE, 8, seed=0, n_candidates=300, refine=False)
    assert three.readings_per_pose == 9 and three.targets == NAMES
    assert "3 targets (SMR1, SMR2, SMR3): 9 readings per pose" in format_plan(three)
    assert three.to_dict()["targets"] == list(NAMES) and three.to_dict()["readings_per_pose"] == 9


def test_every_target_stays_above_the_floor():
    high = TOOLS.copy()
    high[2] = [0.0, 0.0, 450.0]             # a target far out on the flange axis
    setup = PlanSetup("position", Setup(tools=tuple(zip(NAMES, map(tuple, high)))), floor=250.0,
                      model="geometric")
    plan = plan_poses(ROBOT, setup, 15, seed=2, n_candidates=400)
    for q in (plan.joints, random_poses(ROBOT, setup, 15, seed=2, n_candidates=400)):
        _, p = forward_tools(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, high)
        assert np.all(p[:, :, 2] > 250.0)
    first_only = random_poses(ROBOT, replace(setup, setup=Setup(tool=tuple(high[0]))), 200, seed=2,
                              n_candidates=10)
    _, p = forward_tools(Chain.from_robot(ROBOT), ROBOT.parameter_vector, first_only, high)
    assert np.any(p[:, 2, 2] <= 250.0)       # the first tool point alone lets the far target dip


def test_three_target_plan_beats_random_poses_and_the_one_target_plan():
    three = plan_poses(ROBOT, THREE, 20, seed=4, n_candidates=800)
    assert three.plan_indices["log_det"] > three.random_indices["log_det"]
    assert three.plan_mean_sd < three.random_mean_sd
    one = plan_poses(ROBOT, _one(0), 20, seed=4, n_candidates=800)
    kin = [n for n in one.names if n in three.names and not n.startswith(("tool", "tracker"))]

    def kin_sd(setup, q):
        model = planning_model(ROBOT, setup, q)
        G = pose_rows(model, q).reshape(-1, model.n)
        sd = np.sqrt(np.diag(np.linalg.inv(G.T @ G)))
        return np.mean([sd[model.names.index(n)] for n in kin])

    assert kin_sd(THREE, three.joints) < 0.5 * kin_sd(_one(0), one.joints)
    assert three.plan_indices["condition_number_unit_columns"] < one.plan_indices["condition_number_unit_columns"]


def _truth_data(measurement, n, seed, weight=1.0):
    """Readings of a robot with perturbed kinematics at random poses (N, nj) rad, with noise."""
    rng = np.random.default_rng(seed)
    robot = replace(ROBOT, nominal=ROBOT.nominal.copy())
    robot.nominal[:, :2] += rng.normal(0.0, 0.5, size=(ROBOT.n_joints, 2))        # a, d mm
    robot.nominal[:, 2:4] += rng.normal(0.0, 0.002, size=(ROBOT.n_joints, 2))     # theta, alpha rad
    q = random_poses(ROBOT, THREE, n, seed=seed, n_candidates=10)
    tools = TOOLS if measurement == "position" else TOOLS[:1]
    y = nominal_readings(robot, measurement, q, tools, weight=weight)
    y[:, :3 * len(tools) if measurement == "position" else 3] += rng.normal(0.0, 0.05, size=(n, 3 * len(tools)))
    return Dataset(q, y, measurement, targets=NAMES if measurement == "position" else None,
                   orientation_weight=weight)


def test_existing_multi_target_data_give_the_targets_and_tool_points():
    data = _truth_data("position", 60, seed=5)
    setup = PlanSetup("position", Setup(), floor=80.0, model="geometric")
    plan = plan_poses(ROBOT, setup, 6, existing=data, seed=1, n_candidates=300)
    assert plan.targets == NAMES and plan.n_existing == 60 and plan.readings_per_pose == 9
    model = planning_model(ROBOT, setup, data.joints, data)
    np.testing.assert_allclose(model.tools, TOOLS, atol=5.0)          # guessed from the data
    rand = random_poses(ROBOT, setup, 30, seed=1, n_candidates=300, existing=data)
    _, p = forward_tools(Chain.from_robot(ROBOT), ROBOT.parameter_vector, rand, model.tools)
    assert np.all(p[:, :, 2] > 80.0)                 # the floor holds for every guessed tool point
    with pytest.raises(ValueError, match="tools: no target named 'SMR9'"):
        plan_poses(ROBOT, replace(setup, setup=Setup(tools=(("SMR9", (0.0, 0.0, 100.0)),))), 4, existing=data)


def test_auto_orientation_weight_comes_from_existing_pose_data():
    data = _truth_data("pose", 60, seed=6, weight=1.0)
    plan = plan_poses(ROBOT, _pose("auto"), 5, existing=data, seed=0, n_candidates=200, refine=False)
    expected = estimate_orientation_weight(data, ROBOT, _pose("auto").setup)
    assert plan.orientation_weight == pytest.approx(expected) and abs(expected - 1.0) > 0.2
    assert plan_poses(ROBOT, _pose("auto"), 5, seed=0, n_candidates=200, refine=False).orientation_weight == 1.0


def test_bad_target_setups_are_named():
    with pytest.raises(ValueError, match="tools: a tool point per target needs position data, not pose"):
        plan_poses(ROBOT, PlanSetup("pose", Setup(tools=(("SMR1", (0.0, 0.0, 118.0)),))), 4)
    with pytest.raises(ValueError, match="measurement: expected one of cable, position, pose"):
        plan_poses(ROBOT, PlanSetup("orientation"), 4)


def _plan(*args, cwd):
    return subprocess.run([sys.executable, "-m", "calib_core", "plan", "--candidates", "300", "--model",
                           "geometric", *args], capture_output=True, text=True, timeout=180, cwd=cwd)


def test_plan_command_for_several_targets_and_for_poses(tmp_path):
    tools = [a for name, t in zip(NAMES, TOOLS) for a in ("--tool", f"{name}={','.join(map(str, t))}")]
    done = _plan("--measurement", "position", *tools, "--n", "8", "--out", "p.csv", "--json", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    plan = json.loads(done.stdout)
    assert plan["targets"] == list(NAMES) and plan["readings_per_pose"] == 9
    assert "tool_x[SMR3]" in plan["names"]
    rows = list(csv.reader((tmp_path / "p.csv").open()))
    assert rows[0] == [f"q{j}" for j in range(1, 7)] and len(rows) == 9
    np.testing.assert_allclose(np.array(rows[1:], dtype=float), plan["joints_deg"], atol=1e-5)
    pose = _plan("--measurement", "pose", "--tool", "0,0,118", "--orientation-weight", "2.5", "--n", "6",
                 "--json", cwd=tmp_path)
    assert pose.returncode == 0, pose.stderr
    plan = json.loads(pose.stdout)
    assert plan["measurement"] == "pose" and plan["orientation_weight"] == 2.5 and plan["readings_per_pose"] == 6
    mixed = _plan("--measurement", "position", "--tool", "0,0,118", "--tool", "SMR2=1,2,3", "--n", "4", "--json",
                  cwd=tmp_path)
    assert mixed.returncode == 2 and "give either one X,Y,Z or NAME=X,Y,Z per target" in mixed.stderr
    weight = _plan("--measurement", "pose", "--orientation-weight", "-1", "--n", "4", "--json", cwd=tmp_path)
    assert weight.returncode == 2 and "orientation_weight: expected 'auto' or mm per degree" in weight.stderr
