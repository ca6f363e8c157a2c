"""How often every method reports progress: the longest stretch of work without a report.

    python benchmarks/bench_progress.py                     # real data (785 training points) and paper preset
    python benchmarks/bench_progress.py --data paper --methods em,ga

For each method, the whole pipeline (``run_calibration``: the setup fit on the nominal model,
then the method) runs with a progress callback that notes the wall-clock time of each report.
The gaps are the times between the start, each report and the end; a cancel waits for the next
report, and a bar with no report looks frozen. Prints, per method: reports, fit seconds, the
longest gap and the report it followed, and whether the reported fractions only went forwards.
Timings are wall clock on a shared machine: read the gaps against the 2 s target with that in mind.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from calib_core.methods import algorithm_keys
from calib_core.calibrate import run_calibration
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Split

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "irb120-lasertracker"


def data_sets(which: str) -> dict:
    """{name: (dataset, robot, options)}: the real positions (random 785/197 split) and the paper preset."""
    out = {}
    if which in ("real", "both"):
        out["real 785"] = (read_lasertracker(REAL), load_robot("irb120"), RunSpec(split=Split(seed=0)))
    if which in ("paper", "both"):
        data, truth = simulate("paper", seed=0)
        out["paper 96"] = (data, truth.robot, truth.run_spec)
    return out


def gaps_of(dataset, robot, options, method: str) -> dict:
    """Run one method; the times (s after the start) and messages of its progress reports."""
    reports = []
    start = time.perf_counter()
    run_calibration(dataset, robot, options.with_method(method),
                    progress=lambda f, m: reports.append((time.perf_counter() - start, f, m)))
    end = time.perf_counter() - start
    times = np.array([0.0, *(t for t, _, _ in reports), end])
    gaps = np.diff(times)
    worst = int(np.argmax(gaps))
    fractions = [f for _, f, _ in reports]
    return {"method": method, "reports": len(reports), "seconds": round(end, 2),
            "max_gap": round(float(gaps[worst]), 2),
            "after": "(start)" if worst == 0 else reports[worst - 1][2],
            "forwards": bool(np.all(np.diff(fractions) >= -1e-12)) if fractions else True}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--data", choices=("real", "paper", "both"), default="both")
    parser.add_argument("--methods", default="all", help="comma-separated method keys, or all")
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = parser.parse_args(argv)
    methods = algorithm_keys() if args.methods == "all" else args.methods.split(",")
    out = {}
    for name, (dataset, robot, options) in data_sets(args.data).items():
        rows = out[name] = []
        if not args.json:
            print(f"\n{name}\n{'method':8} {'reports':>8} {'fit s':>7} {'max gap s':>10}  forwards  longest gap after")
        for method in methods:
            row = gaps_of(dataset, robot, options, method)
            rows.append(row)
            if not args.json:
                print(f"{method:8} {row['reports']:8d} {row['seconds']:7.2f} {row['max_gap']:10.2f}  "
                      f"{'yes' if row['forwards'] else 'NO':8}  {row['after'][:70]}", flush=True)
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
