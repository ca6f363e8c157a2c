"""The README's whole-loop example runs as written, and its URDF carries a calibration."""
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from calib_core.models.kinematics import Chain, forward
from calib_core.models.robots import load_robot
from tests.core.urdf_reference import urdf_points

README = Path(__file__).resolve().parents[2] / "README.md"


def loop_lines() -> list[str]:
    text = README.read_text()
    section = text[text.index("## Using a calibration: the whole loop"):]
    block = re.search(r"```bash\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


def test_the_readme_loop_runs_and_its_urdf_is_calibrated(tmp_path):
    lines = loop_lines()
    assert any("--algorithm ann" in line for line in lines) and any("--format urdf" in line for line in lines)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    err = {}
    for line in lines:
        done = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
        assert done.returncode == 0, f"{line}\n{done.stderr}"
        err[line.split()[1] if line.startswith("armcal") else line] = done.stderr
    urdf = (tmp_path / "arm.urdf").read_text()
    assert "This export holds" in urdf and "Test RMSE: this geometry" in urdf
    # the URDF's tool point is not the nominal robot's: it carries the calibrated geometry
    robot = load_robot("irb120")
    q = np.radians(np.random.default_rng(0).uniform(-60, 60, size=(30, 6)))
    nominal = forward(Chain.from_robot(robot), robot.parameter_vector, q, np.array([0.0, 0.0, 118.0]))
    assert np.sqrt(np.mean(np.sum((urdf_points(urdf, "armcal_tool", q) - nominal) ** 2, axis=1))) > 0.5
    assert "URDF and DH table hold" in err["calibrate"]
    # real nominal solutions: nothing to flag, nothing far from nominal
    assert "0 change more than 1 deg, 0 nominal solutions miss their target" in err["compensate"]
    rows = (tmp_path / "commands.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].endswith(",")       # empty flags column
