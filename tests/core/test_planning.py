"""Pose planning: the exchange reaches the exhaustive optimum on a small case, the refinement's
gradient matches differences of the criterion and raises it within the limits, the physical
model's columns are the joint errors' effect, plans add to existing poses and beat random poses;
the armcal plan command."""
import csv
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest

from calib_core.models.kinematics import Chain, forward
from calib_core.analysis.observability import indices
from calib_core.planning.design import criterion_gradient, criterion_value, information, select_poses
from calib_core.planning.optimal_poses import PlanningRows, PlanSetup, plan_poses, planning_model, pose_rows, random_poses
from calib_core.models.robots import load_robot
from calib_core.runspec import Setup
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

ROBOT = load_robot("irb120")
CABLE = PlanSetup("cable", Setup(anchor=(350.0, -450.0, 50.0), tool=(0.0, 0.0, 118.0)), floor=100.0,
                  cable_range=(200.0, 1050.0), model="geometric")


def _brute(rows, n, criterion):
    best, best_value = None, -np.inf
    for subset in itertools.combinations(range(len(rows)), n):
        M = np.einsum("kdi,kdj->ij", rows[list(subset)], rows[list(subset)])
        value = np.linalg.slogdet(M)[1] if criterion == "D" else -np.trace(np.linalg.inv(M))
        if value > best_value:
            best, best_value = set(subset), value
    return best, best_value


@pytest.mark.parametrize("criterion, dim", [("D", 1), ("D", 3), ("A", 1), ("A", 2)])
def test_selection_reaches_the_exhaustive_optimum_on_a_small_case(criterion, dim):
    rng = np.random.default_rng(7)
    rows = rng.normal(size=(14, dim, 3)) * [1.0, 0.3, 2.0]
    n = 5 if dim == 1 else 3
    chosen, info = select_poses(rows, n, criterion=criterion, rng=np.random.default_rng(0))
    best, best_value = _brute(rows, n, criterion)
    assert len(set(chosen.tolist())) == n
    assert set(chosen.tolist()) == best          # the value of info carries a 1e-9 ridge
    assert info["value"] == pytest.approx(best_value, rel=1e-6)
    assert info["value"] >= info["greedy_value"] - 1e-12


def test_existing_rows_count_in_the_information():
    """With poses already measured, the optimum is that of det(M_existing + M_new), by exhaustion."""
    rng = np.random.default_rng(3)
    rows = rng.normal(size=(12, 1, 4))
    existing = rng.normal(size=(3, 1, 4)) * [5.0, 5.0, 5.0, 0.1]
    M_old = np.einsum("kdi,kdj->ij", existing, existing)
    chosen, _ = select_poses(rows, 3, existing=existing)
    best = max(itertools.combinations(range(12), 3), key=lambda c: np.linalg.slogdet(
        M_old + np.einsum("kdi,kdj->ij", rows[list(c)], rows[list(c)]))[1])
    assert set(chosen.tolist()) == set(best)
    alone = max(itertools.combinations(range(12), 3), key=lambda c: np.linalg.slogdet(
        np.eye(4) * 1e-6 + np.einsum("kdi,kdj->ij", rows[list(c)], rows[list(c)]))[1])
    assert set(best) != set(alone)       # the existing poses change what is worth adding


def test_plan_is_feasible_and_better_than_random_poses():
    plan = plan_poses(ROBOT, CABLE, 30, seed=2, n_candidates=1500)
    q = plan.joints
    lo, hi = (ROBOT.joint_limits * 0.9).T
    assert q.shape == (30, 6) and np.all((q >= lo) & (q <= hi))
    p = forward(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, np.asarray(CABLE.setup.tool))
    length = np.linalg.norm(p - np.asarray(CABLE.setup.anchor), axis=1)
    assert np.all(p[:, 2] > 100.0) and np.all((length > 200) & (length < 1050))
    assert plan.plan_indices["log_det"] > plan.random_indices["log_det"]
    assert plan.plan_indices["O1"] > plan.random_indices["O1"]
    assert plan.plan_mean_sd < 0.8 * plan.random_mean_sd
    again = plan_poses(ROBOT, CABLE, 30, seed=2, n_candidates=1500)
    np.testing.assert_array_equal(again.joints, q)
    # the random comparison is what random_poses gives for the same seed
    rand = random_poses(ROBOT, CABLE, 30, seed=2, n_candidates=1500)
    model = planning_model(ROBOT, CABLE, rand)
    G = pose_rows(model, rand).reshape(-1, model.n)
    assert model.names == plan.names
    assert indices(G)["log_det"] == pytest.approx(plan.random_indices["log_det"])


