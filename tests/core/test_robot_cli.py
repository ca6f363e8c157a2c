"""The robot-side commands end to end: program, filter, iso9283 plan and report."""
from __future__ import annotations

import csv
import io
import json
import shutil
from pathlib import Path

import numpy as np

from calib_core.cli.main import main
from calib_core.io.writer import write_csv
from calib_core.use.model_file import CalibratedModel
from calib_core.robot.programs import krl, rapid, urscript
from calib_core.simulate.session import simulate

PROGRAMS = Path(__file__).parent / "programs"


def test_programs_filter_and_iso_from_the_command_line(tmp_path, capsys):
    data, _ = simulate("laser-tracker", seed=4)
    write_csv(data, tmp_path / "s.csv")
    model = tmp_path / "m.json"
    assert main(["calibrate", "--tool", "0,0,118", "--save-model", str(model), str(tmp_path / "s.csv")]) == 0
    capsys.readouterr()

    # a campaign table -> RAPID with approach moves; a compensated command list -> URScript
    q = np.degrees(data.joints[:4])
    (tmp_path / "poses.csv").write_text("q1,q2,q3,q4,q5,q6\n" + "".join(",".join(f"{v:.6f}" for v in r) + "\n" for r in q))
    assert main(["program", str(tmp_path / "poses.csv"), "--format", "rapid", "--approach", "2", "--dwell", "3",
                 "--tool", "tSMR", "--out", str(tmp_path / "c.mod")]) == 0
    back = rapid.read_joint_moves((tmp_path / "c.mod").read_text())
    np.testing.assert_allclose(back[1::2], q, atol=1e-6)
    assert "WaitTime 3;" in (tmp_path / "c.mod").read_text()
    m = CalibratedModel.load(model)
    targets = m.tool_positions(data.joints[:3]) + 0.5
    (tmp_path / "t.csv").write_text("x,y,z," + ",".join(f"q{j}" for j in range(1, 7)) + "\n" + "".join(
        ",".join(repr(float(v)) for v in [*t, *np.degrees(r)]) + "\n" for t, r in zip(targets, data.joints[:3])))
    assert main(["compensate", str(model), str(tmp_path / "t.csv"), "--out", str(tmp_path / "cmd.csv")]) == 0
    assert main(["program", str(tmp_path / "cmd.csv"), "--format", "urscript", "--out", str(tmp_path / "c.script")]) == 0
    script = (tmp_path / "c.script").read_text()
    commands = np.array([[float(r[f"q{j}"]) for j in range(1, 7)] for r in csv.DictReader(open(tmp_path / "cmd.csv"))])
    np.testing.assert_allclose(urscript.read_joint_moves(script), commands, atol=1e-6)
    assert "# pose 2 (row 2), target" in script
    capsys.readouterr()

    # a program filtered: the file beside it, the summary as JSON
    program = tmp_path / "cell3.mod"
    shutil.copy(PROGRAMS / "cell3.mod", program)
    assert main(["filter", str(model), str(program), "--json", "--branch", "nearest"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_targets"] == 6 and summary["out"].endswith("cell3-filtered.mod")
    assert len(rapid.parse((tmp_path / "cell3-filtered.mod").read_text()).targets) == 6
    (tmp_path / "bad.mod").write_text("MODULE M\n  CONST robtarget p:=[[1,2],[1,0,0,0],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]];\n")
    assert main(["filter", str(model), str(tmp_path / "bad.mod")]) == 2
    assert "line 2: robtarget p" in capsys.readouterr().err
    assert main(["filter", str(model), str(tmp_path / "poses.csv")]) == 2
    assert "cannot tell the language" in capsys.readouterr().err

    # the ISO plan with a KRL program beside it, then its report
    assert main(["iso9283", "plan", "--tcp", "0,0,118", "--cycles", "5", "--out", str(tmp_path / "iso.csv"),
                 "--program", "krl", "--json"]) == 0
    plan = json.loads(capsys.readouterr().out)
    joints = np.array([p["joints_deg"] for p in plan["points"]])
    moves = krl.read_joint_moves((tmp_path / "iso.src").read_text())
    np.testing.assert_allclose(moves, joints[[p - 1 for p in [1, 5, 4, 3, 2] * 5]], atol=1e-6)
    rows = list(csv.DictReader(io.StringIO((tmp_path / "iso.csv").read_text())))
    assert len(rows) == 25
    rng = np.random.default_rng(0)
    lines = ["pose,cycle,x_c,y_c,z_c,x,y,z," + ",".join(f"q{j}" for j in range(1, 7))]
    for r in rows:
        attained = [float(r[c]) + 0.8 + rng.normal(0, 0.01) for c in ("x_c", "y_c", "z_c")]
        lines.append(",".join([r["pose"], r["cycle"], r["x_c"], r["y_c"], r["z_c"], *map(repr, attained),
                               *(r[f"q{j}"] for j in range(1, 7))]))
    (tmp_path / "meas.csv").write_text("\n".join(lines) + "\n")
    assert main(["iso9283", "report", str(tmp_path / "meas.csv"), "--model", str(model), "--json",
                 "--html", str(tmp_path / "r.html")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_poses"] == 5 and report["n_cycles"] == 5
    assert all(abs(s["AP_p"] - 0.8 * np.sqrt(3)) < 0.02 for s in report["before"]["poses"])
    assert report["after_predicted"] is not None and "<svg" in (tmp_path / "r.html").read_text()
    assert main(["iso9283", "report", str(tmp_path / "poses.csv")]) == 2
    assert "missing pose, cycle, x_c" in capsys.readouterr().err
    assert main(["iso9283", "report", str(tmp_path / "meas.csv")]) == 0
    assert "P5" in capsys.readouterr().out
