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

On the ``paper`` preset an LM fit absorbs part of the non-geometric error, as a real
calibration does (the figures: ``armcal benchmark --preset paper`` and the README).

The ``realistic`` preset (cable) and its 3-D twin ``realistic-tracker`` are sized to the
real IRB120 of ../shared/data/irb120-lasertracker instead
(``python benchmarks/fit_realistic_preset.py`` fits and checks the sizes):

==========================  =====================================================
truth                       modified DH (``irb120_mdh``) with a Hayati beta on the
                            parallel joints 2-3, sd 0.05 deg; the run fits the
                            standard-DH ``irb120``, so the model family differs
kinematic (geometric)       scaled so that the nominal model with the tracker frame
                            and tool fitted leaves 0.70 mm (3-D RMSE, geometry
                            alone) on the preset's poses; the errors before and
                            after LM against the real data's: the README and
                            ``benchmarks/fit_realistic_preset.py``
joint compliance (2, 3)     0.139 deg and 0.075 deg at the largest lever: the
                            least-squares fit of the compliance basis to the real
                            data's residual after LM (jointly with the geometry)
gear harmonics (1..5)       0.03 deg (joints 1-3), 0.015 deg (wrist), h = 2, 3: the
                            amplitudes of the same fit (0.006-0.052 deg)
backlash / repeatability    0.07 deg play, joints 1-3 (what the compliance and
                            harmonics basis leaves of the real residual after LM)