def test_default_plan_is_for_the_physical_model_and_beats_random_poses():
    setup = PlanSetup("cable", Setup(anchor=CABLE.setup.anchor, tool=CABLE.setup.tool), floor=100.0,
                      cable_range=(200.0, 1050.0))
    assert setup.model == "physical"
    plan = plan_poses(ROBOT, setup, 40, seed=2, n_candidates=1500)
    assert plan.n_joint_terms > 0 and plan.names[-plan.n_joint_terms:] != plan.names[:plan.n_joint_terms]
    assert plan.plan_indices["log_det"] > plan.random_indices["log_det"] + 10
    assert plan.plan_mean_sd < 0.9 * plan.random_mean_sd


def test_adding_to_an_existing_session():
    data, truth = simulate("realistic", seed=5)
    setup = PlanSetup("cable", Setup(anchor=None, tool=truth.run_spec.setup.tool), floor=80.0,
                      cable_range=PRESETS["realistic"].cable_range)
    plan = plan_poses(ROBOT, setup, 10, existing=data, seed=0, n_candidates=1000)
    assert plan.n_existing == 120 and len(plan.joints) == 10
    assert plan.plan_indices["log_det"] > plan.random_indices["log_det"]
    with pytest.raises(ValueError, match="existing: the data is cable data"):
        plan_poses(ROBOT, PlanSetup("position"), 5, existing=data)


def test_bad_setups_are_named():
    with pytest.raises(ValueError, match="anchor"):
        plan_poses(ROBOT, PlanSetup("cable"), 5)
    with pytest.raises(ValueError, match="cable_range"):
        plan_poses(ROBOT, PlanSetup("cable", Setup(anchor=(0, 0, 0)), cable_range=(500, 100)), 5)
    with pytest.raises(ValueError, match="floor height and cable range"):
        plan_poses(ROBOT, PlanSetup("cable", Setup(anchor=(0, 0, 0)), floor=5000.0), 5, n_candidates=200)
    with pytest.raises(ValueError, match="criterion"):
        select_poses(np.ones((5, 1, 2)), 2, criterion="E")


