"""Another tool point: calibrate with reflector SMR1, predict SMR3 and SMR2 (printed, not asserted).

``python benchmarks/bench_transfer.py [--first-seed 1 --seeds 10] [--methods all] [--poses 10]``

Per seed, the 982 real IRB120 poses are split 50/50 (seed = split seed); every method is fitted
with its defaults on the SMR1 positions of the training poses. For SMR3 (about 150 mm from SMR1
on the same tool) and SMR2, the new tool's offset is fitted (:func:`calib_core.use.transfer.fit_tool`)
on ``--poses`` training poses only (the first of a permutation of the training poses drawn with
the seed), with everything else the method calibrated held, and the method predicts that
reflector on the test poses with what transfers (``predict_for_tool``). "before" is the nominal
robot (tracker frame fitted on SMR1) with the new offset fitted the same way.

Prints the test RMSE per method (mean +- sd over seeds) for SMR1 (its own tool), SMR3 and SMR2,
and the paired difference to "before" on SMR3 and SMR2: the units are random splits of one data
set, so the t interval has Nadeau and Bengio's correction (n_test / n_train = 1). Targets of
issue 21: every geometric and hybrid method below "before" on SMR3; phys and em at 0.50 mm or
less. Tuned on seeds 100-104 (the choices of the transfer rules; rbf's on seeds 1-3, so the
README also gives its figures on seeds 11-20); the defaults report seeds 1-10.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib_core.analysis import metrics, stats
from calib_core.methods import algorithm_keys, calibrator_class, make_calibrator
from calib_core.calibrate import prepare
from calib_core.io.split import split_indices
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.robots import load_robot
from calib_core.use.transfer import fit_tool
from calib_core.runspec import RunSpec, Setup, Split

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"
START = {3: (150.0, 0.0, 120.0), 2: (75.0, 90.0, 215.0)}     # rough offsets of SMR3, SMR2 (mm)


def unit(seed: int, methods: list[str], poses: int, data: dict) -> dict:
    """Test RMSE per method and reflector for one 50/50 split."""
    n = len(data[1])
    train, test = split_indices(n, test_fraction=0.5, seed=seed)
    split = np.full(n, "train", dtype=object)
    split[test] = "test"
    p = prepare(replace(data[1], split=split), load_robot("irb120"), RunSpec(Setup(tool=(0, 0, 118)), Split(seed=seed)))
    few = np.sort(np.random.default_rng(seed).permutation(train)[:poses])
    out = {}
    for method in ["before"] + methods:
        if method == "before":
            own = p.model.predict(None, p.test.joints)

            def moved(q, tool):
                return p.model.with_tool(tool).predict(None, q)
        else:
            cal = make_calibrator(method, random_state=seed).fit(p.train, p.model)
            own, moved = cal.predict(p.test.joints), cal.predict_for_tool
        row = {1: metrics.rmse(p.test.measurements, own)}
        for smr in (3, 2):
            d = data[smr]
            tool, _ = fit_tool(moved, d.joints[few], d.measurements[few], START[smr])
            row[smr] = metrics.rmse(d.measurements[test], moved(d.joints[test], tool))
        out[method] = row
        print(f"seed {seed}: {method:<7} SMR1 {row[1]:.4f}  SMR3 {row[3]:.4f}  SMR2 {row[2]:.4f} mm", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--methods", default="all", help="comma-separated keys or 'all'")
    parser.add_argument("--poses", type=int, default=10, help="training poses the new tool offset is fitted on")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    methods = algorithm_keys() if args.methods == "all" else args.methods.split(",")
    data = {k: read_lasertracker(REAL, smr=k) for k in (1, 2, 3)}
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    units = [unit(s, methods, args.poses, data) for s in seeds]
    print(f"\nTest RMSE (mm), mean +- sd over 50/50 splits {seeds[0]}-{seeds[-1]}; new tool offsets fitted on "
          f"{args.poses} training poses; paired difference to 'before' with the Nadeau-Bengio corrected t "
          f"(n_test/n_train = 1):")
    print(f"{'method':<8}{'kind':<12}{'transfer':<9}{'SMR1':>16}{'SMR3':>16}{'SMR2':>16}"
          f"{'SMR3 - before [95 %], p':>40}{'SMR2 - before':>14}")
    summary = {}
    for method in ["before"] + methods:
        col = {smr: [u[method][smr] for u in units] for smr in (1, 3, 2)}
        kind = "" if method == "before" else calibrator_class(method).kind
        transfer = "" if method == "before" else calibrator_class(method).transfer
        line = f"{method:<8}{kind:<12}{transfer:<9}" + "".join(
            f"{np.mean(col[s]):>9.4f} +- {np.std(col[s], ddof=1):.3f}" for s in (1, 3, 2))
        entry = {"kind": kind, "transfer": transfer, **{f"smr{s}": col[s] for s in (1, 3, 2)}}
        if method != "before":
            diffs = {s: stats.paired_difference(col[s], [u["before"][s] for u in units], test_train_ratio=1.0)
                     for s in (3, 2)}
            d = diffs[3]
            line += f"   {d['mean']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}], p {d['p_value']:.2g}" \
                    f"   {diffs[2]['mean']:+.4f}"
            entry["minus_before"] = diffs
        print(line)
        summary[method] = entry
    before3 = np.mean(summary["before"]["smr3"])
    print()
    for method in methods:
        mean3 = np.mean(summary[method]["smr3"])
        if summary[method]["kind"] in ("geometric", "hybrid"):
            print(f"{method}: SMR3 {mean3:.4f} below before {before3:.4f}: "
                  f"{'reached' if mean3 < before3 else 'NOT reached'}")
        if method in ("phys", "em"):
            print(f"{method}: SMR3 {mean3:.4f} <= 0.50 mm: {'reached' if mean3 <= 0.50 else 'NOT reached'}")
    if args.json:
        args.json.write_text(json.dumps({"seeds": seeds, "poses": args.poses, "methods": summary}, indent=1))


if __name__ == "__main__":
    main()
