"""Synthetic measurement sessions with a known ground truth.

The simulated robot sits at ``q + dq(q)`` when commanded to ``q`` and has
kinematic parameters off the data sheet; a sensor reads the true tool point
with Gaussian noise. Error sources (all sizes are 1-sigma or amplitudes):

==========================  =====================================================
kinematic (geometric)       lengths ~ N(0, 1 mm), angles ~ N(0, 0.15 deg), then all
                            scaled together so that the nominal model with its
                            setup fitted has RMSE ``before_rmse`` (2.05 mm geometric,
                            about 2.1 mm with everything else)
joint compliance (2, 3)     dq = -k * gravity torque of the arm about joints 2 and 3
                            (upper arm 135 mm, forearm+wrist+tool at 200 mm from
                            joint 3); at the largest lever: 0.135 deg (joint 2),
                            0.090 deg (joint 3)
gear harmonics (1..6)       dq_j = sum_h a_j sin(h q_j + phi_jh), h = 2, 3 per
                            output turn; a = 0.045 deg (joints 1-3), 0.090 deg
                            (joints 4-6), phases uniform
backlash (1..3)             +-0.009 deg (0.018 deg play) by the sign of the last
                            motion of the joint
                            (poses visited in file order): not a function of q
sensor noise                N(0, 0.02 mm) per reading (cable) or per axis (tracker)
==========================  =====================================================

On the ``paper`` preset the true geometric parameters leave about 0.65 mm
(test RMSE, seeds 0-4) and an LM fit about 0.47 mm: the fit absorbs part of
the non-geometric error, as a real calibration does (the paper's LM: 0.55).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .algorithms.lm import LevenbergMarquardt
from .calibrate import RunOptions
from .data import Dataset
from .identifiability import analyse
from .kinematics import Chain, forward
from .measurement import CalibrationModel, build_model, tracker_rotation
from .robots import RobotModel, load_robot

DEG = np.pi / 180.0


@dataclass(frozen=True)
class NonGeometric:
    """Sizes of the non-geometric error sources (deg)."""

    compliance2: float = 0.135
    compliance3: float = 0.090
    harmonic_base: float = 0.045
    harmonic_wrist: float = 0.090
    backlash: float = 0.018

    def scaled(self, factor: float) -> "NonGeometric":
        return NonGeometric(*(factor * v for v in vars(self).values()))


@dataclass(frozen=True)
class Preset:
    """A simulation recipe; lengths mm, angles deg."""

    robot: str
    measurement: str
    n_poses: int
    test_fraction: float
    tool: tuple                      # true tool point, flange frame
    tool_guess: tuple                # what the user gives
    anchor: tuple = (245.0, -456.0, 6.65)
    anchor_guess_error: tuple = (2.0, -1.5, 1.0)
    cable_offset: float = 12.5
    cable_range: tuple = (150.0, 1000.0)
    tracker_rotation_deg: tuple = (0.4, -0.3, 30.0)     # base2tracker, Rz Ry Rx angles
    tracker_translation: tuple = (2500.0, 150.0, -450.0)
    before_rmse: float = 2.05
    noise_sd: float = 0.02
    nongeometric: NonGeometric = field(default_factory=NonGeometric)
    min_height: float = 80.0        # tool point above the base plane, mm


PRESETS = {
    "paper": Preset(robot="irb120", measurement="cable", n_poses=120, test_fraction=0.2,
                    tool=(6.0, -4.0, 103.0), tool_guess=(5.0, -5.0, 100.0)),
    "laser-tracker": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                            tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0)),
}


@dataclass
class SimulationTruth:
    """The ground truth behind a simulated session.

    Attributes
    ----------
    values : ndarray, shape (n_full,)
        True parameters in the layout of ``model`` (mm, rad); for position data
        the tracker entries are relative to ``model.base2tracker``.
    model : CalibrationModel
        The true geometric measurement model (``model.predict(None, q)``).
    run_options : RunOptions
        The guesses a user would give (anchor/tool off by a few mm) and the split.
    """

    preset: str
    seed: int
    robot: RobotModel
    model: CalibrationModel
    run_options: RunOptions
    nongeometric: NonGeometric | None
    noise_sd: float
    joint_errors: np.ndarray = field(repr=False, default=None)   # (N, nj) rad

    @property
    def values(self) -> np.ndarray:
        return self.model.values

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """True geometric measurement (no non-geometric error, no noise), (N, dim) mm."""
        return self.model.predict(None, joints)

    def to_dict(self) -> dict:
        p = self.model.params
        params = [{"name": n, "unit": "deg" if u == "rad" else u,
                   "nominal": float(np.degrees(v0) if u == "rad" else v0),
                   "true": float(np.degrees(v) if u == "rad" else v)}
                  for n, u, v0, v in zip(p.names, p.units, p.nominal, self.values)]
        out = {"preset": self.preset, "seed": self.seed, "robot": self.robot.key,
               "measurement": self.model.measurement, "noise_sd_mm": self.noise_sd,
               "nongeometric_deg": None if self.nongeometric is None else vars(self.nongeometric),
               "parameters": params,
               "run_options": {k: v for k, v in vars(self.run_options).items()}}
        if self.model.measurement == "position":
            out["base2tracker_rotation"] = self.model.base2tracker.tolist()
        return out


def _sample_poses(robot: RobotModel, preset: Preset, rng: np.random.Generator) -> np.ndarray:
    """Uniform poses in 90% of the joint range (joint 6 within +-180 deg) that keep the
    tool above ``min_height`` and, for cable data, the cable within its range."""
    lo, hi = robot.joint_limits.T * 0.9
    lo[-1], hi[-1] = max(lo[-1], -np.pi), min(hi[-1], np.pi)
    chain = Chain.from_robot(robot)
    poses = np.empty((0, robot.n_joints))
    while len(poses) < preset.n_poses:
        q = rng.uniform(lo, hi, size=(4 * preset.n_poses, robot.n_joints))
        p = forward(chain, robot.parameter_vector, q, np.asarray(preset.tool))
        ok = p[:, 2] > preset.min_height
        if preset.measurement == "cable":
            L = np.linalg.norm(p - np.asarray(preset.anchor), axis=1)
            ok &= (L > preset.cable_range[0]) & (L < preset.cable_range[1])
        poses = np.vstack([poses, q[ok]])
    return poses[:preset.n_poses]


def joint_errors(q: np.ndarray, sizes: NonGeometric, rng: np.random.Generator) -> np.ndarray:
    """Non-geometric joint deviations dq (N, 6) rad for commanded joints q (N, 6) rad (IRB120 layout)."""
    dq = np.zeros_like(q)
    q2, q3 = q[:, 1], q[:, 2]
    # gravity levers (mm) about joints 2 and 3; q2 = 0 is the upper arm upright, q3 = 0 the forearm level
    forearm = 200.0 * np.cos(q2 + q3)
    lever2 = 1.0 * 135.0 * np.sin(q2) + 1.6 * (270.0 * np.sin(q2) + forearm)
    lever3 = 1.6 * forearm
    dq[:, 1] = -sizes.compliance2 * DEG * lever2 / (1.0 * 135 + 1.6 * 470)
    dq[:, 2] = -sizes.compliance3 * DEG * lever3 / (1.6 * 200)
    amp = np.where(np.arange(q.shape[1]) < 3, sizes.harmonic_base, sizes.harmonic_wrist) * DEG
    for h in (2, 3):
        phase = rng.uniform(0, 2 * np.pi, size=q.shape[1])
        dq += amp * np.sin(h * q + phase)
    motion = np.sign(np.diff(q[:, :3], axis=0, prepend=q[:1, :3] - 1e-3))
    dq[:, :3] += 0.5 * sizes.backlash * DEG * motion
    return dq


def _true_model(robot, preset, q) -> CalibrationModel:
    """Nominal-layout model whose values are the true setup (kinematics still nominal)."""
    tool = np.asarray(preset.tool)
    if preset.measurement == "cable":
        model = build_model(robot, "cable", q, np.zeros((len(q), 1)), tool=tool, anchor=preset.anchor)
        values = model.values.copy()
        values[model.params.index("cable_offset")] = preset.cable_offset
        return model.with_values(values)
    # the tracker frame: the Kabsch start of build_model is exact on noise-free nominal points
    R = tracker_rotation(DEG * np.asarray(preset.tracker_rotation_deg)[::-1])
    p = forward(Chain.from_robot(robot), robot.parameter_vector, q, tool)
    return build_model(robot, "position", q, p @ R.T + np.asarray(preset.tracker_translation), tool=tool)


def _before_rmse(truth: CalibrationModel, q: np.ndarray, options: RunOptions) -> float:
    y = truth.predict(None, q)
    start = build_model(truth.robot, truth.measurement, q, y, tool=options.tool, anchor=options.anchor)
    data = Dataset(joints=q, measurements=y, measurement=truth.measurement)
    setup = start.mask & ~start.params.group_mask("kinematic")
    fitted = LevenbergMarquardt().fit(data, start.with_mask(setup))
    return float(np.sqrt(np.mean(np.sum(fitted.result_.residuals ** 2, axis=1))))


def simulate(preset: str | Preset = "paper", seed: int = 0, nongeometric: bool = True,
             identifiable_only: bool = False) -> tuple[Dataset, SimulationTruth]:
    """A simulated session and its truth.

    Parameters
    ----------
    preset : str or Preset
        ``paper`` (IRB120, cable, 120 poses) or ``laser-tracker`` (IRB120, 3-D, 300 poses).
    seed : int
        Everything (poses, errors, noise, split) follows from it.
    nongeometric : bool
        Include compliance, harmonics and backlash; without, only geometry and noise.
    identifiable_only : bool
        Put kinematic errors only on the parameters the run can identify, so that
        every identified parameter has a well-defined true value.
    """
    name = preset if isinstance(preset, str) else "custom"
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"preset: unknown {preset!r}; known: {', '.join(PRESETS)}")
        preset = PRESETS[preset]
    rng = np.random.default_rng(seed)
    robot = load_robot(preset.robot)
    q = _sample_poses(robot, preset, rng)
    anchor_guess = tuple(np.add(preset.anchor, preset.anchor_guess_error)) \
        if preset.measurement == "cable" else None
    options = RunOptions(anchor=anchor_guess, tool=tuple(preset.tool_guess),
                         test_fraction=preset.test_fraction, seed=seed)
    truth = _true_model(robot, preset, q)
    kin = np.arange(truth.n_kin)
    direction = np.where(np.array(truth.params.units[:truth.n_kin]) == "mm",
                         rng.normal(0, 1.0, truth.n_kin), rng.normal(0, 0.15 * DEG, truth.n_kin))
    if identifiable_only:
        report = analyse(truth, q)
        direction[~report.mask[kin]] = 0.0
    values = truth.values.copy()
    scale = 1.0
    for _ in range(3):
        values[kin] = truth.params.nominal[kin] + scale * direction
        scale *= preset.before_rmse / _before_rmse(truth.with_values(values), q, options)
    values[kin] = truth.params.nominal[kin] + scale * direction
    truth = truth.with_values(values)
    sizes = preset.nongeometric if nongeometric else None
    dq = joint_errors(q, sizes, rng) if nongeometric else np.zeros_like(q)
    y = truth.predict(None, q + dq)
    y = y + rng.normal(0.0, preset.noise_sd, size=y.shape)
    split = np.full(len(q), "train", dtype=object)
    split[rng.permutation(len(q))[:round(preset.test_fraction * len(q))]] = "test"
    dataset = Dataset(joints=q, measurements=y, measurement=preset.measurement, split=split.astype(str))
    return dataset, SimulationTruth(name, seed, robot, truth, options, sizes, preset.noise_sd, dq)


def write_simulation(dataset: Dataset, truth: SimulationTruth, out_dir: str | Path) -> tuple[Path, Path]:
    """``<preset>-seed<N>.csv`` and ``.truth.json`` beside it; returns both paths."""
    from .data import write_csv
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{truth.preset}-seed{truth.seed}"
    csv_path, truth_path = out / f"{stem}.csv", out / f"{stem}.truth.json"
    write_csv(dataset, csv_path)
    truth_path.write_text(json.dumps(truth.to_dict(), indent=2))
    return csv_path, truth_path
