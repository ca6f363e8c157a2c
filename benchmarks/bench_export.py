"""The URDFs ArmCal exports, scored on held-out rows of the real IRB120 laser-tracker data.

    python benchmarks/bench_export.py [--methods lm,phys,em,svm,ann,bp] [--seed 0] [--json]

For each split, (a) random 785/197 (``--seed``) and (b) rows 1-800 train / 801-982 test: calibrate
each method on the training rows (reflector 1), save its model file, export the URDF, read the
URDF's ``armcal_tool`` point for every pose with a plain 4x4 forward kinematics of the URDF text
(written here, independent of calib_core.kinematics), register the tracker frame on the training
rows (Kabsch + LM refine of the 6 frame parameters), and give the RMSE on the test rows. Printed
per method: the method's own test RMSE, its URDF's, which geometry the URDF holds, and lm's URDF's.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from calib_core.calibrate import run_calibration
from calib_core.data import Dataset
from calib_core.export import export
from calib_core.lasertracker import read_lasertracker
from calib_core.model_file import CalibratedModel, model_document
from calib_core.registration import register_frame
from calib_core.robots import load_robot
from calib_core.runspec import RunSpec, Split

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"


def _rotation(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def urdf_points(text: str, tip: str, joints: np.ndarray) -> np.ndarray:
    """Origin (N, 3) mm of link ``tip`` of a URDF at joints (N, n) rad: 4x4 products, batched over poses."""
    root = ET.fromstring(text)
    by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    path, link = [], tip
    while link in by_child:
        path.append(by_child[link])
        link = by_child[link].find("parent").get("link")
    T = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
    k = 0
    for joint in reversed(path):
        origin = joint.find("origin")
        O = np.eye(4)
        O[:3, :3] = _rotation(np.array([float(v) for v in origin.get("rpy").split()]))
        O[:3, 3] = [float(v) for v in origin.get("xyz").split()]
        T = T @ O
        if joint.get("type") in ("revolute", "continuous"):
            a = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
            a /= np.linalg.norm(a)
            K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            q = joints[:, k][:, None, None]
            Rq = np.broadcast_to(np.eye(4), (len(joints), 4, 4)).copy()
            Rq[:, :3, :3] = np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * (K @ K)
            T = T @ Rq
            k += 1
    return T[:, :3, 3] * 1000.0


def urdf_test_rmse(text: str, train: Dataset, test: Dataset) -> float:
    """RMSE (mm) on ``test`` of the URDF's tool point, the tracker frame registered on ``train``."""
    frame = register_frame(urdf_points(text, "armcal_tool", train.joints), train.measurements)
    e = np.linalg.norm(frame.apply(urdf_points(text, "armcal_tool", test.joints)) - test.measurements, axis=1)
    return float(np.sqrt(np.mean(e ** 2)))


def splits(seed: int):
    data = read_lasertracker(DATA, smr=1)
    yield f"(a) random 785/197, seed {seed}", data, RunSpec(split=Split(seed=seed))
    rows = Dataset(joints=data.joints, measurements=data.measurements, measurement="position",
                   split=np.array(["train"] * 800 + ["test"] * (len(data) - 800)))
    yield "(b) rows 1-800 train / 801-982 test", rows, RunSpec(split=Split(test_fraction=None))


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
            "urdf_test": urdf_test_rmse(urdf, p.train, p.test), "source": stored["source"],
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
