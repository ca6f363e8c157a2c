"""ISO 9283: AP and RP against an example computed by hand, the measurement file's errors, the test
cube and its poses (inside the joint limits and reach, the largest one), and AP before and after
compensation on simulated truth."""
from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from calib_core.calibrate import run_calibration
from calib_core.models.frames import frame_from_xyzabc, make_frames
from calib_core.io.errors import DatasetError
from calib_core.robot.iso9283 import iso_report, pose_statistics, read_measurements
from calib_core.robot.iso9283_html import report_html
from calib_core.robot.iso9283_plan import CYCLE_ORDER, CubeFinder, measuring_points, plan_iso
from calib_core.models.measurement import build_model
from calib_core.use.model_file import CalibratedModel, geometric_document, model_document
from calib_core.use.nominal_ik import nominal_tool_frames, solve_nominal
from calib_core.use.pose_compensate import compensate_poses, default_tcp
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.simulate.robot import SimulatedRobot
from calib_core.runspec import Identify

from .robot_side_truth import iso_campaign

HEADER = "pose,cycle,x_c,y_c,z_c,x,y,z,a_c,b_c,c_c,a,b,c\n"
# pose 1 at (100, 0, 0): four readings; pose 2 at (0, 200, 300): three readings, a 3-4-5 offset
EXAMPLE = HEADER + """\
1,1,100,0,0,100.2,0.1,0,0,0,0,0,0,0
1,2,100,0,0,100.2,-0.1,0,0,0,0,0,0,0
1,3,100,0,0,100.0,0.1,0,0,0,0,0,0,0
1,4,100,0,0,100.0,-0.1,0,0,0,0,0,0,0
2,1,0,200,300,0.3,200.4,300,10,-5,179.9,10.1,-5,-179.9
2,2,0,200,300,0.0,200.0,300,10,-5,179.9,10.0,-5,179.8
2,3,0,200,300,0.6,200.8,300,10,-5,179.9,10.2,-5,179.9
"""


def test_ap_and_rp_reproduce_the_hand_computed_example():
    p1, p2 = pose_statistics(read_measurements(EXAMPLE))
    # pose 1 by hand: barycentre (100.1, 0, 0); AP = (0.1, 0, 0); every l_j = sqrt(0.1^2 + 0.1^2), so S_l = 0
    assert p1["barycentre"] == pytest.approx([100.1, 0.0, 0.0], abs=1e-12)
    assert (p1["AP_x"], p1["AP_y"], p1["AP_z"], p1["AP_p"]) == pytest.approx((0.1, 0.0, 0.0, 0.1), abs=1e-12)
    assert p1["S_l"] == pytest.approx(0.0, abs=1e-12)
    assert p1["RP_l"] == pytest.approx(math.sqrt(0.02), abs=1e-12)
    # pose 2 by hand: deviations (0.3, 0.4, 0), (0, 0, 0), (0.6, 0.8, 0) -> barycentre offset (0.3, 0.4, 0),
    # AP_p = 0.5; l = 0, 0.5, 0.5 -> mean 1/3, S_l = sqrt(((1/3)^2 + 2 (1/6)^2) / 2) = sqrt(1/12)
    assert (p2["AP_x"], p2["AP_y"], p2["AP_z"], p2["AP_p"]) == pytest.approx((0.3, 0.4, 0.0, 0.5), abs=1e-12)
    assert p2["l_mean"] == pytest.approx(1 / 3, abs=1e-12)
    assert p2["S_l"] == pytest.approx(math.sqrt(1 / 12), abs=1e-12)
    assert p2["RP_l"] == pytest.approx(1 / 3 + 3 * math.sqrt(1 / 12), abs=1e-12)      # 1.19935...
    # orientation by hand: a 10.1, 10.0, 10.2 against 10 -> AP_a 0.1, S_a 0.1, RP_a 0.3; b exact;
    # c across +-180 deg: deviations +0.2, -0.1, 0 -> AP_c 1/30, S_c = sqrt(((1/6)^2 + (2/15)^2 + (1/30)^2) / 2)
    assert (p2["AP_a"], p2["S_a"], p2["RP_a"]) == pytest.approx((0.1, 0.1, 0.3), abs=1e-9)
    assert (p2["AP_b"], p2["RP_b"]) == pytest.approx((0.0, 0.0), abs=1e-9)
    s_c = math.sqrt(((1 / 6) ** 2 + (2 / 15) ** 2 + (1 / 30) ** 2) / 2)
    assert (p2["AP_c"], p2["S_c"], p2["RP_c"]) == pytest.approx((1 / 30, s_c, 3 * s_c), abs=1e-9)
    assert p2["n"] == 3 and p1["n"] == 4


