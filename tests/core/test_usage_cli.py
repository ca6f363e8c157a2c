"""The command-line loop: calibrate --save-model, export, predict, compensate, validate."""
import csv
import json

import numpy as np

from calib_core.cli import main
from calib_core.data import write_csv
from calib_core.simulate import simulate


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
