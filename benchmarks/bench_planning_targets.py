"""Plans for three targets against plans for one, and planned against random poses, paired over seeds.

``sim`` (simulated truth): per seed the robot of ``simulate("realistic-tracker", seed)`` (modified-DH
truth, compliance, harmonics, tracker noise) carrying three reflectors at the real IRB120 tool's
layout (``TOOLS``, rounded). Four arms of N poses each: a plan for the three targets and a plan for
SMR1 alone (``plan_poses``, geometric model, from tool guesses ``GUESS``), and N random feasible
poses measured with three targets or with SMR1 alone. Each arm is fitted with the same method and
tested on the same 200 random poses. ``--geometric-only`` drops the truth's non-geometric errors
(the geometry and the tracker noise are left: the premise of a plan for the geometric model).

``real``: the 982 measured poses of ../shared/data/irb120-lasertracker, split 80/20 by pose per
seed; the plan chooses N of the training pool's poses (``select_poses`` on their rows, no
refinement: only measured poses can be used), the random arm N of them at random; both fitted with
three targets and with SMR1 alone, tested on the 20 %.

Per arm: the planner's criteria at the start model (the mean predicted sd of the kinematic
parameters in units of noise and typical error, the condition number of the unit-column regressor,
|r| of (a5, theta5) and (d5, alpha5)) and after the fit SMR1's test RMSE (mm; comparable between
one and three targets), the pooled test RMSE and the flange orientation error (deg) of three
targets. Paired differences plan - random and three - one with 95 % intervals (real: the
Nadeau-Bengio correction for the shared pool, n_test / n_pool).

    python benchmarks/bench_planning_targets.py [--data sim|real] [--n 20] [--seeds 0-9] [--method lm|phys]
                                                [--criterion D|A] [--geometric-only]
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from calib_core.analysis import stats
from calib_core.analysis.observability import correlation, indices
from calib_core.calibrate import run_calibration
from calib_core.io.dataset import Dataset
from calib_core.io.lasertracker import read_lasertracker
from calib_core.io.split import split_indices
from calib_core.models.measurement import build_model
from calib_core.models.robots import load_robot
from calib_core.planning.design import select_poses
from calib_core.planning.optimal_poses import PlanningRows, PlanSetup, plan_poses, planning_model, random_poses
from calib_core.planning.poses import sample_poses
from calib_core.planning.readings import nominal_readings
from calib_core.runspec import Identify, RunSpec, Setup
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "irb120-lasertracker"
NAMES = ("SMR1", "SMR2", "SMR3")
TOOLS = np.array([[0.0, -4.0, 123.0], [75.0, 88.0, 216.0], [151.0, -4.0, 125.0]])   # mm, flange frame
GUESS = TOOLS + np.array([[1.0, -2.0, 2.0], [-2.0, 1.0, -1.5], [2.0, 1.5, 1.0]])     # the user's guesses
HARD_PAIRS = (("a5", "theta5"), ("d5", "alpha5"))


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def _setups(floor: float, model: str, guess=GUESS) -> dict:
    three = PlanSetup("position", Setup(tools=tuple(zip(NAMES, map(tuple, guess)))), floor=floor, model=model)
    one = PlanSetup("position", Setup(tool=tuple(guess[0])), floor=floor, model=model)
    return {"three": three, "one": one}


def criteria(robot, setup: PlanSetup, q: np.ndarray, existing: Dataset | None = None) -> dict:
    """The planner's view of poses q (N, nj) rad: kinematic sd, condition number, hard pairs' |r|."""
    model = planning_model(robot, setup, q, existing)
    G = PlanningRows.for_setup(model, setup)(q)
    G = G.reshape(-1, G.shape[2])[:, :model.n]
    sd = np.sqrt(np.diag(np.linalg.inv(G.T @ G)))
    kin = [i for i, g in enumerate(np.array(model.params.groups)[model.mask]) if g == "kinematic"]
    R = correlation(G)
    pair = {f"r_{a}_{b}": abs(R[model.names.index(a), model.names.index(b)])
            if a in model.names and b in model.names else np.nan for a, b in HARD_PAIRS}
    return {"kin_sd": float(np.mean(sd[kin])), "cond": indices(G)["condition_number_unit_columns"], **pair}


def fit(data: Dataset, robot, setup: Setup, method: str, seed: int) -> dict:
    """Test figures of a run on ``data`` (its split): SMR1's and the pooled RMSE (mm), orientation (deg)."""
    spec = replace(RunSpec(setup=setup), identify=Identify("auto")).with_method(method)
    spec = replace(spec, split=replace(spec.split, seed=seed))
    run = run_calibration(data, robot, spec)
    per_target = run.target_metrics()
    orientation = run.orientation_metrics()
    return {"smr1": (per_target["SMR1"] if per_target else run.metrics)["after"]["test"]["rmse"],
            "pooled": run.metrics["after"]["test"]["rmse"],
            "orientation": orientation["after"]["test"]["rmse"] if orientation else np.nan}


def _with_split(q_train, y_train, q_test, y_test, targets) -> Dataset:
    split = np.array(["train"] * len(q_train) + ["test"] * len(q_test))
    return Dataset(np.vstack([q_train, q_test]), np.vstack([y_train, y_test]), "position", split, targets)


