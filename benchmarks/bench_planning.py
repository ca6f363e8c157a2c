"""Planned poses against random poses on the ``realistic`` preset, paired over seeds.

Per seed: the simulated robot of ``simulate("realistic", seed)``; N poses planned by
``armcal plan`` (D-optimal by default, refined, from the user's anchor and tool guesses, for the
model of ``--method``: physical for phys, the default, geometric for lm) and N random poses from the same
feasible distribution (same joint limits, floor and cable range, same seed); both measured by
the same simulated sensor, fitted by the same method with the same options, and tested on the
same 200 random test poses. Below 31 poses a cable run cannot fit its 31 candidates, so both
arms (and the plan) leave the cable offset out (the preset's true offset is 0). Prints per seed
and the paired mean +- sd of

* mean relative sd: the mean over the parameters identified in both arms of the method's
  reported sd divided by the parameter's typical error size (mm / mm, deg / deg), and the means
  of the length (mm) and angle (deg) parameters alone;
* test RMSE (mm) after calibration;
* planning time (s).

    python benchmarks/bench_planning.py [--n 40] [--method phys|lm] [--criterion D|A] [--no-refine]
                                        [--seeds 0-9] [--preset realistic]

Seeds 0-9 are the reported ones (figures in the README); the planner's options
(refinement, the physical model and its prior) were chosen on seeds 100-109 only.
"""
from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np

from calib_core.calibrate import run_calibration
from calib_core.io.dataset import Dataset
from calib_core.planning.optimal_poses import PlanSetup, plan_poses, random_poses
from calib_core.planning.poses import sample_poses
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate
from calib_core.runspec import Identify


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def _fit(truth, train_q, test_q, test_y, rng, drop, method, options):
    y = truth.measure(train_q, rng)
    data = Dataset(joints=np.vstack([train_q, test_q]), measurements=np.vstack([y, test_y]),
                   measurement=truth.model.measurement,
                   split=np.array(["train"] * len(train_q) + ["test"] * len(test_q)))
    run = run_calibration(data, truth.robot, replace(options, identify=Identify(drop)).with_method(method))
    model, result = run.prepared.model, run.calibrator.result_
    idx = np.flatnonzero(model.mask)
    rel = result.std[idx] / model.params.scale[idx]
    units = np.array(model.params.units)[idx]
    return {"names": [model.params.names[i] for i in idx], "rel": rel,
            "mm": float(np.mean(result.std[idx][units == "mm"])),
            "deg": float(np.degrees(np.mean(result.std[idx][units == "rad"]))),
            "test_rmse": run.metrics["after"]["test"]["rmse"]}


