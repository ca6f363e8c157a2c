"""The command-line loop: calibrate --save-model, export, predict, compensate, validate."""
import csv
import json
from pathlib import Path

import numpy as np

from calib_core.cli.main import main
from calib_core.io.writer import write_csv
from calib_core.simulate.session import simulate


def test_the_loop_from_the_command_line(tmp_path, capsys):
    data, truth = simulate("laser-tracker", seed=4)
    write_csv(data, tmp_path / "s.csv")
    model = tmp_path / "m.json"
    assert main([*"calibrate --tool 0,0,118 --json --save-model".split(), str(model), str(tmp_path / "s.csv")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert json.loads(model.read_text())["format"] == "armcal-model"
    assert main(["export", str(model), "--format", "urdf", "--out", str(tmp_path / "m.urdf")]) == 0
    assert "armcal_flange" in (tmp_path / "m.urdf").read_text()
    assert main(["export", str(model), "--format", "dh-csv"]) == 0
    assert "theta_offset_deg" in capsys.readouterr().out
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n10,20,-30,40,50,60\n-20,10,5,0,30,0\n")
    assert main(["predict", str(model), str(tmp_path / "q.csv"), "--out", str(tmp_path / "p.csv")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "p.csv")))
    targets = tmp_path / "t.csv"
    targets.write_text("x,y,z\n" + "".join(f"{float(r['x']) + 0.5},{r['y']},{r['z']}\n" for r in rows))
    assert main(["compensate", str(model), str(targets), "--json", "--start", "10,20,-30,40,50,60"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)
    assert out["max_error_mm"] < 1e-6 and len(out["rows"]) == 2
    assert out["summary"]["nominal"] == "computed" and out["summary"]["not_converged"] == 0
    assert "2 targets (computed nominal solutions)" in captured.err and "not converged" in captured.err
    # the nominal solution starts the correction: the change is from it, not from the zero pose
    assert max(abs(v) for r in out["rows"] for v in r["change_deg"]) < 5.0
    assert main(["compensate", str(model), str(targets), "--max-change", "0.0001"]) == 0
    assert "2 change more than 0.0001 deg" in capsys.readouterr().err
    assert main(["validate", str(model), str(tmp_path / "s.csv"), "--json", "--keep-frame"]) == 0
    val = json.loads(capsys.readouterr().out)
    assert np.isclose(val["metrics"]["test"]["rmse"], report["metrics"]["after"]["test"]["rmse"])
    assert main(["validate", str(model), str(tmp_path / "s.csv")]) == 0
    captured = capsys.readouterr().out
    assert "tracker frame registered on this session" in captured and "\nnominal " in captured
    assert "warning: this looks like the training session itself" in captured
    # a bad file is one line naming the problem, exit 2
    (tmp_path / "bad.json").write_text('{"format": "x"}')
    assert main(["predict", str(tmp_path / "bad.json"), str(tmp_path / "q.csv")]) == 2
    assert "format: expected 'armcal-model'" in capsys.readouterr().err


def test_predict_and_compensate_for_another_tool_say_what_transfers(tmp_path, capsys):
    """--tool: the points of another tool from what transfers (phys: everything; a residual network:
    carried through joint space), the note says so; poses beyond the calibrated ranges are flagged."""
    from calib_core.calibrate import run_calibration
    from calib_core.use.model_file import CalibratedModel, save_model
    data, truth = simulate("laser-tracker", seed=4)
    q = np.radians([[10, 20, -30, 40, 50, 60], [-20, 10, 5, 0, 30, 0], [160, 20, 0, 0, 30, 0]])
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n" + "".join(",".join(map(str, r)) + "\n" for r in np.degrees(q)))
    for key in ("phys", "svm"):
        options = {"n_networks": 1, "max_iter": 40} if key == "svm" else None
        run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, options))
        path = tmp_path / f"{key}.json"
        save_model(run, path)
        model = CalibratedModel.load(path)
        tool = np.array([150.0, -3.0, 121.0])
        assert main(["predict", str(path), str(tmp_path / "q.csv"), "--tool", "150,-3,121", "--out",
                     str(tmp_path / "p.csv")]) == 0
        err = capsys.readouterr().err
        rows = list(csv.DictReader(open(tmp_path / "p.csv")))
        points = np.array([[float(r[c]) for c in "xyz"] for r in rows])
        M, t = model.base2tracker()
        expected = (run.calibrator.predict_for_tool(q, tool) - t) @ M       # the fitted method's own rule
        np.testing.assert_allclose(points, expected, atol=1e-6)
        assert not np.allclose(points, model.tool_positions(q), atol=1.0)   # another point, 150 mm away
        inside = model.in_region(q)
        assert [r["in_region"] for r in rows] == [str(int(v)) for v in inside] and not inside[2]
        assert f"{int((~inside).sum())} of 3 poses lie outside the calibrated region" in err
        if key == "svm":
            assert "carried as the smallest joint-angle change" in err
        else:
            assert "joint-angle corrections move with the tool" in err
        targets = tmp_path / "t.csv"
        targets.write_text("x,y,z\n" + "".join(f"{x},{y},{z}\n" for x, y, z in points[:2]))
        assert main(["compensate", str(path), str(targets), "--json", "--tool", "150,-3,121",
                     "--start", "10,20,-30,40,50,60"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["max_error_mm"] < 1e-6 and out["summary"]["tool"] == [150.0, -3.0, 121.0]
        assert out["summary"]["region_known"] and "out_of_region" in out["summary"]
    assert main(["predict", str(path), str(tmp_path / "q.csv"), "--tool", "1,2"]) == 2
    assert "--tool: expected X,Y,Z" in capsys.readouterr().err


def test_the_note_for_another_tool_names_a_kind_of_block_once(tmp_path, capsys):
    """em's members phys and phys+rbf both carry phys's joint errors: the note says it once, counted."""
    path = Path(__file__).parent / "fixtures" / "model_files_2026-12-18" / "em-cable.json"
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n10,20,-30,40,50,60\n")
    assert main(["predict", str(path), str(tmp_path / "q.csv"), "--tool", "10,0,100"]) == 0
    note = next(line for line in capsys.readouterr().err.splitlines() if line.startswith("note: another tool point"))
    assert note.count("phys gravity compliance and joint harmonics") == 1
    assert "move with the tool (and its tool tilt, where fitted) (2 such blocks); rbf RBF network" in note