drawstring sensor           typical data-sheet figures of an incremental draw-wire
                            encoder with 1000 mm range: repeatability sd 0.05 mm,
                            resolution 0.02 mm (readings rounded), linearity
                            +-0.1 mm (0.01 % of the range) as a smooth random bow,
                            exit eyelet radius 1 mm (the exit point drifts with the
                            cable's direction: ``+ r (1 - cos(angle to the exit axis))``)
tracker (realistic-tracker) noise sd 0.01 mm per axis
==========================  =====================================================
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .algorithms.lm import LevenbergMarquardt
from .data import Dataset
from .identifiability import analyse
from .kinematics import Chain, forward
from .measurement import CalibrationModel, build_model, kabsch, tracker_rotation
from .robots import RobotModel, load_robot
from .runspec import RunSpec, Setup, Split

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
class CableSensor:
    """Errors of a draw-wire encoder (mm); see the module docstring for the sizes."""

    noise_sd: float = 0.05
    resolution: float = 0.02
    linearity: float = 0.1
    exit_radius: float = 1.0
    range: tuple = (150.0, 1150.0)

    def read(self, true_length: np.ndarray, direction: np.ndarray, exit_axis: np.ndarray,
             phase: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Readings (N,) for true lengths (N,), unit cable directions (N, 3), exit axis (3,)."""
        x = (true_length - self.range[0]) / (self.range[1] - self.range[0])
        bow = np.sin(np.pi * x + phase[0]) + 0.5 * np.sin(2 * np.pi * x + phase[1])
        bow = self.linearity * bow / 1.5
        drift = self.exit_radius * (1.0 - direction @ exit_axis)
        raw = true_length + bow + drift + rng.normal(0.0, self.noise_sd, size=true_length.shape)
        return np.round(raw / self.resolution) * self.resolution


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
    truth_robot: str | None = None  # model family of the truth (default: the fitted robot)
    beta_sd_deg: float = 0.0        # true beta errors (joints that have one)
    cable_sensor: CableSensor | None = None    # None: Gaussian noise_sd only
    before_in_3d: bool = False      # scale the geometry by its 3-D before-RMSE (any sensor)
    harmonic_joints: int = 6        # joints 1..k carry gear harmonics


REALISTIC_ERRORS = NonGeometric(compliance2=0.139, compliance3=0.075, harmonic_base=0.03,
                                harmonic_wrist=0.015, backlash=0.07)


PRESETS = {
    "paper": Preset(robot="irb120", measurement="cable", n_poses=120, test_fraction=0.2,
                    tool=(6.0, -4.0, 103.0), tool_guess=(5.0, -5.0, 100.0)),
    "laser-tracker": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                            tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0)),
    "realistic": Preset(robot="irb120", measurement="cable", n_poses=120, test_fraction=0.2,
                        tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0),
                        anchor=(350.0, -450.0, 50.0), cable_offset=0.0, cable_range=(150.0, 1150.0),
                        before_rmse=0.70, before_in_3d=True, noise_sd=0.05,
                        nongeometric=REALISTIC_ERRORS, truth_robot="irb120_mdh", beta_sd_deg=0.05,
                        cable_sensor=CableSensor(), harmonic_joints=5),
    "realistic-tracker": Preset(robot="irb120", measurement="position", n_poses=300, test_fraction=0.2,
                                tool=(0.6, -0.4, 118.3), tool_guess=(0.0, 0.0, 118.0),
                                before_rmse=0.70, before_in_3d=True, noise_sd=0.01,
                                nongeometric=REALISTIC_ERRORS, truth_robot="irb120_mdh",
                                beta_sd_deg=0.05, harmonic_joints=5),
}


@dataclass
class SimulationTruth:
    """The ground truth behind a simulated session.

    Attributes
    ----------
    robot : RobotModel
        The model the run fits (for ``realistic`` the standard-DH ``irb120``).
    values : ndarray, shape (n_full,)
        True parameters in the layout of ``model`` (mm, rad); for position data
        the tracker entries are relative to ``model.base2tracker``.
    model : CalibrationModel
        The true geometric measurement model (``model.predict(None, q)``), on the
        truth's own robot model (``model.robot``; modified DH for ``realistic``).
    run_spec : RunSpec
        The guesses a user would give (anchor/tool off by a few mm) and the seed (the data
        carry their split), method ``lm``.
    """

    preset: str
    seed: int
    robot: RobotModel
    model: CalibrationModel
    run_spec: RunSpec
    nongeometric: NonGeometric | None
    noise_sd: float
    joint_errors: np.ndarray = field(repr=False, default=None)   # (N, nj) rad
    spec: Preset | None = field(repr=False, default=None)
    phases: np.ndarray | None = field(repr=False, default=None)  # (2, nj) harmonic phases
    sensor_phase: np.ndarray | None = field(repr=False, default=None)
    exit_axis: np.ndarray | None = field(repr=False, default=None)

    @property
    def values(self) -> np.ndarray:
        return self.model.values

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """True geometric measurement (no non-geometric error, no noise), (N, dim) mm."""
        return self.model.predict(None, joints)

    def measure(self, joints: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """What the sensor reads (N, dim) mm at commanded joints (N, nj) rad, visited in order:
        the true geometry at ``q + dq(q)`` with every error source of the preset."""
        joints = np.asarray(joints, dtype=float)
        if self.nongeometric is None:
            dq = np.zeros_like(joints)
        else:
            dq = joint_errors(joints, self.nongeometric, rng, phases=self.phases,
                              harmonic_joints=self.spec.harmonic_joints if self.spec else 6)
        return self._read(joints + dq, rng)

    def _read(self, actual: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        sensor = self.spec.cable_sensor if self.spec is not None else None
        if sensor is None or self.model.measurement != "cable":
            y = self.model.predict(None, actual)
            return y + rng.normal(0.0, self.noise_sd, size=y.shape)
        m = self.model
        kin, tool, rest = m._split(m.values)
        diff = forward(m.chain, kin, actual, tool) - rest[:3]
        length = np.linalg.norm(diff, axis=1)
        reading = sensor.read(length, diff / length[:, None], self.exit_axis, self.sensor_phase, rng)
        return (reading + rest[3])[:, None]

    def _run_options(self) -> dict:
        """The truth file's flat ``run_options``: the setup, the preset's test fraction, the seed,
        ``drop_near_degenerate`` and the checks."""
        spec = self.run_spec
        return {**vars(spec.setup), "test_fraction": self.spec.test_fraction, "seed": spec.split.seed,
                "drop_near_degenerate": spec.identify.drop_near_degenerate, "checks": vars(spec.checks)}

    def to_dict(self) -> dict:
        p = self.model.params
        params = [{"name": n, "unit": "deg" if u == "rad" else u,
                   "nominal": float(np.degrees(v0) if u == "rad" else v0),
                   "true": float(np.degrees(v) if u == "rad" else v)}
                  for n, u, v0, v in zip(p.names, p.units, p.nominal, self.values)]
        out = {"preset": self.preset, "seed": self.seed, "robot": self.robot.key,
               "truth_robot": self.model.robot.key, "convention": self.model.robot.convention,
               "measurement": self.model.measurement, "noise_sd_mm": self.noise_sd,
               "nongeometric_deg": None if self.nongeometric is None else vars(self.nongeometric),
               "parameters": params,
               "run_options": self._run_options()}
        if self.spec is not None and self.spec.cable_sensor is not None:
            out["cable_sensor_mm"] = vars(self.spec.cable_sensor)
        if self.model.measurement == "position":
            out["base2tracker_rotation"] = self.model.base2tracker.tolist()
        return out


def pose_bounds(robot: RobotModel, limit_share: float = 0.9) -> np.ndarray:
    """Joint bounds (2, nj) rad: ``limit_share`` of each joint's range, the last joint within +-180 deg."""
    lo, hi = robot.joint_limits.T * limit_share
    lo[-1], hi[-1] = max(lo[-1], -np.pi), min(hi[-1], np.pi)
    return np.array([lo, hi])


def feasible(robot: RobotModel, q: np.ndarray, tool, min_height: float, anchor=None,
             cable_range=None) -> np.ndarray:
    """Which poses q (N, nj) rad put the nominal tool point above ``min_height`` (mm, base z)
    and, with an ``anchor``, the cable length inside ``cable_range`` (mm): bool (N,)."""
    p = forward(Chain.from_robot(robot), robot.parameter_vector, q, np.asarray(tool, dtype=float))
    ok = p[:, 2] > min_height
    if anchor is not None:
        L = np.linalg.norm(p - np.asarray(anchor, dtype=float), axis=1)
        ok &= (L > cable_range[0]) & (L < cable_range[1])
    return ok


def sample_poses(robot: RobotModel, n: int, rng: np.random.Generator, tool, min_height: float,
                 anchor=None, cable_range=None, limit_share: float = 0.9) -> np.ndarray:
    """``n`` uniform poses (n, nj) rad inside :func:`pose_bounds` that are :func:`feasible`."""
    lo, hi = pose_bounds(robot, limit_share)
    poses = np.empty((0, robot.n_joints))
    for _ in range(1000):
        if len(poses) >= n:
            break
        q = rng.uniform(lo, hi, size=(4 * n, robot.n_joints))
        poses = np.vstack([poses, q[feasible(robot, q, tool, min_height, anchor, cable_range)]])
    if len(poses) < n:
        raise ValueError("no poses satisfy the floor height and cable range: check --floor, "
                         "--anchor and --cable-range")
    return poses[:n]


def _sample_poses(robot: RobotModel, preset: Preset, rng: np.random.Generator) -> np.ndarray:
    cable = preset.measurement == "cable"
    return sample_poses(robot, preset.n_poses, rng, preset.tool, preset.min_height,
                        anchor=preset.anchor if cable else None, cable_range=preset.cable_range)


def joint_errors(q: np.ndarray, sizes: NonGeometric, rng: np.random.Generator,
                 phases: np.ndarray | None = None, harmonic_joints: int = 6) -> np.ndarray:
    """Non-geometric joint deviations dq (N, 6) rad for commanded joints q (N, 6) rad (IRB120 layout).

    ``phases`` (2, nj): harmonic phases (h = 2, 3); None draws them from ``rng``."""
    dq = np.zeros_like(q)
    q2, q3 = q[:, 1], q[:, 2]
    # gravity levers (mm) about joints 2 and 3; q2 = 0 is the upper arm upright, q3 = 0 the forearm level
    forearm = 200.0 * np.cos(q2 + q3)
    lever2 = 1.0 * 135.0 * np.sin(q2) + 1.6 * (270.0 * np.sin(q2) + forearm)
    lever3 = 1.6 * forearm
    dq[:, 1] = -sizes.compliance2 * DEG * lever2 / (1.0 * 135 + 1.6 * 470)
    dq[:, 2] = -sizes.compliance3 * DEG * lever3 / (1.6 * 200)
    joint = np.arange(q.shape[1])
    amp = np.where(joint < 3, sizes.harmonic_base, sizes.harmonic_wrist) * DEG * (joint < harmonic_joints)
    for k, h in enumerate((2, 3)):
        phase = rng.uniform(0, 2 * np.pi, size=q.shape[1]) if phases is None else phases[k]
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


def _before_rmse(truth: CalibrationModel, q: np.ndarray, setup: Setup, in_3d: bool = False) -> float:
    """RMSE of the nominal model with only the setup fitted to the true geometry; ``in_3d``:
    of 3-D points (tracker frame and tool fitted), whatever the preset's sensor."""
    if in_3d and truth.measurement != "position":
        kin, tool, _ = truth._split(truth.values)
        y = forward(truth.chain, kin, q, tool)
        start = build_model(truth.robot, "position", q, y, tool=setup.tool)
        data = Dataset(joints=q, measurements=y, measurement="position")
    else:
        y = truth.predict(None, q)
        start = build_model(truth.robot, truth.measurement, q, y, tool=setup.tool, anchor=setup.anchor)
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
        ``paper`` (IRB120, cable, 120 poses), ``laser-tracker`` (IRB120, 3-D, 300 poses),
        ``realistic`` (cable, 120 poses, sized to the real IRB120) or ``realistic-tracker``.
    seed : int
        Everything (poses, errors, noise, split) follows from it.
    nongeometric : bool
        Include compliance, harmonics and backlash; without, only geometry and noise.
    identifiable_only : bool
        Put kinematic errors only on the parameters the run can identify, so that
        every identified parameter has a well-defined true value.

    ``truth.measure(q, rng)`` reads the same simulated robot at other poses.
    """
    name = preset if isinstance(preset, str) else "custom"
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(f"preset: unknown {preset!r}; known: {', '.join(PRESETS)}")
        preset = PRESETS[preset]
    rng = np.random.default_rng(seed)
    robot = load_robot(preset.robot)
    truth_robot = load_robot(preset.truth_robot) if preset.truth_robot else robot
    q = _sample_poses(robot, preset, rng)
    anchor_guess = tuple(np.add(preset.anchor, preset.anchor_guess_error)) \
        if preset.measurement == "cable" else None
    run_spec = RunSpec(Setup(anchor=anchor_guess, tool=tuple(preset.tool_guess)), Split(seed=seed))
    truth = _true_model(truth_robot, preset, q)
    kin = np.arange(truth.n_kin)
    units = np.array(truth.params.units[:truth.n_kin])
    direction = np.where(units == "mm", rng.normal(0, 1.0, truth.n_kin), rng.normal(0, 0.15 * DEG, truth.n_kin))
    if preset.beta_sd_deg > 0:
        beta = np.array([n.startswith("beta") for n in truth.params.names[:truth.n_kin]])
        direction[beta] = rng.normal(0, preset.beta_sd_deg * DEG, beta.sum())
    if identifiable_only:
        report = analyse(truth, q)
        direction[~report.mask[kin]] = 0.0
    values = truth.values.copy()
    scale = 1.0
    for _ in range(3):
        values[kin] = truth.params.nominal[kin] + scale * direction
        scale *= preset.before_rmse / _before_rmse(truth.with_values(values), q, run_spec.setup, preset.before_in_3d)
    values[kin] = truth.params.nominal[kin] + scale * direction
    truth = truth.with_values(values)
    sizes = preset.nongeometric if nongeometric else None
    phases = rng.uniform(0, 2 * np.pi, size=(2, q.shape[1])) if nongeometric else None
    sensor_phase = exit_axis = None
    if preset.cable_sensor is not None and preset.measurement == "cable":
        sensor_phase = rng.uniform(0, 2 * np.pi, size=2)
        centre = forward(truth.chain, truth.values[kin], q, np.asarray(preset.tool)).mean(axis=0)
        exit_axis = (centre - np.asarray(preset.anchor)) / np.linalg.norm(centre - np.asarray(preset.anchor))
    result = SimulationTruth(name, seed, robot, truth, run_spec, sizes, preset.noise_sd, None, preset,
                             phases, sensor_phase, exit_axis)
    dq = joint_errors(q, sizes, rng, phases=phases, harmonic_joints=preset.harmonic_joints) \
        if nongeometric else np.zeros_like(q)
    result.joint_errors = dq
    y = result._read(q + dq, rng)
    split = np.full(len(q), "train", dtype=object)
    split[rng.permutation(len(q))[:round(preset.test_fraction * len(q))]] = "test"
    dataset = Dataset(joints=q, measurements=y, measurement=preset.measurement, split=split.astype(str))
    return dataset, result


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


_SIMULATED_NAME = re.compile(r"(?P<preset>[a-z][a-z-]*)-seed(?P<seed>\d{1,6})(?:\.csv|\.json)?$")
_DEMO_NAME = re.compile(r"simulated '(?P<preset>[a-z][a-z-]*)' preset \(seed (?P<seed>\d{1,6})\)")


@lru_cache(maxsize=16)
def _cached_simulation(preset: str, seed: int):
    """A page asks for the same session's truth several times: simulate it once."""
    return simulate(preset, seed=seed)


def find_simulation(joints: np.ndarray, *labels: str | None) -> SimulationTruth | None:
    """The truth behind a stored session, if it is a simulated one.

    A session is recognised by a label (its file name ``<preset>-seed<N>.csv`` as written by
    ``armcal simulate``, or the demo's name) *and* by its joints (N, nj) rad being those the
    simulation produces (to 1e-6 deg), so a renamed real file is never taken for one.
    """
    for label in labels:
        if not label:
            continue
        match = _SIMULATED_NAME.search(label) or _DEMO_NAME.search(label)
        if match is None or match["preset"] not in PRESETS:
            continue
        data, truth = _cached_simulation(match["preset"], int(match["seed"]))
        if data.joints.shape == np.shape(joints) and np.allclose(data.joints, joints, rtol=0,
                                                                   atol=np.radians(1e-6)):
            return truth
    return None


def truth_comparison(truth: SimulationTruth, robot: RobotModel, table: list[dict],
                     joints: np.ndarray) -> dict:
    """Estimates against the truth of a simulated session.

    Parameters
    ----------
    table : list of dict
        Every parameter of the fitted model: ``name``, ``unit`` (mm|deg), ``estimate``,
        ``std``, ``identified`` (the stored model table).
    joints : ndarray, shape (N, nj), rad
        Poses on which the tool points are compared.

    Returns
    -------
    dict
        ``parameters``: rows ``{name, unit, true, estimate, std, error, z}`` for the
        parameters with the same meaning in both models (the setup unknowns but the tracker
        frame, and the kinematics when the truth has the fitted model's convention);
        ``tool_points``: RMS and max distance (mm) between the true tool points and the
        nominal / calibrated geometric model's, after the best rigid alignment of the two
        base frames (the part of the base a sensor cannot see).
    """
    tparams = truth.model.params
    true = {n: (np.degrees(v) if u == "rad" else v) for n, u, v in zip(tparams.names, tparams.units, truth.values)}
    same_family = truth.model.robot.convention == robot.convention and \
        truth.model.robot.parameter_names == robot.parameter_names
    rows = []
    for row in table:
        group = row.get("group", "")
        if row["name"] not in true or group.startswith("tracker") or (group == "kinematic" and not same_family):
            continue
        err = row["estimate"] - true[row["name"]]
        std = row.get("std")
        rows.append({"name": row["name"], "unit": row["unit"], "identified": row.get("identified", True),
                     "true": float(true[row["name"]]), "estimate": row["estimate"], "std": std,
                     "error": float(err), "z": float(err / std) if std else None})
    chain = Chain.from_robot(robot)
    by_name = {row["name"]: row["estimate"] for row in table}
    units = robot.parameter_units
    fitted = np.array([np.radians(by_name[n]) if u == "rad" else by_name[n]
                       for n, u in zip(robot.parameter_names, units)]) if all(
        n in by_name for n in robot.parameter_names) else None
    kin_t, tool_t, _ = truth.model._split(truth.values)
    p_true = forward(truth.model.chain, kin_t, joints, tool_t)
    tool_fit = np.array([by_name.get(f"tool_{a}", t) for a, t in zip("xyz", truth.run_spec.setup.tool)])
    out = {"preset": truth.preset, "seed": truth.seed, "truth_robot": truth.model.robot.key,
           "fitted_robot": robot.key, "kinematics_comparable": bool(same_family), "parameters": rows,
           "tool_points": {}}
    for stage, kin in (("before", robot.parameter_vector), ("after", fitted)):
        if kin is None:
            continue
        p = forward(chain, kin, joints, tool_fit if stage == "after" else np.asarray(truth.run_spec.setup.tool))
        R, t = kabsch(p_true, p)
        d = np.linalg.norm(p - (p_true @ R.T + t), axis=1)
        out["tool_points"][stage] = {"rmse": float(np.sqrt(np.mean(d ** 2))), "max": float(d.max())}
    return out
