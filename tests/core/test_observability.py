"""Observability indices, correlations and variance inflation against independent computations;
the diagnostics a run reports, on simulated and on real cable data."""
import re

import numpy as np
import pytest

from calib_core.analysis import observability as obs
from calib_core.calibrate import prepare, run_calibration
from calib_core.analysis.identifiability import analyse
from calib_core.io.lasertracker import to_cable
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import Identify, RunSpec, Setup


def test_indices_of_a_hand_built_regressor():
    """G = [[1, 0], [0, 2], [0, 0]]: singular values 2 and 1, by hand."""
    G = np.array([[1.0, 0.0], [0.0, 2.0], [0.0, 0.0]])
    ix = obs.indices(G)
    assert ix["O1"] == pytest.approx(np.sqrt(2.0) / np.sqrt(3.0))
    assert ix["O2"] == pytest.approx(0.5)
    assert ix["O3"] == pytest.approx(1.0)
    assert ix["O4"] == pytest.approx(0.5)
    assert ix["O5"] == pytest.approx(1.0 / 1.5)
    assert ix["condition_number"] == pytest.approx(2.0)
    assert ix["condition_number_unit_columns"] == pytest.approx(1.0)   # orthogonal columns
    assert ix["log_det"] == pytest.approx(np.log(4.0))


def test_indices_against_the_eigenvalues_of_the_information_matrix():
    rng = np.random.default_rng(0)
    G = rng.normal(size=(12, 4)) * [1.0, 3.0, 0.1, 10.0]
    G[:, 2] += 0.8 * G[:, 0]
    lam = np.sort(np.linalg.eigvalsh(G.T @ G))          # eigenvalues of G^T G = squared singular values
    s = np.sqrt(lam[::-1])
    ix = obs.indices(G)
    assert ix["O1"] == pytest.approx(np.prod(s) ** 0.25 / np.sqrt(12))
    assert ix["O3"] == pytest.approx(s[-1])
    assert ix["O4"] == pytest.approx(s[-1] ** 2 / s[0])
    assert ix["condition_number"] == pytest.approx(s[0] / s[-1])
    assert ix["log_det"] == pytest.approx(np.log(np.linalg.det(G.T @ G)))
    unit = G / np.linalg.norm(G, axis=0)
    assert ix["condition_number_unit_columns"] == pytest.approx(np.linalg.cond(unit))


def test_correlation_and_vif_against_regressions_of_each_column_on_the_others():
    rng = np.random.default_rng(1)
    G = rng.normal(size=(40, 3))
    G[:, 2] = 0.95 * G[:, 0] + 0.1 * rng.normal(size=40)
    cov = np.linalg.inv(G.T @ G)
    expected = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    np.testing.assert_allclose(obs.correlation(G * [5.0, 0.01, 2.0]), expected, atol=1e-10)
    vif = obs.variance_inflation(G)
    for i in range(3):
        others = np.delete(G, i, axis=1)
        coef, *_ = np.linalg.lstsq(others, G[:, i], rcond=None)
        r2 = 1.0 - np.sum((G[:, i] - others @ coef) ** 2) / np.sum(G[:, i] ** 2)   # uncentred
        assert vif[i] == pytest.approx(1.0 / (1.0 - r2), rel=1e-8)
    assert vif[0] > 10 and vif[2] > 10 and vif[1] < 1.5


def test_pose_clustered_correlation_is_the_sandwich_by_hand():
    """A B A with A = (G'G)^-1 and B the sum over poses of g_i g_i', g_i = G_i' r_i (loops)."""
    rng = np.random.default_rng(7)
    G = rng.normal(size=(25, 3, 4)) * [1.0, 40.0, 0.1, 2.0]
    r = rng.normal(size=(25, 3))
    flat = G.reshape(-1, 4)
    A = np.linalg.inv(flat.T @ flat)
    B = np.zeros((4, 4))
    for i in range(25):
        g = sum(G[i, d] * r[i, d] for d in range(3))
        B += np.outer(g, g)
    cov = A @ B @ A
    expected = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    np.testing.assert_allclose(obs.pose_clustered_correlation(G, r), expected, atol=1e-10)


