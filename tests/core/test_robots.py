"""Shipped robot models and the validation of a user's model file."""
import json

import numpy as np
import pytest

from calib_core.models.robots import RobotModelError, list_robots, load_robot, parse_robot


def test_shipped_models():
    assert {"irb120", "irb120_mdh", "ur5e", "puma560"} <= set(list_robots())
    irb = load_robot("irb120")
    np.testing.assert_allclose(np.degrees(irb.joint_limits),
                               [[-165, 165], [-110, 110], [-110, 70], [-160, 160], [-120, 120], [-400, 400]])
    assert len(irb.parameter_names) == 24
    mdh = load_robot("irb120_mdh")
    assert "beta3" in mdh.parameter_names and len(mdh.parameter_names) == 25


def test_user_model_file_round_trip(tmp_path):
    spec = load_robot("ur5e").to_dict()
    spec["key"] = "my_ur5e"
    path = tmp_path / "my_ur5e.json"
    path.write_text(json.dumps(spec))
    robot = load_robot(path)
    assert robot.key == "my_ur5e"
    np.testing.assert_allclose(robot.parameter_vector, load_robot("ur5e").parameter_vector)


def test_model_in_metres_and_radians():
    spec = {"key": "k", "convention": "dh", "units": {"length": "m", "angle": "rad"},
            "joints": [{"a": 0.1, "d": 0.2, "theta": 0.0, "alpha": np.pi / 2, "limits": [-3, 3]}]}
    robot = parse_robot(spec)
    np.testing.assert_allclose(robot.nominal[0, :4], [100, 200, 0, np.pi / 2])


@pytest.mark.parametrize("change,message", [
    (lambda s: s.pop("joints"), "missing field 'joints'"),
    (lambda s: s.update(convention="xyz"), "convention"),
    (lambda s: s["joints"][2].pop("alpha"), r"joints\[2\].alpha: missing"),
    (lambda s: s["joints"][1].update(a="long"), r"joints\[1\].a: expected a number"),
    (lambda s: s["joints"][0].update(limits=[10, -10]), r"joints\[0\].limits: lower 10"),
    (lambda s: s["joints"][0].update(limits=[10]), r"joints\[0\].limits: expected \[lower, upper\]"),
    (lambda s: s["joints"][3].update(offset=1), r"joints\[3\]: unknown field"),
    (lambda s: s.update(units={"length": "inch"}), "units.length"),
    (lambda s: s.update(tool=[1, 2]), "tool: expected"),
])
def test_invalid_model_names_the_field(change, message):
    spec = load_robot("irb120").to_dict()
    change(spec)
    with pytest.raises(RobotModelError, match=message):
        parse_robot(spec)


def test_unknown_robot_and_bad_json(tmp_path):
    with pytest.raises(RobotModelError, match="neither a shipped model"):
        load_robot("no_such_robot")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(RobotModelError, match="not valid JSON"):
        load_robot(bad)