@pytest.mark.parametrize("content, where", [
    (HEADER + "1,1,100,0,0,abc,0,0,0,0,0,0,0,0\n", r"row 1 \(line 2\), column 'x': expected a number"),
    ("pose,cycle,x_c,y_c,z_c,x,y\n1,1,0,0,0,0,0\n", "missing z"),
    ("pose,cycle,x_c,y_c,z_c,x,y,z,a_c\n1,1,0,0,0,0,0,0,0\n", "orientation needs all of"),
    (HEADER + "1,1,0,0,0,0,0,0,0,0,0,0,0,0\n1,1,0,0,0,0,0,0,0,0,0,0,0,0\n", r"row 2 \(line 3\).*already on line 2"),
    (HEADER + "1,1,0,0,0,0,0,0,0,0,0,0,0,0\n", "pose 1 has 1 cycle"),
    (HEADER + "1,1,0,0,0,0,0,0,0,0,0,0,0,0\n1,2,0,0,1,0,0,0,0,0,0,0,0,0\n", r"row 2 \(line 3\), column 'x_c': pose 1"),
    (HEADER + "0,1,0,0,0,0,0,0,0,0,0,0,0,0\n", r"column 'pose': expected a positive integer"),
    (HEADER + "1,1.5,0,0,0,0,0,0,0,0,0,0,0,0\n", r"column 'cycle': expected a positive integer"),
])
def test_measurement_files_name_the_bad_row_and_column(content, where):
    with pytest.raises(DatasetError, match=where):
        read_measurements(content)


def test_measuring_points_at_ten_percent_of_the_diagonals():
    pts = measuring_points(np.zeros(3), 100.0, "C1-C2-C7-C8")
    # by hand: C1 (-50,-50,-50) toward C7 (50,50,50), C2 (50,-50,-50) toward C8 (-50,50,50), ...
    np.testing.assert_allclose(pts, [[0, 0, 0], [-40, -40, -40], [40, -40, -40], [40, 40, 40], [-40, 40, 40]])
    corner = np.array([-50.0, -50, -50])
    assert np.linalg.norm(pts[1] - corner) == pytest.approx(0.1 * 100 * math.sqrt(3))
    other = measuring_points(np.array([10.0, 0, 0]), 100.0, "C3-C4-C5-C6")
    np.testing.assert_allclose(other[1], [10 + 40, 40, -40])            # near C3 = (+, +, -)
    assert CYCLE_ORDER == (1, 5, 4, 3, 2)
    with pytest.raises(ValueError, match="plane: expected one of"):
        measuring_points(np.zeros(3), 100.0, "C1-C3")


@pytest.fixture(scope="module")
def plan():
    return plan_iso(load_robot("irb120"), tcp=frame_from_xyzabc([0.6, -0.4, 118.3]))


def test_the_iso_cube_lies_inside_the_joint_limits_and_reach(plan):
    robot = plan.robot
    lo, hi = robot.joint_limits.T
    g = np.linspace(-0.5, 0.5, 7)
    dense = plan.centre + plan.size * np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    dense = np.vstack([dense, plan.points])
    T = make_frames(np.broadcast_to(plan.orientation, (len(dense), 3, 3)), dense)
    sol = solve_nominal(robot, plan.tcp, T, reference=plan.joints[0])
    assert sol.found.all(), [r for r in sol.reasons if r]
    assert np.all(sol.joints >= lo) and np.all(sol.joints <= hi)
    np.testing.assert_allclose(nominal_tool_frames(robot, plan.tcp, sol.joints)[:, :3, 3], dense, atol=1e-3)
    assert np.all(plan.joints >= lo) and np.all(plan.joints <= hi)
    np.testing.assert_allclose(nominal_tool_frames(robot, plan.tcp, plan.joints)[:, :3, 3], plan.points, atol=1e-5)
    np.testing.assert_allclose(nominal_tool_frames(robot, plan.tcp, plan.joints)[:, :3, :3],
                               np.broadcast_to(plan.orientation, (5, 3, 3)), atol=1e-8)
    assert np.all(dense[:, 2] >= 80.0)
    assert plan.size > 200.0                                    # an IRB120's cube: 0.58 m reach
    print(f"ISO cube {plan.size:.1f} mm around {np.round(plan.centre, 1)}")


