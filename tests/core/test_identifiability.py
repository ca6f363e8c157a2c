"""Which parameters cable and position data can separate."""
from dataclasses import replace

import numpy as np

from calib_core.calibrate import prepare
from calib_core.analysis.identifiability import analyse
from calib_core.models.measurement import build_model
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import Identify, Setup


def _truth_setup(truth):
    p = truth.model.params
    pick = lambda *names: tuple(float(truth.values[p.index(n)]) for n in names)
    return pick("anchor_x", "anchor_y", "anchor_z"), pick("tool_x", "tool_y", "tool_z")


def test_free_anchor_cannot_separate_joint1_offset_from_anchor_azimuth():
    data, truth = simulate("paper", seed=0)
    report = prepare(data, truth.robot, truth.run_spec).identifiability
    reasons = {d["name"]: d["reason"] for d in report.dropped}
    assert "anchor_x" in reasons["theta1"] and "anchor_y" in reasons["theta1"]
    assert "anchor_z" in reasons["d1"]
    assert report.condition_number < 1e4


def test_fixed_anchor_identifies_all_but_the_structural_redundancies():
    """With anchor and tool exact, theta1 and d1 become identifiable; what stays dropped holds for
    any point sensor: d3 repeats d2 (parallel axes 2-3) and the four joint-6 parameters move one
    point with only three degrees of freedom."""
    data, truth = simulate("paper", seed=0)
    anchor, tool = _truth_setup(truth)
    setup = Setup(anchor=anchor, fix_anchor=True, tool=tool, fix_tool=True)
    options = replace(truth.run_spec, setup=setup, identify=Identify("off"))
    report = prepare(data, truth.robot, options).identifiability
    kinematic = np.asarray(truth.model.params.groups) == "kinematic"
    assert report.mask[kinematic].sum() == 22
    assert {d["name"] for d in report.dropped} == {"d3", "alpha6"}
    assert "d2" in {d["name"]: d["reason"] for d in report.dropped}["d3"]


def test_mdh_with_beta_drops_the_same_structural_pair():
    data, truth = simulate("paper", seed=0)
    anchor, tool = _truth_setup(truth)
    setup = Setup(anchor=anchor, fix_anchor=True, tool=tool, fix_tool=True)
    options = replace(truth.run_spec, setup=setup, identify=Identify("off"))
    report = prepare(data, load_robot("irb120_mdh"), options).identifiability
    dropped = {d["name"] for d in report.dropped}
    assert "d3" in dropped and "beta3" not in dropped


def test_tracker_frame_absorbs_the_base_parameters():
    data, truth = simulate("laser-tracker", seed=0)
    report = prepare(data, truth.robot, truth.run_spec).identifiability
    reasons = {d["name"]: d["reason"] for d in report.dropped}
    assert "tracker_rz" in reasons["theta1"]
    assert "tracker_z" in reasons["d1"]
    assert "tool_z" in reasons["d6"]


def test_zero_column_is_reported():
    robot = load_robot("irb120")
    q = np.random.default_rng(0).uniform(-1, 1, (40, 6))
    y = np.full((40, 1), 500.0)
    model = build_model(robot, "cable", q, y, tool=(0, 0, 0), anchor=(245, -456, 6.65))
    reasons = {d["name"]: d["reason"] for d in analyse(model, q).dropped}
    assert reasons["theta6"] == "has no effect on the measurements"
