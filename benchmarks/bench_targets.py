"""Every reflector at once vs one at a time, on the real IRB120 data (issue 23's Done-when).

For each split seed (80/20 random splits by pose; every target of a pose on the same side) and
method: the joint fit of all reflectors and the one-reflector fit of each, scored on that
reflector's test rows; the paired differences joint - single per reflector over the seeds with
the Nadeau-Bengio corrected t interval (random splits of one data set); the correlated pairs
(|r| >= 0.9) of each one-reflector fit and their correlation in the joint fit, the condition
numbers (unit columns) of both and of the parameters both share (kinematics and tracker frame, the
tool points projected out: the comparable pair, as the joint fit has two more tool points), and
the flange orientation error before and after the joint fit, the reflectors' mutual distances in
the readings and in the joint fit's tool points; the wrist pairs' correlation in
lm's fits with independent reading noise, with a pose's readings sharing their error (the
pose-clustered sandwich of the diagnostics) and over bootstrap resamples of the training poses.
With ``--transfer``: another tool point, as a lab uses a calibration: fit on some reflectors,
fit the held-out reflector's tool offset on ``--poses`` training poses (everything else held,
:func:`calib_core.use.transfer.fit_tool`) and score it on the test rows; the fit on the other two
reflectors together against the fit on each of them alone.

    python benchmarks/bench_targets.py                      # seeds 10-19 (not tuned on), lm and phys
    python benchmarks/bench_targets.py --seeds 0-2 --methods lm
    python benchmarks/bench_targets.py --transfer --methods lm,phys,em
    python benchmarks/bench_targets.py --methods phys --single-options '{"tool_tilt": true}'
    python benchmarks/bench_targets.py --methods phys \
        --joint-options '{"compliance": false, "harmonics": [], "tool_tilt": true}' \
        --single-options '{"compliance": false, "harmonics": [], "tool_tilt": false}'   # lm + the tilt
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from calib_core.analysis import stats
from calib_core.analysis.observability import diagnose, scaled_regressor, target_comparison
from calib_core.methods.least_squares import covariance
from calib_core.calibrate import prepare, run_calibration
from calib_core.io.lasertracker import read_lasertracker
from calib_core.models.robots import load_robot
from calib_core.io.dataset import Dataset
from calib_core.runspec import RunSpec
from calib_core.use.transfer import fit_tool

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "irb120-lasertracker"
PAIR_LIMIT = 0.9


def seeds_arg(text: str) -> list[int]:
    """``10-19`` or ``1,4,7`` -> seeds."""
    if "-" in text:
        low, high = (int(v) for v in text.split("-"))
        return list(range(low, high + 1))
    return [int(v) for v in text.split(",")]


def rmse(errors: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(errors))))


def correlations(d: dict, kind: str = "correlation") -> dict:
    """``{(a, b): r}`` of a run's identified parameters from its diagnostics ``d`` (at the estimate,
    training poses); ``kind`` ``"correlation"`` (independent reading noise) or
    ``"correlation_pose_clustered"`` (a pose's readings share their error; the run's residuals)."""
    names, R = d["names"], np.asarray(d[kind], dtype=float)
    return {(names[i], names[j]): float(R[i, j]) for i in range(len(names)) for j in range(i + 1, len(names))}


def pair_value(table: dict, a: str, b: str):
    """r of the pair (a, b) in a :func:`correlations` table, either order; None if not both identified."""
    return table.get((a, b), table.get((b, a)))


WRIST_PAIRS = (("a5", "theta5"), ("d5", "alpha5"))


def wrist_pairs(data, robot, seed: int, resamples: int) -> list[str]:
    """The wrist pairs' correlation in lm's fits (drop_near_degenerate off) at the estimate, three
    ways: independent reading noise, a pose's readings sharing their error (the pose-clustered
    sandwich with the fit's residuals), and the spread of the estimates over ``resamples``
    bootstrap resamples of the training poses (each refitted; the measured counterpart)."""
    spec = RunSpec.parse({"split": {"seed": seed}, "identify": {"drop_near_degenerate": "off"}})
    lines = [f"\nwrist pairs in lm's fits (seed {seed}, drop_near_degenerate off, at the estimate): r with "
             f"independent reading noise / with a pose's readings sharing their error (pose-clustered) / "
             f"over {resamples} bootstrap resamples of the training poses"]
    for names in [(n,) for n in data.target_names] + [data.target_names]:
        run = run_calibration(of_targets(data, names), robot, spec)
        d = run.diagnostics()
        iid, clustered = correlations(d), correlations(d, "correlation_pose_clustered")
        p, cal = run.prepared, run.calibrator
        index = [p.model.params.names.index(n) for pair in WRIST_PAIRS for n in pair]
        rng = np.random.default_rng(seed)
        estimates = []
        for _ in range(resamples):
            counts = np.bincount(rng.integers(0, len(p.train), len(p.train)), minlength=len(p.train))
            refit = type(cal)(**cal.get_params()).fit(p.train, p.model, sample_weight=counts.astype(float))
            estimates.append(refit.result_.values[index])
        boot = np.corrcoef(np.array(estimates).T)
        parts = [f"({a}, {b}) {pair_value(iid, a, b):+.3f} / {pair_value(clustered, a, b):+.3f} / "
                 f"{boot[2 * k, 2 * k + 1]:+.3f}" for k, (a, b) in enumerate(WRIST_PAIRS)]
        lines.append(f"  {'+'.join(names):<15}" + ";  ".join(parts))
    return lines


def in_joint(parameter: str, target: str) -> str:
    """A one-target fit's parameter name in the joint fit (``tool_x`` -> ``tool_x[SMR1]``)."""
    return f"{parameter}[{target}]" if parameter.startswith("tool_") else parameter