def test_the_iso_cube_is_the_largest_at_its_centre(plan):
    finder = CubeFinder(plan.robot, plan.tcp, plan.orientation)
    start = plan.joints[:1]
    assert finder.check(plan.centre[None], np.array([plan.size]), start, plan.plane)[0].feasible
    assert not finder.check(plan.centre[None], np.array([1.1 * plan.size]), start, plan.plane)[0].feasible
    with pytest.raises(ValueError, match=rf"does not fit .*the largest found is {plan.largest:.1f} mm"):
        plan_iso(plan.robot, tcp=plan.tcp, size=1.3 * plan.largest)


def test_the_plan_table_has_thirty_cycles_in_the_iso_order(plan):
    rows = plan.to_csv().splitlines()
    assert rows[0] == "cycle,pose,x_c,y_c,z_c,a_c,b_c,c_c,q1,q2,q3,q4,q5,q6"
    body = [r.split(",") for r in rows[1:]]
    assert len(body) == 150 and [int(r[1]) for r in body[:10]] == [1, 5, 4, 3, 2, 1, 5, 4, 3, 2]
    assert int(body[-1][0]) == 30
    np.testing.assert_allclose([float(v) for v in body[1][2:5]], plan.points[4], atol=1e-4)


def test_ap_before_and_after_compensation_on_simulated_truth():
    data, truth = simulate("laser-tracker", seed=3)
    spec = replace(truth.run_spec, identify=Identify("auto")).with_method("phys", {"harmonics": [1, 2, 3]})
    run = run_calibration(data, truth.robot, spec)
    model = CalibratedModel(model_document(run))
    robot = SimulatedRobot(truth)
    tcp = default_tcp(model)
    plan = plan_iso(model.robot, tcp=tcp, cycles=30)
    rng = np.random.default_rng(9)
    before = read_measurements(iso_campaign(robot, model, plan, plan.joints, rng))
    targets = make_frames(np.broadcast_to(plan.orientation, (5, 3, 3)), plan.points)
    comp = compensate_poses(model, targets, plan.joints, tcp=tcp)
    assert comp.converged.all()
    after = read_measurements(iso_campaign(robot, model, plan, comp.joints, rng))
    report = iso_report(before, model=model, after=after)
    b, p, a = (report[k]["poses"] for k in ("before", "after_predicted", "after_measured"))
    ap = [[s["AP_p"] for s in part] for part in (b, p, a)]
    print("AP_p per pose before", np.round(ap[0], 3), "predicted after", np.round(ap[1], 3),
          "measured after", np.round(ap[2], 3), "RP_l before", np.round([s["RP_l"] for s in b], 4),
          "after", np.round([s["RP_l"] for s in a], 4))
    assert max(ap[0]) > 1.0 and min(ap[0]) > 0.5              # the nominal robot: most of a mm off and more
    assert all(a < 0.25 * b for a, b in zip(ap[2], ap[0]))    # compensated: the model's level, at every pose
    np.testing.assert_allclose(ap[1], ap[2], atol=0.05)       # the prediction matches the measured after
    assert [s["RP_l"] for s in p] == pytest.approx([s["RP_l"] for s in b], abs=1e-9)   # a shift per pose
    assert max(s["RP_l"] for s in b) < 0.1                    # repeatability: the simulated jitter only
    assert report["after_measured"]["summary"]["AP_p"] < report["before"]["summary"]["AP_p"]
    assert abs(report["after_measured"]["summary"]["AP_a"]) < abs(report["before"]["summary"]["AP_a"]) + 0.05
    html = report_html(report, title="simulated")
    assert html.count("<svg") == 2 + 2 * 5 and "<script" not in html.lower()
    assert not re.search(r"(src|href)=[\"']?(https?:|//)", html)
    for label in ("measured", "after, predicted", "after, measured"):
        assert label in html
    assert html.count("<circle") >= 3 * 150 * 2              # every reading in both projections


def test_predicted_after_needs_the_commanded_joints():
    robot = load_robot("irb120")
    m = build_model(robot, "position", np.zeros((3, 6)), np.zeros((3, 3)))
    model = CalibratedModel(geometric_document(m))
    with pytest.raises(ValueError, match="needs the commanded joints, columns q1..q6"):
        iso_report(read_measurements(EXAMPLE), model=model)