def sim_seed(seed: int, n: int, method: str, model: str, criterion: str = "D", geometric_only: bool = False) -> dict:
    spec = PRESETS["realistic-tracker"]
    _, truth = simulate("realistic-tracker", seed=seed)
    tm = truth.model
    q0 = sample_poses(truth.robot, 50, np.random.default_rng(seed), TOOLS, spec.min_height)
    three = build_model(tm.robot, "position", q0, nominal_readings(tm.robot, "position", q0, TOOLS),
                        tool=dict(zip(NAMES, TOOLS)), targets=NAMES)
    values = np.concatenate([tm.values[:tm.n_kin], TOOLS.ravel(), tm.values[-6:]])
    truth3 = replace(truth, model=replace(three, values=values, base2tracker=tm.base2tracker),
                     nongeometric=None if geometric_only else truth.nongeometric)
    setups = _setups(spec.min_height, model)
    test_rng = np.random.default_rng(10_000 + seed)
    q_test = sample_poses(truth.robot, 200, test_rng, TOOLS, spec.min_height)
    y_test = truth3.measure(q_test, test_rng)
    poses = {"plan": {k: plan_poses(truth.robot, s, n, seed=seed, criterion=criterion).joints
                      for k, s in setups.items()}}
    rand = random_poses(truth.robot, setups["three"], n, seed=seed)
    poses["random"] = {"three": rand, "one": rand}
    out = {"seed": seed}
    for arm, by_targets in poses.items():
        for targets, q in by_targets.items():
            y = truth3.measure(q, np.random.default_rng(20_000 + seed))
            cols = slice(None) if targets == "three" else slice(0, 3)
            data = _with_split(q, y[:, cols], q_test, y_test[:, cols], NAMES if targets == "three" else None)
            setup = setups[targets].setup
            out[f"{arm}_{targets}"] = {**criteria(truth.robot, setups[targets], q),
                                       **fit(data, truth.robot, setup, method, seed)}
    return out


def real_seed(seed: int, n: int, method: str, model: str, data: Dataset, criterion: str = "D") -> dict:
    train, test = split_indices(len(data), test_fraction=0.2, seed=seed)
    pool = data.subset(train)
    from_data = {"three": PlanSetup("position", Setup(), model=model),
                 "one": PlanSetup("position", Setup(tool=tuple(GUESS[0])), model=model)}
    pools = {"three": pool, "one": pool.target("SMR1")}
    rng = np.random.default_rng(30_000 + seed)
    rand = rng.choice(len(pool), size=n, replace=False)
    out = {"seed": seed, "ratio": len(test) / len(train)}
    robot = load_robot("irb120")
    for targets, setup in from_data.items():
        start = planning_model(robot, setup, pool.joints, pools[targets])
        rows = PlanningRows.for_setup(start, setup)
        chosen, _ = select_poses(rows(pool.joints), n, prior=rows.prior(), criterion=criterion,
                                 rng=np.random.default_rng(seed))
        for arm, pick in (("plan", chosen), ("random", rand)):
            full = data.subset(np.concatenate([train[pick], test]))
            full = replace(full, split=np.array(["train"] * n + ["test"] * len(test)))
            chosen_data = full if targets == "three" else full.target("SMR1")
            out[f"{arm}_{targets}"] = {**criteria(robot, setup, pool.joints[pick], pools[targets].subset(pick)),
                                       **fit(chosen_data, robot, setup.setup, method, seed)}
    return out


def _paired(rows, a: str, b: str, key: str, ratio) -> str:
    d = stats.paired_difference([r[a][key] for r in rows], [r[b][key] for r in rows], test_train_ratio=ratio)
    if d["low"] is None:
        return f"{d['mean']:+.4f} (one seed)"
    return (f"{d['mean']:+.4f} [{d['low']:+.4f}, {d['high']:+.4f}], {a} lower on {d['wins']} of {d['n']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="three-target vs one-target plans, planned vs random poses")
    ap.add_argument("--data", choices=["sim", "real"], default="sim")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--method", default="lm", choices=["lm", "phys"],
                    help="fit of every arm; the plans are for its model (phys: physical)")
    ap.add_argument("--criterion", choices=["D", "A"], default="D")
    ap.add_argument("--geometric-only", action="store_true",
                    help="sim: the truth without its non-geometric errors (geometry and tracker noise only)")
    args = ap.parse_args(argv)
    model = "physical" if args.method == "phys" else "geometric"
    if args.data == "real":
        data = read_lasertracker(REAL, smr="all")
        rows = [real_seed(s, args.n, args.method, model, data, args.criterion) for s in _seeds(args.seeds)]
    else:
        rows = [sim_seed(s, args.n, args.method, model, args.criterion, args.geometric_only)
                for s in _seeds(args.seeds)]
    ratio = rows[0].get("ratio")
    arms = ("plan_three", "random_three", "plan_one", "random_one")
    keys = ("kin_sd", "cond", "r_a5_theta5", "r_d5_alpha5", "smr1", "pooled", "orientation")
    print(f"data {args.data}{' (geometric truth)' if args.geometric_only else ''}, N = {args.n} poses per arm, "
          f"fit {args.method}, plans for the {model} model, criterion {args.criterion}, seeds {args.seeds}")
    print(f"{'arm':<14}" + "".join(f"{k:>13}" for k in keys) + "   (means over seeds)")
    for arm in arms:
        means = [np.mean([r[arm][k] for r in rows]) for k in keys]
        print(f"{arm:<14}" + "".join(f"{m:>13.4g}" if np.isfinite(m) else f"{'-':>13}" for m in means))
    for key in ("kin_sd", "smr1"):
        print(f"{key}: plan - random, three targets: {_paired(rows, 'plan_three', 'random_three', key, ratio)}")
        print(f"{key}: plan - random, one target:    {_paired(rows, 'plan_one', 'random_one', key, ratio)}")
        print(f"{key}: three - one, planned:         {_paired(rows, 'plan_three', 'plan_one', key, ratio)}")
    for key in ("pooled", "orientation"):
        print(f"{key}: plan - random, three targets: {_paired(rows, 'plan_three', 'random_three', key, ratio)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
