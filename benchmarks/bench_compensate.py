"""Compensation on simulated truth over seeds: true tool-point error when the robot is commanded
the nominal joints vs the compensated ones, against the calibrated model's own residual; and the
time to compensate 1,000 targets.

    python benchmarks/bench_compensate.py [--seeds 5] [--methods lm,ann]

The simulated robot (laser-tracker preset, 300 training poses) has geometric errors, joint
compliance and gear harmonics (no backlash, so the error is a function of q and can be re-evaluated
at the compensated joints), sensor noise 0.02 mm; targets are the nominal model's tool points of 80
fresh poses, named in the calibrated base frame.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from calib_core.calibrate import run_calibration
from calib_core.use.compensate import compensate
from calib_core.io.dataset import Dataset
from calib_core.models.kinematics import forward
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.simulate.presets import PRESETS, NonGeometric
from calib_core.simulate.session import joint_errors, simulate
from calib_core.runspec import RunSpec, Setup, Split

SIZES = replace(NonGeometric(), backlash=0.0)


def rms(e):
    return float(np.sqrt(np.mean(e ** 2)))


def one(seed: int, key: str) -> dict:
    _, truth = simulate(replace(PRESETS["laser-tracker"], n_poses=300), seed=seed, nongeometric=False)
    rng = np.random.default_rng(1000 + seed)
    dq = lambda q: joint_errors(q, SIZES, np.random.default_rng(seed))   # noqa: E731 (fixed phases)
    lo, hi = truth.robot.joint_limits.T * 0.8
    q = rng.uniform(lo, hi, size=(300, 6))
    y = truth.predict(q + dq(q)) + rng.normal(0, 0.02, size=(300, 3))
    run = run_calibration(Dataset(joints=q, measurements=y, measurement="position"), truth.robot,
                          RunSpec(setup=Setup(tool=(0, 0, 118)), split=Split(seed=seed)).with_method(key))
    model = CalibratedModel(model_document(run))
    q0 = rng.uniform(lo * 0.9, hi * 0.9, size=(80, 6))
    targets = forward(model.geometry.chain, truth.robot.parameter_vector, q0, model.tool)
    M, t = model.base2tracker()
    wanted = targets @ M.T + t
    comp = compensate(model, targets, q0)
    true_err = lambda qq: np.linalg.norm(truth.predict(qq + dq(qq)) - wanted, axis=1)   # noqa: E731
    level = np.linalg.norm(truth.predict(q0 + dq(q0)) - model.predict(q0), axis=1)
    return {"nominal": rms(true_err(q0)), "compensated": rms(true_err(comp.joints)), "model": rms(level),
            "predicted_max": float(comp.error.max())}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--methods", default="lm,ann")
    args = ap.parse_args()
    print(f"{'method':<6}{'nominal joints':>24}{'compensated':>24}{'model residual':>24}   (true RMS error, mm; "
          f"median [min, max] over seeds 0-{args.seeds - 1})")
    for key in args.methods.split(","):
        rows = [one(s, key) for s in range(args.seeds)]
        cells = []
        for k in ("nominal", "compensated", "model"):
            v = np.array([r[k] for r in rows])
            cells.append(f"{np.median(v):.3f} [{v.min():.3f}, {v.max():.3f}]")
        print(f"{key:<6}" + "".join(f"{c:>24}" for c in cells) +
              f"   largest predicted error {max(r['predicted_max'] for r in rows):.1e} mm")
    _, truth = simulate("laser-tracker", seed=0)
    data, _ = simulate("laser-tracker", seed=0)
    model = CalibratedModel(model_document(run_calibration(data, truth.robot, truth.run_spec)))
    rng = np.random.default_rng(0)
    lo, hi = truth.robot.joint_limits.T * 0.8
    q0 = rng.uniform(lo, hi, size=(1000, 6))
    targets = model.tool_positions(q0) + rng.normal(0, 1.0, size=(1000, 3))
    times = []
    for _ in range(5):
        start = time.perf_counter()
        compensate(model, targets, q0)
        times.append(time.perf_counter() - start)
    print(f"compensate 1,000 targets (lm model): median {1000 * np.median(times):.0f} ms "
          f"[{1000 * min(times):.0f}, {1000 * max(times):.0f}] over 5 repeats")


if __name__ == "__main__":
    main()
