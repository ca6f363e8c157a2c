"""The URDFs ArmCal exports, scored on held-out rows of the real IRB120 laser-tracker data.

    python benchmarks/bench_export.py [--methods lm,phys,em,svm,ann,bp] [--seed 0] [--json]

For each split, (a) random 785/197 (``--seed``) and (b) rows 1-800 train / 801-982 test: calibrate
each method on the training rows (reflector 1), save its model file, export the URDF, read the
URDF's ``armcal_tool`` point for every pose with a plain 4x4 forward kinematics of the URDF text
(``tests/core/urdf_reference.py``, independent of calib_core.models.kinematics), register the tracker
frame on the training rows (Kabsch + LM refine of the 6 frame parameters), and give the RMSE on
the test rows. Printed
per method: the method's own test RMSE, its URDF's, which geometry the URDF holds, and lm's URDF's.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calib_core.calibrate import run_calibration  # noqa: E402
from calib_core.use.export import export  # noqa: E402
from calib_core.io.dataset import Dataset  # noqa: E402
from calib_core.io.lasertracker import read_lasertracker  # noqa: E402
from calib_core.use.model_file import CalibratedModel, model_document  # noqa: E402
from calib_core.use.registration import register_frame  # noqa: E402
from calib_core.models.robots import load_robot  # noqa: E402
from calib_core.runspec import RunSpec, Split  # noqa: E402
from tests.core.urdf_reference import first_rows_split, held_out_rmse  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"


def splits(seed: int):
    data = read_lasertracker(DATA, smr=1)
    yield f"(a) random 785/197, seed {seed}", data, RunSpec(split=Split(seed=seed))
    yield "(b) rows 1-800 train / 801-982 test", first_rows_split(data), RunSpec(split=Split(test_fraction=None))


def one(data: Dataset, options: RunSpec, method: str) -> dict:
    start = time.perf_counter()
    run = run_calibration(data, load_robot("irb120"), options.with_method(method))
    doc = model_document(run)
    model = CalibratedModel(doc)
    urdf = export(model, "urdf")
    p = run.prepared
    stored = doc["export_geometry"]
    frame = register_frame(model.tool_positions_geometric(p.train.joints), p.train.measurements)
    own = np.linalg.norm(frame.apply(model.tool_positions_geometric(p.test.joints)) - p.test.measurements, axis=1)
    return {"method": method, "method_test": run.metrics["after"]["test"]["rmse"],
            "urdf_test": held_out_rmse(urdf, p.train, p.test), "source": stored["source"],
            "own_geometry_test": float(np.sqrt(np.mean(own ** 2))),
            "candidates": stored.get("candidates"), "seconds": time.perf_counter() - start}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--methods", default="lm,phys,em,svm,ann,bp")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not (DATA / "joints_deg.txt").is_file():
        print(f"real data not found at {DATA}", file=sys.stderr)
        return 2
    methods = [m for m in args.methods.split(",") if m]
    report = []
    for name, data, options in splits(args.seed):
        rows = [one(data, options, m) for m in dict.fromkeys(["lm", *methods])]
        lm_urdf = rows[0]["urdf_test"]
        for r in rows:
            r["lm_urdf_test"] = lm_urdf
        rows = [r for r in rows if r["method"] in methods]
        report.append({"split": name, "rows": rows})
        if not args.json:
            print(name)
            print("  test RMSE, mm, the tracker frame registered on the training rows; fitted: the candidate "
                  "fitted to the model's predictions; own: the method's geometric part (what its URDF held before)")
            print(f"  {'method':<7}{'method':>9}{'its URDF':>10}{'geometry':>10}{'lm URDF':>9}"
                  f"{'URDF - lm':>11}{'fitted':>8}{'own':>8}")
            for r in rows:
                fitted = r["candidates"]["fitted"]["test"]["rmse"] if r["candidates"] else None
                print(f"  {r['method']:<7}{r['method_test']:>9.4f}{r['urdf_test']:>10.4f}{r['source']:>10}"
                      f"{lm_urdf:>9.4f}{r['urdf_test'] - lm_urdf:>+11.4f}"
                      f"{'-' if fitted is None else format(fitted, '.4f'):>8}{r['own_geometry_test']:>8.4f}")
            print()
    if args.json:
        print(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