def run_seed(preset: str, seed: int, n: int, drop="auto", criterion: str = "D", method: str = "lm",
             refine: bool = True) -> dict:
    spec = PRESETS[preset]
    _, truth = simulate(preset, seed=seed)
    opts = truth.run_spec
    # a run needs a training row per candidate (31 for cable with the offset): below that, the
    # user zeroes the sensor (the preset's true offset is 0) and both arms fit without it
    fit_offset = opts.setup.fit_offset and not (spec.measurement == "cable" and n < 31)
    opts = replace(opts, setup=replace(opts.setup, fit_offset=fit_offset))
    setup = PlanSetup(spec.measurement, opts.setup, floor=spec.min_height, cable_range=spec.cable_range,
                      model="physical" if method == "phys" else "geometric")
    t0 = time.perf_counter()
    planned = plan_poses(truth.robot, setup, n, seed=seed, criterion=criterion, refine=refine).joints
    plan_seconds = time.perf_counter() - t0
    rand = random_poses(truth.robot, setup, n, seed=seed)
    test_rng = np.random.default_rng(10_000 + seed)
    test_q = sample_poses(truth.robot, 200, test_rng, spec.tool, spec.min_height,
                          anchor=spec.anchor if spec.measurement == "cable" else None,
                          cable_range=spec.cable_range)
    test_y = truth.measure(test_q, test_rng)
    a = _fit(truth, planned, test_q, test_y, np.random.default_rng(20_000 + seed), drop, method, opts)
    b = _fit(truth, rand, test_q, test_y, np.random.default_rng(20_000 + seed), drop, method, opts)
    common = sorted(set(a["names"]) & set(b["names"]))
    pick = lambda r: np.array([r["rel"][r["names"].index(c)] for c in common])
    return {"seed": seed, "plan_rel": float(np.mean(pick(a))), "random_rel": float(np.mean(pick(b))),
            "plan_mm": a["mm"], "random_mm": b["mm"], "plan_deg": a["deg"], "random_deg": b["deg"],
            "plan_rmse": a["test_rmse"], "random_rmse": b["test_rmse"], "plan_seconds": plan_seconds,
            "n_params": len(common), "fit_offset": opts.setup.fit_offset}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="planned vs random poses, paired over seeds")
    ap.add_argument("--preset", default="realistic", choices=sorted(PRESETS))
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--criterion", default="D", choices=["D", "A"])
    ap.add_argument("--method", default="phys", choices=["lm", "phys"],
                    help="fit of both arms; the plan is for its model (phys: also compliance, harmonics)")
    ap.add_argument("--no-refine", action="store_true", help="pool poses only (no continuous refinement)")
    ap.add_argument("--keep-near-degenerate", action="store_true",
                    help="fit without --drop-near-degenerate (default: 'auto' in both arms)")
    args = ap.parse_args(argv)
    drop = None if args.keep_near_degenerate else "auto"
    rows = [run_seed(args.preset, s, args.n, drop, args.criterion, args.method, not args.no_refine)
            for s in _seeds(args.seeds)]
    print(f"preset {args.preset}, N = {args.n} planned vs {args.n} random poses, fit {args.method} "
          f"(drop_near_degenerate={drop}{'' if rows[0]['fit_offset'] else ', no cable offset'}), "
          f"criterion {args.criterion}{'' if args.no_refine else ' refined'}, 200 test poses")
    print(f"{'seed':>4} {'rel sd plan':>12} {'random':>8} {'sd mm plan':>11} {'random':>8} "
          f"{'sd deg plan':>12} {'random':>8} {'test RMSE plan':>15} {'random':>8} {'plan s':>7}")
    for r in rows:
        print(f"{r['seed']:>4} {r['plan_rel']:>12.4f} {r['random_rel']:>8.4f} {r['plan_mm']:>11.4f} "
              f"{r['random_mm']:>8.4f} {r['plan_deg']:>12.4f} {r['random_deg']:>8.4f} "
              f"{r['plan_rmse']:>15.4f} {r['random_rmse']:>8.4f} {r['plan_seconds']:>7.2f}")
    col = lambda k: np.array([r[k] for r in rows])
    ratio = col("plan_rel") / col("random_rel")
    drmse = col("plan_rmse") - col("random_rmse")
    print(f"mean relative sd: plan/random = {ratio.mean():.3f} +- {ratio.std(ddof=1):.3f} "
          f"(reduction {100 * (1 - ratio.mean()):.1f} %; worst seed {100 * (1 - ratio.max()):.1f} %)")
    for unit in ("mm", "deg"):
        q = col(f"plan_{unit}") / col(f"random_{unit}")
        print(f"mean sd of the {unit} parameters: plan/random = {q.mean():.3f} +- {q.std(ddof=1):.3f}")
    print(f"test RMSE: plan {col('plan_rmse').mean():.4f} +- {col('plan_rmse').std(ddof=1):.4f} mm, "
          f"random {col('random_rmse').mean():.4f} +- {col('random_rmse').std(ddof=1):.4f} mm; "
          f"paired difference {drmse.mean():+.4f} +- {drmse.std(ddof=1) / np.sqrt(len(rows)):.4f} mm "
          f"(mean +- standard error), plan no larger on {int(np.sum(drmse <= 0))} of {len(rows)} seeds")
    print(f"planning time {np.median(col('plan_seconds')):.2f} s median "
          f"({col('plan_seconds').min():.2f}-{col('plan_seconds').max():.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