def test_pose_clustered_correlation_is_what_the_estimates_show_when_a_pose_shares_its_error():
    """Two parameters seen by different readings (a_i, b_i) of the same poses: with independent
    noise their estimates are nearly uncorrelated (what ``correlation`` says), but an error shared
    by a pose's readings (sd 1, own noise sd 0.5) correlates them by about
    1 / (1 + 0.25) * sum(a b) / sqrt(sum(a^2) sum(b^2)) (0.73 here). Over 2,000 simulated data
    sets the estimates' correlation is that; the sandwich from one data set's residuals finds it,
    the independent-noise formula does not."""
    rng = np.random.default_rng(0)
    n = 400
    G = np.zeros((n, 3, 2))
    G[:, 0, 0] = 1.0 + 0.3 * rng.normal(size=n)
    G[:, 1, 1] = 1.0 + 0.3 * rng.normal(size=n)
    G[:, 2, :] = 0.1 * rng.normal(size=(n, 2))
    flat = G.reshape(-1, 2)

    def one_set():
        e = rng.normal(size=(n, 1)) + 0.5 * rng.normal(size=(n, 3))
        beta = np.linalg.lstsq(flat, e.ravel(), rcond=None)[0]
        return beta, e - (G @ beta)

    estimates = np.array([one_set()[0] for _ in range(2000)])
    measured = np.corrcoef(estimates.T)[0, 1]
    a, b = G[:, 0, 0], G[:, 1, 1]
    assert measured == pytest.approx(0.8 * np.sum(a * b) / np.sqrt(np.sum(a * a) * np.sum(b * b)), abs=0.04)
    _, residuals = one_set()
    assert obs.pose_clustered_correlation(G, residuals)[0, 1] == pytest.approx(measured, abs=0.06)
    assert abs(obs.correlation(flat)[0, 1] - measured) > 0.6


def test_scaled_regressor_is_the_finite_difference_jacobian_times_the_scale():
    data, truth = simulate("paper", seed=0)
    model = prepare(data, truth.robot, truth.run_spec).model
    q = data.joints[:15]
    G = obs.scaled_regressor(model, q)
    idx = np.flatnonzero(model.mask)
    for col, i in enumerate(idx[::5]):
        h = 1e-6 * max(1.0, abs(model.values[i]))
        up, down = model.values.copy(), model.values.copy()
        up[i] += h
        down[i] -= h
        fd = (model.predict_full(up, q) - model.predict_full(down, q)).ravel() / (2 * h)
        np.testing.assert_allclose(G[:, list(idx).index(i)], fd * model.params.scale[i], rtol=1e-5, atol=1e-7)


def test_diagnostics_in_every_result_and_fitted_starts_labelled():
    data, truth = simulate("paper", seed=0)
    report = run_calibration(data, truth.robot, truth.run_spec).to_dict()
    d = report["diagnostics"]
    n = len(report["parameters"])
    assert d["names"] == [p["name"] for p in report["parameters"]]
    assert np.shape(d["correlation"]) == (n, n) and len(d["vif"]) == n
    assert np.allclose(np.diag(d["correlation"]), 1.0) and min(d["vif"]) >= 1.0 - 1e-9
    rows = {p["name"]: p for p in report["parameters"]}
    assert rows["cable_offset"]["nominal"] is None and rows["cable_offset"]["source"] == "fitted start"
    assert rows["anchor_x"]["source"] == "guess" and rows["anchor_x"]["nominal"] == pytest.approx(247.0)
    assert rows["a2"]["source"] == "nominal" and rows["a2"]["nominal"] == pytest.approx(270.0)


@pytest.fixture(scope="module")
def real_cable(real_position):
    """The real tracker data as cable lengths to an anchor (reflector about 118 mm along the flange
    axis), the anchor given 5 mm off, 120 poses as in a cable session."""
    robot = load_robot("irb120")
    frame = prepare(real_position, robot, RunSpec(setup=Setup(tool=(0, 0, 118)))).model
    anchor_tracker = real_position.measurements.mean(axis=0) + np.array([300.0, -400.0, -200.0])
    anchor_base = frame.base2tracker.T @ (anchor_tracker - frame.values[-3:])
    cable = to_cable(real_position, anchor_tracker).subset(np.arange(120))
    return cable, robot, tuple(anchor_base + np.array([3.0, -4.0, 0.0]))


def test_real_cable_case_is_flagged_with_the_correlated_pairs(real_cable):
    cable, robot, guess = real_cable
    spec = RunSpec(Setup(anchor=guess, tool=(0, 0, 118)), identify=Identify("off"))
    report = run_calibration(cable, robot, spec).to_dict()
    d = report["diagnostics"]
    pairs = {frozenset((p["a"], p["b"])): p for p in d["correlated_pairs"]}
    assert frozenset(("d5", "alpha5")) in pairs and frozenset(("a5", "theta5")) in pairs
    assert frozenset(("d5", "tool_z")) in pairs
    assert "joint 5" in pairs[frozenset(("d5", "tool_z"))]["advice"]
    assert "--fix-tool" in pairs[frozenset(("d5", "tool_z"))]["advice"]
    assert d["indices"]["condition_number_unit_columns"] > 100
    assert any("exceeds 100" in w for w in d["warnings"])


