"""The armcal command line as a lab script calls it: a real subprocess."""
import json
import re
import subprocess
import sys

import pytest

from calib_core.cli.main import format_duration

M_KEYS = {"rmse", "mean_abs", "max", "sd"}


def armcal(*args):
    return subprocess.run([sys.executable, "-m", "calib_core", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    done = armcal("simulate", "--preset", "paper", "--seed", "0", "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out / "paper-seed0.csv"


def test_calibrate_json_shape(session):
    done = armcal("calibrate", str(session), "--measurement", "cable", "--anchor", "247,-457.5,7.65",
                  "--tool", "5,-5,100", "--seed", "0", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert {"algorithm", "measurement", "robot", "n_train", "n_test", "fit_seconds", "metrics",
            "parameters", "dropped"} <= set(report)
    assert (report["algorithm"], report["measurement"], report["robot"]) == ("lm", "cable", "irb120")
    assert (report["n_train"], report["n_test"]) == (96, 24)          # the file's split column
    for stage in ("before", "after"):
        for split in ("train", "test"):
            assert set(report["metrics"][stage][split]) == M_KEYS
    assert report["metrics"]["after"]["test"]["rmse"] < report["metrics"]["before"]["test"]["rmse"] / 2
    p = {row["name"]: row for row in report["parameters"]}
    assert set(p["theta2"]) == {"name", "unit", "nominal", "start", "source", "estimate", "std"}
    assert "correlation" in report["diagnostics"] and "indices" in report["diagnostics"]
    assert p["theta2"]["unit"] == "deg" and p["theta2"]["nominal"] == pytest.approx(-90)
    assert {d["name"] for d in report["dropped"]} >= {"theta1", "d1"}
    assert report["status"] == "succeeded" and report["success"] and report["warnings"] == []
    assert len(report["region"]["ranges_deg"]) == 6 and report["region"]["n_poses"] == 96
    assert 0 <= report["region"]["test_out_of_region"] <= 24


def test_calibrate_table_and_fixed_anchor(session):
    done = armcal("calibrate", str(session), "--anchor", "245,-456,6.65", "--fix-anchor")
    assert done.returncode == 0, done.stderr
    assert "RMSE" in done.stdout and "theta1" in done.stdout and "anchor_x" not in done.stdout
    assert re.search(r"points, fit \d+(\.\d)? (ms|s), ", done.stdout.splitlines()[0]), done.stdout


@pytest.mark.parametrize("seconds, text", [(0.0004, "0.4 ms"), (0.0412, "41 ms"), (0.9996, "1000 ms"), (1.0, "1.0 s"),
                                           (66.4165, "66.4 s"), (119.96, "120.0 s"), (125.4, "2 min 05 s"),
                                           (3569.4, "59 min 29 s"), (3599.6, "1 h 00 min"), (4000, "1 h 07 min"),
                                           (7170, "2 h 00 min")])
def test_durations_read_as_people_say_them(seconds, text):
    assert format_duration(seconds) == text


def test_bad_file_names_row_and_column(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("q1,q2,q3,q4,q5,q6,L\n0,0,0,0,0,0,500\n0,0,abc,0,0,0,500\n")
    done = armcal("calibrate", str(bad), "--anchor", "245,-456,6.65")
    assert done.returncode == 2
    assert "row 2" in done.stderr and "'q3'" in done.stderr and "abc" in done.stderr


def test_bad_anchor_argument():
    done = armcal("calibrate", "x.csv", "--anchor", "1,2")
    assert done.returncode == 2 and "anchor: expected three finite numbers 'x,y,z'" in done.stderr


def test_benchmark_table_and_json():
    done = armcal("benchmark", "--preset", "paper", "--methods", "lm,ukf", "--seeds", "3", "--first-seed", "4",
                  "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    rows = {r["method"]: r for r in report["rows"]}
    assert list(rows) == ["before", "lm", "ukf"] and report["seeds"] == 3
    # independent simulated data sets: the plain paired t test, no resampling correction
    assert report["design"] == {"kind": "independent", "seeds": [4, 5, 6], "units": 3,
                                "mean_test_train_ratio": 0.25, "correction": None}
    assert set(rows["lm"]) == {"method", "rmse", "mean_abs", "max", "fit_seconds", "test_rmse",
                               "runs_with_warnings"}
    assert rows["lm"]["rmse"]["mean"] < rows["before"]["rmse"]["mean"] / 2
    assert rows["lm"]["rmse"]["sd"] > 0 and len(rows["lm"]["test_rmse"]) == 3
    (c,) = report["comparisons"]
    assert c["method"] == "ukf" and c["baseline"] == "lm" and c["test"] == "t" and c["n"] == 3
    diffs = [u - l for u, l in zip(rows["ukf"]["test_rmse"], rows["lm"]["test_rmse"])]
    assert c["mean"] == pytest.approx(sum(diffs) / 3) and c["low"] < c["mean"] < c["high"]
    table = armcal("benchmark", "--preset", "paper", "--methods", "lm", "--seeds", "1")
    assert table.returncode == 0 and "BEFORE" in table.stdout and "Std (mean abs)" in table.stdout


def test_benchmark_repeated_cross_validation(session):
    done = armcal("benchmark", str(session), "--measurement", "cable", "--methods", "phys", "--cv", "3",
                  "--repeats", "2", "--json")
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert report["design"]["kind"] == "cv" and report["design"]["units"] == 6
    assert report["design"]["correction"].startswith("Nadeau-Bengio")
    assert report["units"][0] == "repeat 0 fold 1" and report["units"][-1] == "repeat 1 fold 3"
    assert report["methods"] == ["lm", "phys"]   # the baseline is added
    (c,) = report["comparisons"]
    assert c["test"] == "t (Nadeau-Bengio corrected)" and c["n"] == 6 and 0 < c["p_value"] <= 1
    assert armcal("benchmark", "--preset", "paper", "--cv", "3").returncode == 2


@pytest.mark.parametrize("design", [["--cv", "3"], ["--seeds", "2"]])
def test_rank_test_refused_on_units_sharing_training_points(session, design):
    """Folds and random splits of one file share training points: no Wilcoxon (no correction)."""
    done = armcal("benchmark", str(session), "--measurement", "cable", "--methods", "lm", "--test", "wilcoxon",
                  *design)
    assert done.returncode == 2 and "Wilcoxon signed-rank test has no correction" in done.stderr


def test_benchmark_unknown_method():
    done = armcal("benchmark", "--preset", "paper", "--methods", "lm,xyz")
    assert done.returncode == 2 and "'xyz'" in done.stderr


def test_too_few_rows_for_the_parameters(tmp_path, session):
    lines = session.read_text().splitlines()
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:16]) + "\n")
    done = armcal("calibrate", str(short), "--anchor", "247,-457.5,7.65")
    assert done.returncode == 2
    assert "too few readings" in done.stderr and "parameters to identify" in done.stderr


def test_predict_prints_the_angles_typed_in_and_rounded_points(session, tmp_path):
    model = tmp_path / "model.json"
    done = armcal("calibrate", str(session), "--anchor", "245,-456,6.65", "--save-model", str(model), "--quiet")
    assert done.returncode == 0, done.stderr
    (tmp_path / "q.csv").write_text("q1,q2,q3,q4,q5,q6\n0,30,-10.1,0,60.7,0\n")
    done = armcal("predict", str(model), str(tmp_path / "q.csv"))
    assert done.returncode == 0, done.stderr
    header, row = done.stdout.splitlines()[:2]
    cells = row.split(",")
    assert cells[:6] == ["0.0", "30.0", "-10.1", "0.0", "60.7", "0.0"], row            # not 29.999999999999996
    assert all(len(c.split(".")[1]) <= 6 for c in cells[6:9]), row                        # mm to 1e-6