def condition(run, d: dict) -> tuple[float, float]:
    """Condition numbers (unit columns): at the start (identifiability) and at the estimate."""
    at_estimate = d["indices"].get("condition_number_unit_columns")
    return run.prepared.identifiability.condition_number, float(at_estimate)


def one_seed(data, robot, method: str, seed: int, identify: str, single_options: dict | None = None,
             joint_options: dict | None = None) -> dict:
    """Joint and one-reflector fits of one split; ``single_options`` / ``joint_options`` the method's
    options of the one-reflector / the joint fits only (defaults otherwise)."""
    spec = RunSpec.parse({"split": {"seed": seed}, "method": {"key": method},
                          "identify": {"drop_near_degenerate": identify}})
    single_spec = spec if not single_options else spec.with_method(method, single_options)
    joint = run_calibration(data, robot, spec if not joint_options else spec.with_method(method, joint_options))
    joint_d = joint.diagnostics()
    out = {"joint": {}, "single": {}, "joint_train": {}, "single_train": {}, "pairs": {}, "orientation": joint.orientation_metrics(),
           "condition": {"joint": condition(joint, joint_d)}, "n_test": len(joint.prepared.test),
           "n_train": len(joint.prepared.train)}
    joint_r, joint_rc = correlations(joint_d), correlations(joint_d, "correlation_pose_clustered")
    out["tool_distances"] = pair_distances(joint.calibrator.model_.tools[None])[0]
    out["wrist_clustered"] = {f"{a},{b}": pair_value(joint_rc, a, b) for a, b in WRIST_PAIRS}
    for k, name in enumerate(data.target_names):
        single = run_calibration(data.target(name), robot, single_spec)
        assert np.array_equal(single.prepared.test_index, joint.prepared.test_index)
        out["joint"][name] = rmse(joint.target_errors["after"]["test"][:, k])
        out["single"][name] = rmse(single.errors["after"]["test"])
        out["joint_train"][name] = rmse(joint.target_errors["after"]["train"][:, k])
        out["single_train"][name] = rmse(single.errors["after"]["train"])
        single_d = single.diagnostics()
        out["condition"][name] = condition(single, single_d)
        out["pairs"][name] = [(a, b, r, pair_value(joint_r, in_joint(a, name), in_joint(b, name)),
                               pair_value(joint_rc, in_joint(a, name), in_joint(b, name)))
                              for (a, b), r in correlations(single_d).items() if abs(r) >= PAIR_LIMIT]
    return out