def test_noise_tied_drop_removes_the_near_degenerate_wrist_pair(real_cable):
    cable, robot, guess = real_cable
    kept = run_calibration(cable, robot, RunSpec(Setup(anchor=guess, tool=(0, 0, 118)), identify=Identify("off")))
    dropped = run_calibration(cable, robot, RunSpec(Setup(anchor=guess, tool=(0, 0, 118))))   # the default
    reasons = {d["name"]: d["reason"] for d in dropped.prepared.identifiability.dropped}
    near = {k for k, v in reasons.items() if v.startswith("near-degenerate")}
    assert near and near <= {"a5", "d5", "theta5", "alpha5"}
    assert all("most correlated with" in reasons[k] for k in near)
    tool_z = lambda run: {p["name"]: p for p in run.parameters()}["tool_z"]["std"]
    assert tool_z(dropped) < 0.2 * tool_z(kept)
    assert dropped.to_dict()["diagnostics"]["indices"]["condition_number_unit_columns"] < \
        0.1 * kept.to_dict()["diagnostics"]["indices"]["condition_number_unit_columns"]


def test_noise_option_is_checked():
    data, truth = simulate("paper", seed=0)
    from dataclasses import replace
    with pytest.raises(ValueError, match="drop_near_degenerate"):
        prepare(data, truth.robot, replace(truth.run_spec, identify=Identify("often")))
    with pytest.raises(ValueError, match="drop_near_degenerate: expected a reading noise in mm"):
        prepare(data, truth.robot, replace(truth.run_spec, identify=Identify(-1.0)))
    with pytest.raises(ValueError, match="noise_sd"):
        analyse(truth.model, data.joints, noise_sd=-1.0)


def test_calibrate_command_drops_near_degenerate_parameters_and_labels_fitted_starts(tmp_path):
    import subprocess
    import sys
    from calib_core.simulate.session import write_simulation
    data, truth = simulate("realistic", seed=1)
    csv_path, _ = write_simulation(data, truth, tmp_path)
    o = truth.run_spec
    args = [sys.executable, "-m", "calib_core", "calibrate", str(csv_path),
            "--anchor", ",".join(map(str, o.setup.anchor)), "--tool", ",".join(map(str, o.setup.tool))]
    plain = subprocess.run(args + ["--drop-near-degenerate", "off"], capture_output=True, text=True, timeout=120)
    dropped = subprocess.run(args, capture_output=True, text=True, timeout=120)      # 'auto', the default
    fixed = subprocess.run(args + ["--drop-near-degenerate", "0.05", "--json"], capture_output=True, text=True,
                           timeout=120)
    assert dropped.returncode == fixed.returncode == 0, dropped.stderr
    assert plain.returncode in (0, 3), plain.stderr       # kept near-degenerate: maybe with warnings
    assert "warning: condition number at the estimate (unit columns)" in plain.stdout
    assert ": near-degenerate" not in plain.stdout
    # one output, two condition numbers, each named; the warning's is the one "at the estimate"
    before = re.search(r"^condition number before the fit \(unit columns, at the start; decides what is dropped\): (\S+)$",
                       plain.stdout, re.M)
    at = re.search(r"^condition number at the estimate \(unit columns; the warnings'\): (\S+)$", plain.stdout, re.M)
    warned = re.search(r"^warning: condition number at the estimate \(unit columns\) ([\d,]+) exceeds", plain.stdout, re.M)
    assert before and at and warned, plain.stdout
    assert float(at.group(1)) == pytest.approx(float(warned.group(1).replace(",", "")), rel=5e-3)
    assert not re.search(r"^(?!warning).*scaled condition number", plain.stdout, re.M)
    assert "dropped theta5: near-degenerate" in dropped.stdout or "dropped alpha5: near-degenerate" in dropped.stdout
    offset_line = next(line for line in plain.stdout.splitlines() if line.startswith("cable_offset"))
    assert "(start, fitted)" in offset_line
    import json
    report = json.loads(fixed.stdout)
    assert any("at noise 0.05 mm" in d["reason"] for d in report["dropped"])
    bad = subprocess.run(args + ["--drop-near-degenerate", "-1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--drop-near-degenerate" in bad.stderr