def test_plan_command(tmp_path):
    out = tmp_path / "poses.csv"
    done = subprocess.run([sys.executable, "-m", "calib_core", "plan", "--robot", "irb120", "--measurement",
                           "position", "--tool", "0,0,118", "--n", "12", "--seed", "1", "--candidates", "800",
                           "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "O1 (D-optimality)" in done.stdout and "random" in done.stdout
    rows = list(csv.reader(out.open()))
    assert rows[0] == [f"q{j}" for j in range(1, 7)] and len(rows) == 13
    bad = subprocess.run([sys.executable, "-m", "calib_core", "plan", "--measurement", "cable", "--n", "5",
                          "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--anchor" in bad.stderr


def test_plan_json_goes_to_standard_output_without_out(tmp_path):
    args = [sys.executable, "-m", "calib_core", "plan", "--measurement", "position", "--tool", "0,0,118",
            "--n", "6", "--candidates", "400"]
    done = subprocess.run([*args, "--json"], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    plan = json.loads(done.stdout)
    assert plan["out"] is None and np.array(plan["joints_deg"]).shape == (6, 6) and "O1" in plan["plan"]
    assert list(tmp_path.iterdir()) == []                      # nothing written
    neither = subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert neither.returncode == 2 and "give --out FILE for the poses' CSV, or --json" in neither.stderr


def _feasible(q, setup):
    lo, hi = (ROBOT.joint_limits * setup.limit_share).T
    p = forward(Chain.from_robot(ROBOT), ROBOT.parameter_vector, q, np.asarray(setup.setup.tool))
    length = np.linalg.norm(p - np.asarray(setup.setup.anchor), axis=1)
    return (np.all((q >= lo) & (q <= hi), axis=1) & (np.abs(q[:, -1]) <= np.pi) & (p[:, 2] > setup.floor)
            & (length > setup.cable_range[0]) & (length < setup.cable_range[1]))


@pytest.mark.parametrize("criterion, model", [("D", "geometric"), ("A", "geometric"), ("D", "physical")])
def test_criterion_gradient_matches_central_differences(criterion, model):
    q = random_poses(ROBOT, CABLE, 30, seed=4, n_candidates=200)
    rows = PlanningRows.for_setup(planning_model(ROBOT, CABLE, q), PlanSetup(**{**vars(CABLE), "model": model}))
    prior = rows.prior() + 1e-6 * np.eye(len(rows.names))
    grad = criterion_gradient(rows, q, prior, criterion)
    h = 1e-5
    for i, j in [(0, 0), (3, 1), (7, 2), (11, 4), (29, 3)]:
        values = []
        for sign in (1, -1):
            shifted = q.copy()
            shifted[i, j] += sign * h
            values.append(criterion_value(prior + information(rows(shifted)), criterion))
        assert grad[i, j] == pytest.approx((values[0] - values[1]) / (2 * h), rel=2e-3, abs=1e-6)


@pytest.mark.parametrize("model", ["geometric", "physical"])
def test_refined_plan_has_larger_log_det_and_stays_feasible(model):
    setup = PlanSetup(**{**vars(CABLE), "model": model})
    pool_only = plan_poses(ROBOT, setup, 30, seed=2, n_candidates=1500, refine=False)
    refined = plan_poses(ROBOT, setup, 30, seed=2, n_candidates=1500)
    info = refined.history[0]
    assert info["refine_steps"] > 0 and info["refined_value"] > info["refined_from"] + 0.5
    assert info["refined_from"] == pytest.approx(pool_only.history[0]["value"], abs=1e-6)
    assert refined.plan_indices["log_det"] > pool_only.plan_indices["log_det"] + 0.5
    assert refined.plan_mean_sd < pool_only.plan_mean_sd
    assert np.all(_feasible(refined.joints, setup))
    assert not np.allclose(refined.joints, pool_only.joints)
    assert refined.random_indices == pool_only.random_indices     # the same random comparison


def test_physical_columns_are_the_effect_of_the_joint_errors():
    """A joint-error coefficient c_k moves the joints by B_k(q) c_k: its column (per prior sd)
    is the measurement's difference quotient along that move."""
    q = random_poses(ROBOT, CABLE, 6, seed=1, n_candidates=100)
    model = planning_model(ROBOT, CABLE, q)
    rows = PlanningRows.for_setup(model, PlanSetup(**{**vars(CABLE), "model": "physical"}))
    G = rows(q)
    n = model.n
    assert G.shape == (6, 1, n + len(rows.terms)) and rows.names[n:] == [t.name for t in rows.terms]
    np.testing.assert_allclose(G[:, :, :n], pose_rows(model, q))
    h = 1e-6 / rows.scale            # coefficient step (prior sds) that moves a joint by <= 1e-6 rad
    for k, term in enumerate(rows.terms):
        arg = term.order * q[:, list(term.angle)].sum(axis=1)
        move = h * rows.scale * (np.cos(arg) if term.trig == "cos" else np.sin(arg))
        up, down = q.copy(), q.copy()
        up[:, term.joint] += move
        down[:, term.joint] -= move
        diff = (model.predict(None, up) - model.predict(None, down)) / (2 * h)
        np.testing.assert_allclose(G[:, :, n + k], diff, rtol=1e-5, atol=1e-7)
    prior = rows.prior()
    assert np.all(np.diag(prior)[:n] == 0) and np.all(np.diag(prior)[n:] > 0)


def test_physical_plan_adds_to_an_existing_session():
    data, truth = simulate("realistic", seed=5)
    setup = PlanSetup("cable", Setup(tool=truth.run_spec.setup.tool), floor=80.0, model="physical",
                      cable_range=PRESETS["realistic"].cable_range)
    plan = plan_poses(ROBOT, setup, 8, existing=data, seed=0, n_candidates=800)
    assert len(plan.joints) == 8 and any(name.startswith("compliance2") for name in plan.names)
    assert plan.plan_indices["log_det"] > plan.random_indices["log_det"]
    with pytest.raises(ValueError, match="model: expected one of geometric, physical"):
        plan_poses(ROBOT, PlanSetup(**{**vars(CABLE), "model": "neural"}), 5)