def pair_distances(points: np.ndarray) -> np.ndarray:
    """Distances (N, K(K-1)/2) mm between the K targets of each row of points (N, K, 3), pairs in
    the order (0, 1), (0, 2), ..., (1, 2), ..."""
    i, j = np.triu_indices(points.shape[1], 1)
    return np.linalg.norm(points[:, i] - points[:, j], axis=-1)


def mutual_distances(data: Dataset, poses: int = 30) -> list[str]:
    """The reflectors' mutual distances as the readings measure them: a rigid tool keeps them, and a
    tracker measures them at every pose with its own noise only (no robot error enters), so a known
    distance given as a constraint would have to be known better than the sd of their mean."""
    d = pair_distances(data.measurements.reshape(len(data), -1, 3))
    i, j = np.triu_indices(len(data.target_names), 1)
    lines = [f"\nmutual distances of the reflectors in the readings (all {len(data)} poses; mm): mean, sd per pose, "
             f"sd of the mean of {poses} poses"]
    for k, (a, b) in enumerate(zip(i, j)):
        lines.append(f"  {data.target_names[a]}-{data.target_names[b]}: {d[:, k].mean():.4f}, "
                     f"{d[:, k].std(ddof=1):.4f}, {d[:, k].std(ddof=1) / np.sqrt(poses):.4f}")
    return lines


def of_targets(data: Dataset, names: tuple) -> Dataset:
    """The data set of the named targets only (same rows)."""
    columns = np.concatenate([np.arange(3 * k, 3 * k + 3) for k in map(data.target_names.index, names)])
    return Dataset(data.joints, data.measurements[:, columns], "position", data.split,
                   targets=names if len(names) > 1 else None)


def transfer_seed(data, robot, method: str, seed: int, poses: int) -> dict:
    """Test RMSE (mm) of each held-out reflector from a fit on the other two together and on each alone."""
    spec = RunSpec.parse({"split": {"seed": seed}, "method": {"key": method}})
    out = {}
    for held in data.target_names:
        others = tuple(n for n in data.target_names if n != held)
        row = {}
        for label, names in [("+".join(others), others)] + [(n, (n,)) for n in others]:
            run = run_calibration(of_targets(data, names), robot, spec)
            train, test = run.prepared.train_index, run.prepared.test_index
            few = np.sort(np.random.default_rng(seed).permutation(train)[:poses])
            target = data.target(held)
            moved = run.calibrator.predict_for_tool
            start = run.prepared.model.tools.mean(axis=0)
            tool, _ = fit_tool(moved, target.joints[few], target.measurements[few], start)
            row[label] = rmse(np.linalg.norm(target.measurements[test] - moved(target.joints[test], tool), axis=1))
        out[held] = row
    return out


def transfer_report(method: str, results: list[dict], names: tuple, ratio: float, poses: int) -> list[str]:
    lines = [f"\n## {method}: another tool point ({poses} poses fix its offset), test RMSE (mm), "
             f"{len(results)} seeds"]
    for held in names:
        labels = list(results[0][held])
        joint = [r[held][labels[0]] for r in results]
        text = f"{held} from {labels[0]} {np.mean(joint):.4f}"
        for label in labels[1:]:
            alone = [r[held][label] for r in results]
            d = stats.paired_difference(joint, alone, test_train_ratio=ratio)
            text += (f"; from {label} alone {np.mean(alone):.4f} (together - alone {d['mean']:+.4f} "
                     f"[{d['low']:+.4f}, {d['high']:+.4f}], {d['wins']}/{d['n']} wins)")
        lines.append(text)
    return lines


