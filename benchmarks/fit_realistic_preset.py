"""Size the ``realistic`` simulator preset to the real IRB120 (../shared/data/irb120-lasertracker).

1. The real data: LM with the tracker frame and tool fitted, test RMSE before and after
   (random 80/20 splits, seeds 0-4).
2. The non-geometric sizes: the real residual after LM is fitted (jointly with the geometric
   Jacobian, so that nothing the geometry can absorb is counted) by joint-2/3 compliance levers
   and h = 2, 3 gear harmonics of joints 1-5 through d p / d q; prints the sizes in degrees.
3. The preset against it: ``realistic-tracker`` read at the real poses and ``realistic`` (cable)
   on its own poses, same figures over seeds 0-4.

    python benchmarks/fit_realistic_preset.py [--data DIR]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from calib_core.calibrate import run_calibration
from calib_core.io.dataset import Dataset
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.kinematics import forward_jacobian
from calib_core.models.measurement import tracker_rotation
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Setup, Split

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "irb120-lasertracker"
SEEDS = range(5)


def _summary(label, before, after):
    print(f"{label:<44} before {np.mean(before):.3f} +- {np.std(before):.3f} mm   "
          f"after LM {np.mean(after):.3f} +- {np.std(after):.3f} mm")


def _lm(data, robot, tool, anchor=None):
    before, after = [], []
    for seed in SEEDS:
        spec = RunSpec(setup=Setup(tool=tool, anchor=anchor), split=Split(seed=seed))
        m = run_calibration(data, robot, spec).metrics
        before.append(m["before"]["test"]["rmse"])
        after.append(m["after"]["test"]["rmse"])
    return before, after


def nongeometric_sizes(data: Dataset, robot) -> dict:
    """Least-squares compliance and harmonic sizes (deg) of the residual after an LM fit."""
    run = run_calibration(data, robot, RunSpec(setup=Setup(tool=(0, 0, 118)), split=Split(test_fraction=0.0)))
    model = run.prepared.model.with_values(run.calibrator.result_.values)
    q = data.joints
    _, Jg = model.jacobian(None, q)
    kin, tool = model.values[:model.n_kin], model.values[model.n_kin:model.n_kin + 3]
    _, Jk, _ = forward_jacobian(model.chain, kin, q, tool)
    M = model.base2tracker @ tracker_rotation(model.values[-6:-3])
    theta = [robot.parameter_names.index(f"theta{j + 1}") for j in range(6)]
    Jq = np.einsum("ij,njk->nik", M, Jk[:, :, theta])          # (N, 3, 6) d y / d q
    q2, q3 = q[:, 1], q[:, 2]
    forearm = 200.0 * np.cos(q2 + q3)                            # the simulator's levers
    cols = [Jq[:, :, 1] * ((135 * np.sin(q2) + 1.6 * (270 * np.sin(q2) + forearm)) / (135 + 1.6 * 470))[:, None],
            Jq[:, :, 2] * (forearm / 200.0)[:, None]]
    for j in range(5):
        for h in (2, 3):
            cols += [Jq[:, :, j] * np.sin(h * q[:, j])[:, None], Jq[:, :, j] * np.cos(h * q[:, j])[:, None]]
    B = np.stack(cols, axis=-1)
    r = data.measurements - model.predict(None, q)
    A = np.concatenate([Jg, B], axis=2).reshape(-1, Jg.shape[2] + B.shape[2])
    coef, *_ = np.linalg.lstsq(A, r.ravel(), rcond=None)
    c = coef[Jg.shape[2]:]
    left = (r.ravel() - A @ coef).reshape(-1, 3)
    amps = np.degrees(np.hypot(c[2::2], c[3::2])).reshape(5, 2)
    return {"compliance2": float(np.degrees(abs(c[0]))), "compliance3": float(np.degrees(abs(c[1]))),
            "harmonics_deg (joint x h=2,3)": np.round(amps, 4).tolist(),
            "residual_after_lm_mm": float(np.sqrt(np.mean(np.sum(r ** 2, axis=1)))),
            "residual_after_basis_mm": float(np.sqrt(np.mean(np.sum(left ** 2, axis=1))))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(DATA))
    args = ap.parse_args(argv)
    robot = load_robot("irb120")
    real = read_lasertracker(args.data)
    _summary("real IRB120, 3-D (982 poses)", *_lm(real, robot, (0, 0, 118)))
    for key, value in nongeometric_sizes(real, robot).items():
        print(f"  fitted {key}: {value}")
    before, after = [], []
    for seed in SEEDS:
        _, truth = simulate("realistic-tracker", seed=seed)
        y = truth.measure(real.joints, np.random.default_rng(100 + seed))
        sim = Dataset(joints=real.joints, measurements=y, measurement="position")
        b, a = _lm(sim, robot, truth.run_spec.setup.tool)
        before.append(np.mean(b))
        after.append(np.mean(a))
    _summary("realistic-tracker read at the real poses", before, after)
    before, after = [], []
    for seed in SEEDS:
        data, truth = simulate("realistic", seed=seed)
        m = run_calibration(data, truth.robot, truth.run_spec).metrics
        before.append(m["before"]["test"]["rmse"])
        after.append(m["after"]["test"]["rmse"])
    _summary("realistic (cable, 120 poses)", before, after)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
