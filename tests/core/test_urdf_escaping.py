"""A URDF is well-formed XML whatever the robot file's key (issue 20): a key with ``--`` (keys may
hold letters, digits, '_' and '-') once ended the URDF's XML comment early."""
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

from calib_core.use.export import export
from calib_core.models.measurement import build_model
from calib_core.use.model_file import CalibratedModel, geometric_document
from calib_core.models.robots import load_robot


@pytest.mark.parametrize("key, shown", [("evil---x", "robot evil- - -x,"), ("a--b-", "robot a- -b-,"),
                                        ("plain_key", "robot plain_key,")])
def test_a_urdf_of_any_robot_key_is_well_formed(key, shown):
    robot = replace(load_robot("irb120"), key=key)
    q = np.random.default_rng(0).uniform(-1, 1, size=(10, robot.n_joints))
    model = CalibratedModel(geometric_document(build_model(robot, "position", q, np.zeros((10, 3)), tool=(0, 0, 100))))
    text = export(model, "urdf")
    root = ET.fromstring(text)                                  # raises on ill-formed XML
    assert root.get("name") == f"{key}_calibrated"              # the attribute keeps the key exactly
    comment = text[text.index("<!--") + 4:text.index("-->")]
    assert "--" not in comment and shown in comment, comment