def identifiability(data, robot, seed: int) -> list[str]:
    """Correlations and condition numbers of the same candidates (only exact dependencies dropped),
    at the start of the fit, one reflector vs all."""
    spec = RunSpec.parse({"split": {"seed": seed}, "identify": {"drop_near_degenerate": "off"}})
    rows, lines_sd = {}, []
    for names in [(n,) for n in data.target_names] + [data.target_names]:
        p = prepare(of_targets(data, names), robot, spec)
        d = diagnose(p.model, p.train.joints)
        R = np.asarray(d["correlation"], dtype=float)
        index = {name: i for i, name in enumerate(d["names"])}
        rows["+".join(names)] = (p.identifiability.condition_number, index, R)
        sd = unit_noise_sd(p.model, p.train.joints)
        lines_sd.append(f"  {'+'.join(names)}: r(a5, theta5) {R[index['a5'], index['theta5']]:+.3f}, "
                        f"sd at 1 mm reading noise a5 {sd['a5']:.4f} mm, theta5 {np.degrees(sd['theta5']):.5f} deg")
    lines = [f"\nidentifiability (seed {seed}, drop_near_degenerate off: the same candidates; unit columns, "
             "at the start):"]
    joint = prepare(of_targets(data, data.target_names), robot, spec)
    for c in target_comparison(joint.model, joint.train.joints):
        common = c["condition_number_common"]
        lines.append(f"  {c['alone']} alone: condition of the kinematic and tracker parameters (tool points "
                     f"projected out) {common['alone']:.1f} -> all together {common['joint']:.1f}")
    joint_cond, joint_index, joint_R = rows["+".join(data.target_names)]
    for name in data.target_names:
        cond, index, R = rows[name]
        lines.append(f"  {name} alone: condition {cond:.1f} -> all together {joint_cond:.1f}")
        for a, i in index.items():
            for b, j in index.items():
                if j <= i or abs(R[i, j]) < PAIR_LIMIT or a.startswith(("tool", "tracker")) \
                        or b.startswith(("tool", "tracker")):
                    continue
                rj = joint_R[joint_index[a], joint_index[b]]
                lines.append(f"    kinematic pair ({a}, {b}) r {R[i, j]:+.3f} alone -> {rj:+.3f} together")
    return lines + ["  the wrist pair in each fit:"] + lines_sd


def unit_noise_sd(model, joints) -> dict:
    """Least-squares standard deviation per identified parameter (its own unit: mm or rad) at 1 mm
    of white reading noise: the square root of diag((J^T J)^-1) (least_squares.covariance at s^2 = 1)."""
    G = scaled_regressor(model, joints)
    sd = np.sqrt(np.diag(covariance(G, np.ones(1), 1))) * model.params.scale[model.mask]
    return dict(zip(model.names, sd))


