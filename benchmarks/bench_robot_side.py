"""The robot side on simulated truth over seeds: filtered programs and the ISO 9283 test.

    python benchmarks/bench_robot_side.py [--seeds 5] [--first-seed 10] [--presets laser-tracker,realistic-tracker]
                                          [--methods phys3,lm]

Per simulated session (preset, seed; 300 tracker poses, 240 for training) and method
(``phys3``: phys with harmonics 1-3; identification drops near-degenerate parameters), a taught
path of 40 targets (path seed 100 + seed) is written as RAPID, URScript and KRL, filtered through
the model, resolved by a nominal controller and driven on the true robot (``SimulatedRobot``:
the truth with compliance, harmonics and the backlash taken up from one side). Printed: the true
RMS position error unfiltered / filtered / the model's own at the filtered joints (mm), the ratio
filtered / own (target <= 1.15) and filtered / unfiltered (target <= 0.25), and the RMS
orientation error unfiltered -> filtered (deg). Then the ISO 9283 test planned on the nominal
robot, run on the truth with nominal and with compensated commands (30 cycles, joint jitter
0.003 deg, sensor 0.01 mm): the largest AP_p before / after (measured) / after (predicted by the
model), the largest RP_l. Last, the times of one filter (40 targets, RAPID) and one ISO plan.
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calib_core.calibrate import run_calibration  # noqa: E402
from calib_core.models.frames import make_frames  # noqa: E402
from calib_core.robot.iso9283 import iso_report, read_measurements  # noqa: E402
from calib_core.robot.iso9283_plan import _cached_search, plan_iso  # noqa: E402
from calib_core.use.model_file import CalibratedModel, model_document  # noqa: E402
from calib_core.use.pose_compensate import compensate_poses, default_tcp  # noqa: E402
from calib_core.robot.program_filter import filter_program  # noqa: E402
from calib_core.robot.programs import LANGUAGES, rapid  # noqa: E402
from calib_core.simulate.session import simulate  # noqa: E402
from calib_core.simulate.robot import SimulatedRobot  # noqa: E402
from calib_core.runspec import Identify
from tests.core.robot_side_truth import filter_on_truth, iso_campaign, program_text, rms, taught_path  # noqa: E402

METHODS = {"phys3": ("phys", {"harmonics": [1, 2, 3]}), "phys": ("phys", {}), "lm": ("lm", {})}


def model_for(preset: str, seed: int, method: str):
    data, truth = simulate(preset, seed=seed)
    key, options = METHODS[method]
    spec = replace(truth.run_spec, identify=Identify("auto")).with_method(key, options)
    run = run_calibration(data, truth.robot, spec)
    return CalibratedModel(model_document(run)), SimulatedRobot(truth)


def iso_on_truth(model, robot, seed: int) -> dict:
    tcp = default_tcp(model)
    plan = plan_iso(model.robot, tcp=tcp)
    rng = np.random.default_rng(500 + seed)
    before = read_measurements(iso_campaign(robot, model, plan, plan.joints, rng))
    comp = compensate_poses(model, make_frames(np.broadcast_to(plan.orientation, (5, 3, 3)), plan.points),
                            plan.joints, tcp=tcp)
    after = read_measurements(iso_campaign(robot, model, plan, comp.joints, rng))
    r = iso_report(before, model=model, after=after)
    return {"AP_before": r["before"]["summary"]["AP_p"], "AP_after": r["after_measured"]["summary"]["AP_p"],
            "AP_predicted": r["after_predicted"]["summary"]["AP_p"], "RP_before": r["before"]["summary"]["RP_l"],
            "RP_after": r["after_measured"]["summary"]["RP_l"], "cube": plan.size}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=10)
    ap.add_argument("--presets", default="laser-tracker,realistic-tracker")
    ap.add_argument("--methods", default="phys3,lm")
    args = ap.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for preset in args.presets.split(","):
        for method in args.methods.split(","):
            rows, isos = {k: [] for k in LANGUAGES}, []
            for seed in seeds:
                model, robot = model_for(preset, seed, method)
                q = taught_path(model.robot, default_tcp(model), 40, seed=100 + seed)
                for key in LANGUAGES:
                    r = filter_on_truth(key, model, robot, q, start=q[0])
                    rows[key].append([rms(r["unfiltered"]), rms(r["filtered"]), rms(r["model_own"]),
                                      rms(r["orientation_unfiltered_deg"]), rms(r["orientation_filtered_deg"])])
                isos.append(iso_on_truth(model, robot, seed))
            print(f"\n{preset}, {method}, seeds {seeds.start}-{seeds.stop - 1}: true RMS error over 40 targets, mean "
                  f"(worst seed) of the ratios")
            print(f"  {'language':<9}{'unfiltered':>11}{'filtered':>10}{'own':>8}{'filt/own':>16}{'filt/unfilt':>18}"
                  f"{'orientation deg':>20}")
            for key, vals in rows.items():
                a = np.array(vals)
                own_ratio, unf_ratio = a[:, 1] / a[:, 2], a[:, 1] / a[:, 0]
                print(f"  {key:<9}{a[:, 0].mean():>11.3f}{a[:, 1].mean():>10.3f}{a[:, 2].mean():>8.3f}"
                      f"{own_ratio.mean():>9.4f} ({own_ratio.max():.4f}){unf_ratio.mean():>10.3f} ({unf_ratio.max():.3f})"
                      f"{a[:, 3].mean():>10.3f} -> {a[:, 4].mean():.3f}")
            ap_b, ap_a, ap_p = (np.array([i[k] for i in isos]) for k in ("AP_before", "AP_after", "AP_predicted"))
            print(f"  ISO 9283 (cube {np.mean([i['cube'] for i in isos]):.1f} mm): largest AP_p before {ap_b.mean():.3f}, "
                  f"after measured {ap_a.mean():.3f} (worst {ap_a.max():.3f}), after predicted {ap_p.mean():.3f} mm; "
                  f"largest RP_l {np.mean([i['RP_before'] for i in isos]):.4f} -> "
                  f"{np.mean([i['RP_after'] for i in isos]):.4f} mm")
    model, robot = model_for("laser-tracker", args.first_seed, "lm")
    text = program_text("rapid", model.robot, default_tcp(model), taught_path(model.robot, default_tcp(model), 40, 1))
    times = []
    for _ in range(3):
        t = time.perf_counter()
        filter_program(model, text, rapid)
        times.append(time.perf_counter() - t)
    plans = []
    for _ in range(3):
        _cached_search.cache_clear()            # the cube search itself, not its cached answer
        t = time.perf_counter()
        plan_iso(model.robot, tcp=default_tcp(model))
        plans.append(time.perf_counter() - t)
    print(f"\nfilter of 40 RAPID targets: {np.median(times):.2f} s (median of 3); ISO plan: "
          f"{np.median(plans):.2f} s (median of 3, uncached)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
