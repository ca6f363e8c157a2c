"""Synthetic measurement sessions with a known ground truth.

The simulated robot sits at ``q + dq(q)`` when commanded to ``q`` (:func:`joint_errors`:
compliance, gear harmonics, backlash) and has kinematic parameters off the data sheet; a sensor
reads the true tool point with Gaussian noise or as a draw-wire encoder
(:class:`~calib_core.simulate.cable_sensor.CableSensor`). The recipes and their error sizes are the
presets (:mod:`calib_core.simulate.presets`); the poses are drawn by :func:`calib_core.planning.poses.sample_poses`.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.methods.lm import LevenbergMarquardt
from calib_core.analysis.identifiability import analyse
from calib_core.io.dataset import ORIENTATION_SCALE, Dataset
from calib_core.io.writer import write_csv
from calib_core.models.kinematics import Chain, forward, forward_tools
from calib_core.models.measurement import CalibrationModel, build_model, euler_zyx, tracker_rotation
from calib_core.planning.poses import sample_poses
from calib_core.simulate.presets import PRESETS, NonGeometric, Preset
from calib_core.models.robots import RobotModel, load_robot
from calib_core.runspec import RunSpec, Setup, Split

DEG = np.pi / 180.0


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
        if self.model.measurement == "pose":
            return self._read_pose(actual, rng)
        if sensor is None or self.model.measurement != "cable":
            y = self.model.predict(None, actual)
            return y + rng.normal(0.0, self.noise_sd, size=y.shape)
        m = self.model
        kin, tools, rest = m._split(m.values)
        diff = forward(m.chain, kin, actual, tools[0]) - rest[:3]
        length = np.linalg.norm(diff, axis=1)
        reading = sensor.read(length, diff / length[:, None], self.exit_axis, self.sensor_phase, rng)
        return (reading + rest[3])[:, None]

    def _read_pose(self, actual: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Pose rows (N, 12): the position with noise ``noise_sd`` per axis, the frame turned by a
        small random rotation in the measured frame (sd ``orientation_noise_deg`` about each axis)."""
        y = self.model.predict(None, actual)
        scale = ORIENTATION_SCALE * self.model.orientation_weight
        frames = y[:, 3:].reshape(-1, 3, 3) / scale
        turn = Rotation.from_rotvec(rng.normal(0.0, self.spec.orientation_noise_deg * DEG, size=(len(y), 3)))
        position = y[:, :3] + rng.normal(0.0, self.noise_sd, size=(len(y), 3))
        return np.hstack([position, scale * (frames @ turn.as_matrix()).reshape(-1, 9)])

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
        m = self.model
        if m.measurement != "cable":
            out["base2tracker_rotation"] = m.base2tracker.tolist()
            M, t = m._tracker(m._split(m.values)[2])
            out["tracker_frame"] = {"rotation": M.tolist(), "translation_mm": t.tolist()}
            out["targets"] = {name: point.tolist() for name, point in zip(m.target_names, m.tools)}
        if m.measurement == "pose":
            out["tool_rotation"] = m.tool_rotation.tolist()
            out["orientation_noise_deg"] = self.spec.orientation_noise_deg
        return out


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
    """Nominal-layout model whose values are the true setup (kinematics still nominal): the tool
    points (and a pose's tool frame), the anchor and cable offset or the tracker frame."""
    tool = np.asarray(preset.tool)
    if preset.measurement == "cable":
        model = build_model(robot, "cable", q, np.zeros((len(q), 1)), tool=tool, anchor=preset.anchor)
        values = model.values.copy()
        values[model.params.index("cable_offset")] = preset.cable_offset
        return model.with_values(values)
    targets = None if preset.targets is None else tuple(name for name, _ in preset.targets)
    tools = np.array([point for _, point in preset.targets]) if targets else tool[None, :]
    # the tracker frame: the Kabsch start of build_model is exact on noise-free nominal points
    R = tracker_rotation(DEG * np.asarray(preset.tracker_rotation_deg)[::-1])
    t = np.asarray(preset.tracker_translation)
    R_f, p = forward_tools(Chain.from_robot(robot), robot.parameter_vector, q, tools)
    y = (p @ R.T + t).reshape(len(q), -1)
    if preset.measurement == "position":
        return build_model(robot, "position", q, y, tool=dict(zip(targets, tools)) if targets else tool,
                           targets=targets)
    E_tool = tracker_rotation(DEG * np.asarray(preset.tool_rotation_deg))
    frames = R @ R_f @ E_tool
    model = build_model(robot, "pose", q, np.hstack([y, ORIENTATION_SCALE * frames.reshape(len(q), 9)]),
                        tool=tool)
    values = model.values.copy()
    values[model.n_kin + 3:model.n_kin + 6] = DEG * np.asarray(preset.tool_rotation_deg)
    values[-6:-3] = euler_zyx(model.base2tracker.T @ R)
    values[-3:] = t
    return model.with_values(values)


def _before_rmse(truth: CalibrationModel, q: np.ndarray, setup: Setup, in_3d: bool = False) -> float:
    """RMSE of the nominal model with only the setup fitted to the true geometry; ``in_3d``:
    of 3-D points of the first target (tracker frame and tool fitted), whatever the sensor."""
    if (in_3d and truth.measurement != "position") or truth.n_targets > 1:
        if truth.measurement == "cable":
            y = forward(truth.chain, truth.values[:truth.n_kin], q, truth.tools[0])
        else:
            y = truth.position_model().predict(None, q)
        tool = truth.tools[0] if setup.tool is None else setup.tool
        start = build_model(truth.robot, "position", q, y, tool=tool)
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
        ``realistic`` (cable, 120 poses, sized to the real IRB120), ``realistic-tracker``,
        ``multi-target`` (three reflectors, 300 poses) or ``pose-tracker`` (6-DoF, 300 poses).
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
    tool_guess = None if preset.tool_guess is None else tuple(preset.tool_guess)
    run_spec = RunSpec(Setup(anchor=anchor_guess, tool=tool_guess), Split(seed=seed))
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
    dataset = Dataset(joints=q, measurements=y, measurement=preset.measurement, split=split.astype(str),
                      targets=truth.targets)
    return dataset, result


def write_simulation(dataset: Dataset, truth: SimulationTruth, out_dir: str | Path) -> tuple[Path, Path]:
    """``<preset>-seed<N>.csv`` and ``.truth.json`` beside it; returns both paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{truth.preset}-seed{truth.seed}"
    csv_path, truth_path = out / f"{stem}.csv", out / f"{stem}.truth.json"
    write_csv(dataset, csv_path)
    truth_path.write_text(json.dumps(truth.to_dict(), indent=2))
    return csv_path, truth_path