def report(method: str, results: list[dict], names: tuple) -> list[str]:
    ratio = results[0]["n_test"] / results[0]["n_train"]
    lines = [f"\n## {method}: test RMSE on each reflector's test rows (mm), {len(results)} seeds",
             f"{'reflector':<10}{'single':>9}{'joint':>9}{'joint-single':>14}{'95% interval (NB)':>22}"
             f"{'wins':>6}{'p':>10}"]
    for name in names:
        single = [r["single"][name] for r in results]
        joint = [r["joint"][name] for r in results]
        d = stats.paired_difference(joint, single, test_train_ratio=ratio)
        interval = f"[{d['low']:+.4f}, {d['high']:+.4f}]"
        lines.append(f"{name:<10}{np.mean(single):>9.4f}{np.mean(joint):>9.4f}{d['mean']:>+14.4f}"
                     f"{interval:>22}{d['wins']:>4}/{d['n']:<2}"
                     f" {d['p_value']:>8.3g}")
    lines.append("training rows (what the one-reflector fit minimises; the joint fit minimises the sum over "
                 "the reflectors), joint - single, mean over seeds: "
                 + ", ".join(f"{name} {np.mean([r['joint_train'][name] - r['single_train'][name] for r in results]):+.4f}"
                             for name in names))
    lines.append("\ncondition number (unit columns) at the start / at the estimate, mean over seeds:")
    for key in ("joint",) + tuple(names):
        start = np.mean([r["condition"][key][0] for r in results])
        estimate = np.mean([r["condition"][key][1] for r in results])
        lines.append(f"  {key:<8}{start:>10.1f}{estimate:>10.1f}")
    lines.append(f"\npairs with |r| >= {PAIR_LIMIT} in a one-reflector fit (seed {results[0]['seed']}) and "
                 "their r in the joint fit, independent reading noise / pose-clustered (None: not both "
                 "identified there):")
    for name in names:
        for a, b, r, rj, rc in results[0]["pairs"][name]:
            joint_text = "None" if rj is None else f"{rj:+.3f} / {rc:+.3f}"
            lines.append(f"  {name}: ({a}, {b}) {r:+.3f} -> joint {joint_text}")
        if not results[0]["pairs"][name]:
            lines.append(f"  {name}: none")
    for label, k in (("independent reading noise", 3), ("pose-clustered", 4)):
        found = [(abs(p[k]), p[0], p[1]) for r in results for name in names for p in r["pairs"][name]
                 if p[k] is not None]
        kinematic = [f for f in found if not any(n.startswith(("tool", "tracker")) for n in f[1:])]
        lines.append(f"largest joint |r| of those pairs over all seeds ({label}): "
                     f"{round(max(found)[0], 3) if found else None} (all), "
                     f"{round(max(kinematic)[0], 3) if kinematic else None} (kinematic pairs)")
    lines.append("joint fit's wrist pairs, pose-clustered r over the seeds: " + ", ".join(
        f"({key}) {min(r['wrist_clustered'][key] for r in results):+.3f} .. "
        f"{max(r['wrist_clustered'][key] for r in results):+.3f}" for key in results[0]["wrist_clustered"]
        if all(r["wrist_clustered"][key] is not None for r in results)))
    fitted = np.mean([r["tool_distances"] for r in results], axis=0)
    i, j = np.triu_indices(len(names), 1)
    lines.append("mutual distances of the joint fit's tool points (mm), mean over seeds: " + ", ".join(
        f"{names[a]}-{names[b]} {v:.4f}" for a, b, v in zip(i, j, fitted)))
    o = [r["orientation"] for r in results]
    lines.append("flange orientation error (deg, Kabsch of the reflector triad), mean over seeds: "
                 f"before {np.mean([x['before']['test']['rmse'] for x in o]):.4f} RMSE / "
                 f"{np.mean([x['before']['test']['max'] for x in o]):.4f} max, after "
                 f"{np.mean([x['after']['test']['rmse'] for x in o]):.4f} RMSE / "
                 f"{np.mean([x['after']['test']['max'] for x in o]):.4f} max (test rows)")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=seeds_arg, default=seeds_arg("10-19"))
    parser.add_argument("--methods", default="lm,phys")
    parser.add_argument("--identify", default="auto", help="drop_near_degenerate: auto, off or a noise (mm)")
    parser.add_argument("--data", default=str(DATA))
    parser.add_argument("--transfer", action="store_true", help="another tool point instead (see above)")
    parser.add_argument("--poses", type=int, default=10, help="--transfer: poses that fix the new offset")
    parser.add_argument("--resamples", type=int, default=200, help="bootstrap resamples of the wrist pairs")
    parser.add_argument("--single-options", type=json.loads, default=None,
                        help="JSON options of the one-reflector fits only, e.g. '{\"tool_tilt\": true}' (phys)")
    parser.add_argument("--joint-options", type=json.loads, default=None,
                        help="JSON options of the joint fits only")
    args = parser.parse_args(argv)
    data = read_lasertracker(args.data, smr="all")
    robot = load_robot("irb120")
    print(f"# {len(data)} poses, reflectors {', '.join(data.target_names)}; seeds {args.seeds}; "
          f"identify {args.identify}" + (f"; one-reflector fits with {args.single_options}" if args.single_options else "")
          + (f"; joint fits with {args.joint_options}" if args.joint_options else ""))
    if args.transfer:
        for method in args.methods.split(","):
            results = []
            for seed in args.seeds:
                results.append(transfer_seed(data, robot, method, seed, args.poses))
                print(f"  {method} seed {seed}: {results[-1]}", file=sys.stderr)
            print("\n".join(transfer_report(method, results, data.target_names, 197 / 785, args.poses)))
        return 0
    print("\n".join(mutual_distances(data)))
    print("\n".join(identifiability(data, robot, args.seeds[0])))
    print("\n".join(wrist_pairs(data, robot, args.seeds[0], args.resamples)))
    for method in args.methods.split(","):
        results = []
        for seed in args.seeds:
            results.append({**one_seed(data, robot, method, seed, args.identify, args.single_options,
                                         args.joint_options), "seed": seed})
            print(f"  {method} seed {seed}: " + ", ".join(
                f"{n} {results[-1]['single'][n]:.4f}->{results[-1]['joint'][n]:.4f}" for n in data.target_names),
                  file=sys.stderr)
        print("\n".join(report(method, results, data.target_names)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
