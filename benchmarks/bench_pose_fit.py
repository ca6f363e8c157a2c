"""6-DoF and multi-target fits on simulated truth over seeds (issue 23).

    python benchmarks/bench_pose_fit.py [--seeds 10] [--first-seed 100]

Per seed (independent simulated sessions, 300 poses, 240 for training; the tests use seeds 0-3):

* ``pose-tracker`` with geometry and noise only (``identifiable_only``): lm on the pose data
  (orientation weight 'auto') and on its positions alone. The z-scores (estimate - truth) / sd
  of the orientation-related parameters (:func:`~calib_core.simulate.pose_baseline.orientation_related`);
  the test poses' RMS orientation error (deg) of the pose fit and of the position-only fit with
  its tool frame fitted afterwards on the training orientations, kinematics fixed
  (:mod:`calib_core.simulate.pose_baseline`); the 'auto' weight against position sd /
  orientation sd (0.03 / 0.008 = 3.75 mm/deg) and the test RMS position and orientation errors
  with fixed weights 1/100 and 100 times that ratio.
* ``pose-tracker`` as the preset is (with compliance, harmonics, backlash): the same orientation
  comparison.
* ``multi-target`` with geometry and noise only: SMR1 alone against SMR1-3 jointly: the |r| of
  a5-theta5 and d5-alpha5, the z-scores of a5, d5, theta5, alpha5 in the joint fit, and the
  median sd ratio (one / joint) of the kinematic parameters both fit.

Summaries: paired differences over the seeds (plain paired t, independent sessions) with 95 %
intervals; z-score summaries (share within 2, largest |z|, mean z^2).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calib_core.analysis.stats import paired_difference  # noqa: E402
from calib_core.calibrate import run_calibration  # noqa: E402
from calib_core.runspec import RunSpec, Setup, Split  # noqa: E402
from calib_core.simulate.pose_baseline import (orientation_related, position_only_orientation_errors,  # noqa: E402
                                               position_part)
from calib_core.simulate.session import simulate  # noqa: E402
from calib_core.simulate.truth import run_z_scores  # noqa: E402

NOISE_RATIO = 0.03 / 0.008       # the pose-tracker preset's position sd / orientation sd, mm per deg
PAIRS = (("a5", "theta5"), ("d5", "alpha5"))


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values))))


def with_weight(spec: RunSpec, weight) -> RunSpec:
    return replace(spec, setup=replace(spec.setup, orientation_weight=weight))


def test_figures(run) -> tuple[float, float]:
    """Test RMS position error (mm) and orientation error (deg) of a pose run."""
    return run.metrics["after"]["test"]["rmse"], rms(run.orientation_errors["after"]["test"])


def orientation_pair(data, truth) -> tuple:
    """The pose run, the position-only run and their test RMS orientation errors (deg)."""
    pose = run_calibration(data, truth.robot, truth.run_spec)
    position = run_calibration(position_part(data), truth.robot, truth.run_spec)
    return pose, position, rms(pose.orientation_errors["after"]["test"]), \
        rms(position_only_orientation_errors(position, data))


def correlation(run, a: str, b: str) -> float:
    d = run.to_dict()["diagnostics"]
    return abs(d["correlation"][d["names"].index(a)][d["names"].index(b)])


def z_summary(z) -> str:
    z = np.abs(np.asarray(z))
    return f"{len(z)} z-scores: {100 * np.mean(z <= 2):.1f} % within 2 sd, largest |z| {z.max():.2f}, " \
           f"mean z^2 {np.mean(z ** 2):.2f}"


def interval(d: dict, unit: str, digits: int = 4) -> str:
    return f"mean {d['mean']:+.{digits}f} {unit}, 95 % [{d['low']:+.{digits}f}, {d['high']:+.{digits}f}], " \
           f"p {d['p_value']:.2g}, {d['wins']}/{d['n']} seeds lower"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=100)
    args = parser.parse_args()
    rows = {key: [] for key in ("pose", "position", "pose_ng", "position_ng", "weight", "auto", "low", "high")}
    z_pose, z_multi, sd_ratio, r_one, r_joint = [], [], [], [], []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        data, truth = simulate("pose-tracker", seed=seed, nongeometric=False, identifiable_only=True)
        pose, position, e_pose, e_position = orientation_pair(data, truth)
        scores = run_z_scores(pose, truth)
        z_pose += [scores[n] for n in orientation_related(pose, position)]
        rows["pose"].append(e_pose)
        rows["position"].append(e_position)
        rows["weight"].append(pose.prepared.train.orientation_weight)
        rows["auto"].append(test_figures(pose))
        for key, weight in (("low", NOISE_RATIO / 100), ("high", NOISE_RATIO * 100)):
            rows[key].append(test_figures(run_calibration(data, truth.robot, with_weight(truth.run_spec, weight))))
        data_ng, truth_ng = simulate("pose-tracker", seed=seed)
        _, _, e_pose_ng, e_position_ng = orientation_pair(data_ng, truth_ng)
        rows["pose_ng"].append(e_pose_ng)
        rows["position_ng"].append(e_position_ng)
        data_m, truth_m = simulate("multi-target", seed=seed, nongeometric=False, identifiable_only=True)
        joint = run_calibration(data_m, truth_m.robot, truth_m.run_spec)
        one = run_calibration(data_m.target("SMR1"), truth_m.robot,
                              RunSpec(Setup(tool=(0.0, -4.0, 120.0)), Split(seed=seed)))
        scores = run_z_scores(joint, truth_m)
        z_multi += [scores[n] for pair in PAIRS for n in pair]
        r_one.append([correlation(one, *pair) for pair in PAIRS])
        r_joint.append([correlation(joint, *pair) for pair in PAIRS])
        sd_joint = {p["name"]: p["std"] for p in joint.parameters()}
        sd_ratio.append(np.median([p["std"] / sd_joint[p["name"]] for p in one.parameters()
                                   if p["name"] in truth_m.robot.parameter_names and p["name"] in sd_joint]))
        print(f"seed {seed}: orientation test RMS pose {e_pose:.4f} / position-only {e_position:.4f} deg "
              f"(with non-geometric {e_pose_ng:.4f} / {e_position_ng:.4f}); auto weight "
              f"{rows['weight'][-1]:.2f} mm/deg; multi-target |r| a5-theta5 {r_one[-1][0]:.4f} -> "
              f"{r_joint[-1][0]:.3f}, d5-alpha5 {r_one[-1][1]:.4f} -> {r_joint[-1][1]:.3f}", flush=True)
    print("\npose-tracker, geometry and noise only:")
    print("  orientation-related parameters (pose fit):", z_summary(z_pose))
    print("  test orientation RMS, pose fit - position-only:",
          interval(paired_difference(rows["pose"], rows["position"]), "deg"))
    print(f"    (pose fit {np.mean(rows['pose']):.4f} deg, position-only {np.mean(rows['position']):.4f} deg)")
    weights = np.array(rows["weight"])
    print(f"  auto weight {weights.mean():.2f} mm/deg (range {weights.min():.2f}-{weights.max():.2f}; "
          f"noise ratio {NOISE_RATIO:.2f}), auto / ratio {np.mean(weights / NOISE_RATIO):.3f}")
    auto = np.array(rows["auto"])
    for key, label in (("low", f"{NOISE_RATIO / 100:.4f}"), ("high", f"{NOISE_RATIO * 100:.0f}")):
        other = np.array(rows[key])
        print(f"  auto - fixed weight {label} mm/deg: position test RMS",
              interval(paired_difference(auto[:, 0], other[:, 0]), "mm"),
              "; orientation test RMS", interval(paired_difference(auto[:, 1], other[:, 1]), "deg"))
    print("pose-tracker with the preset's non-geometric errors:")
    print("  test orientation RMS, pose fit - position-only:",
          interval(paired_difference(rows["pose_ng"], rows["position_ng"]), "deg"))
    print(f"    (pose fit {np.mean(rows['pose_ng']):.4f} deg, position-only {np.mean(rows['position_ng']):.4f} deg)")
    r_one, r_joint = np.array(r_one), np.array(r_joint)
    print("multi-target, geometry and noise only, SMR1 alone -> SMR1-3 jointly:")
    for k, (a, b) in enumerate(PAIRS):
        print(f"  |r| {a}-{b}: {r_one[:, k].mean():.4f} -> {r_joint[:, k].mean():.3f} "
              f"(joint range {r_joint[:, k].min():.3f}-{r_joint[:, k].max():.3f})")
    print("  a5, d5, theta5, alpha5 (joint fit):", z_summary(z_multi))
    print(f"  median sd ratio one / joint of the shared kinematic parameters: mean {np.mean(sd_ratio):.1f} "
          f"(range {np.min(sd_ratio):.1f}-{np.max(sd_ratio):.1f})")


if __name__ == "__main__":
    main()
