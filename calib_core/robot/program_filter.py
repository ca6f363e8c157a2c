"""Filter a robot program through a calibrated model: rewrite its Cartesian targets so that a
controller with nominal kinematics drives the calibrated tool onto the programmed poses.

For each target (read by :mod:`calib_core.robot.programs`), in program order:

1. the programmed tool frame in the robot base frame: ``frame @ T_program`` (``frame`` the work
   object / base the targets are written in, default the base frame itself);
2. the controller's joints: nominal inverse kinematics on the branch the target's configuration
   data names (nearest the previous target's joints where it names none;
   :func:`nominal_ik.solve_nominal`);
3. the compensated joints: full-pose compensation from there on the calibrated model
   (:func:`pose_compensate.compensate_poses`, position and orientation of the tool frame);
4. the filtered target: the nominal forward kinematics of the compensated joints, written back in
   the program's frame, units and orientation convention, its configuration data as written.

Then a check that a controller resolving the filtered target (nominal inverse kinematics, the
same branch) lands on the compensated joints, and that their configuration data is the one
written. The summary lists each target's correction and flags it when the correction exceeds a
threshold, when the compensated joints are near a singularity or a joint limit, when the
configuration would change, or when the model could not reach the target (it is then left as
written).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.models.arm_configuration import ConfigurationGeometry
from calib_core.models.frames import invert
from calib_core.use.model_file import CalibratedModel
from calib_core.use.nominal_ik import BranchRequest, chain_pose_function, nominal_tool_frames, solve_nominal
from calib_core.models.kinematics import Chain
from calib_core.use.pose_compensate import compensate_poses, default_tcp
from calib_core.robot.programs import ProgramError

ORIENTATION_SCALE = 200.0           # mm per rad in the Jacobian whose condition is checked
SAME_JOINTS = 1e-4                  # rad: a controller's solution this close is the compensated one


@dataclass
class FilterOptions:
    """How to filter.

    Attributes
    ----------
    tcp : ndarray (4, 4) or None
        The controller's tool frame in the flange frame (mm); default the model's calibrated
        tool point with the flange's orientation.
    frame : ndarray (4, 4) or None
        The frame the program's targets are written in (work object, base), in the robot base
        frame (mm); default the base frame.
    threshold_mm, threshold_deg : float
        A correction larger than this (position, orientation) is flagged.
    singular : float
        Flag a target whose compensated joints give the nominal Jacobian (orientation rows times
        200 mm) an inverse condition number below this (0.005 at 2.5 deg of joint 5 on an
        IRB120).
    limit_margin_deg : float
        Flag a target whose compensated joints come this close to a joint limit.
    branch : {'program', 'nearest'}
        ``program``: the branch the configuration data names; ``nearest``: ignore it and take the
        solution nearest the previous target's (a program run with configuration checks off).
    start_joints : ndarray (nj,) rad or None
        Where the robot is before the first target (the reference of the nearest choice;
        default the zero pose).
    """

    tcp: np.ndarray | None = None
    frame: np.ndarray | None = None
    threshold_mm: float = 2.0
    threshold_deg: float = 0.5
    singular: float = 0.005
    limit_margin_deg: float = 2.0
    branch: str = "program"
    start_joints: np.ndarray | None = None


@dataclass
class FilteredTarget:
    """One target's correction (program frame) and what was noticed about it."""

    index: int
    name: str | None
    line: int
    kind: str
    config: tuple | None
    correction_mm: np.ndarray          # (3,) filtered - programmed position, program frame
    correction_deg: float              # angle between the programmed and filtered orientation
    joints_nominal: np.ndarray         # (nj,) rad: the controller's joints of the programmed target
    joints: np.ndarray                 # (nj,) rad: the compensated joints
    predicted_mm: float                # what the model still predicts between target and reached
    inverse_condition: float
    flags: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"index": self.index, "name": self.name, "line": self.line, "kind": self.kind,
                "config": None if self.config is None else list(self.config),
                "correction_mm": self.correction_mm.tolist(), "correction_norm_mm": float(np.linalg.norm(self.correction_mm)),
                "correction_deg": self.correction_deg, "joints_nominal_deg": np.degrees(self.joints_nominal).tolist(),
                "joints_deg": np.degrees(self.joints).tolist(), "predicted_error_mm": self.predicted_mm,
                "inverse_condition": self.inverse_condition, "flags": list(self.flags)}


@dataclass
class FilterResult:
    """The filtered program text and its summary."""

    language: str
    text: str
    targets: list
    notes: list
    options: FilterOptions

    @property
    def flagged(self) -> list:
        return [t for t in self.targets if t.flags]

    def to_dict(self) -> dict:
        norms = [float(np.linalg.norm(t.correction_mm)) for t in self.targets]
        return {"language": self.language, "n_targets": len(self.targets), "n_flagged": len(self.flagged),
                "max_correction_mm": max(norms, default=0.0),
                "max_correction_deg": max((t.correction_deg for t in self.targets), default=0.0),
                "thresholds": {"mm": self.options.threshold_mm, "deg": self.options.threshold_deg,
                               "inverse_condition": self.options.singular,
                               "limit_margin_deg": self.options.limit_margin_deg},
                "targets": [t.to_dict() for t in self.targets],
                "notes": [{"line": line, "note": note} for line, note in self.notes]}


def _branches(language, parsed, nj, mode: str) -> BranchRequest:
    request = BranchRequest.any(len(parsed.targets), nj)
    if mode == "nearest":
        return request
    for i, t in enumerate(parsed.targets):
        wanted = language.branch(t, nj) if t.config is not None else None
        if wanted is not None:
            request.flags[i], request.lower[i], request.upper[i] = wanted
    return request


def _angle_deg(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    return np.degrees(np.linalg.norm(Rotation.from_matrix(Ra @ np.swapaxes(Rb, 1, 2)).as_rotvec(), axis=1))


def resolve_targets(robot, parsed, language, *, tcp: np.ndarray, frame: np.ndarray | None = None,
                    branch: str = "program", start: np.ndarray | None = None):
    """What a controller with nominal kinematics does with a parsed program's targets.

    Returns
    -------
    wanted : ndarray (N, 4, 4) mm
        The targets' tool frames in the robot base frame (``frame @ T_program``).
    request : BranchRequest
        The branch each target's configuration data names (any for none, or with ``branch =
        'nearest'``).
    nominal : NominalSolution
        The controller's joints: on that branch, nearest the previous target's (the first's
        reference is ``start``, default the zero pose).
    """
    nj = robot.n_joints
    frame = np.eye(4) if frame is None else np.asarray(frame, dtype=float)
    wanted = frame @ np.stack([t.frame for t in parsed.targets])
    request = _branches(language, parsed, nj, branch)
    start = np.zeros(nj) if start is None else np.asarray(start, dtype=float)
    return wanted, request, solve_nominal(robot, tcp, wanted, request=request, reference=start, sequential=True)


def filter_program(model: CalibratedModel, text: str, language, options: FilterOptions | None = None) -> FilterResult:
    """Filter a program's text (see the module docstring).

    Parameters
    ----------
    language : module
        One of :data:`calib_core.robot.programs.LANGUAGES`.

    Raises
    ------
    ProgramError
        A malformed program (naming the line), no Cartesian target, or a target the nominal
        kinematics cannot reach on its branch (naming its line).
    """
    options = options or FilterOptions()
    if options.branch not in ("program", "nearest"):
        raise ValueError(f"branch: expected 'program' or 'nearest', got {options.branch!r}")
    parsed = language.parse(text)
    if not parsed.targets:
        raise ProgramError(f"no Cartesian target found in this {language.TITLE} (joint moves need no filter)")
    robot, nj = model.robot, model.robot.n_joints
    tcp = default_tcp(model) if options.tcp is None else np.asarray(options.tcp, dtype=float)
    frame = np.eye(4) if options.frame is None else np.asarray(options.frame, dtype=float)
    start = np.zeros(nj) if options.start_joints is None else np.asarray(options.start_joints, dtype=float)
    programmed = np.stack([t.frame for t in parsed.targets])
    wanted, request, nominal = resolve_targets(robot, parsed, language, tcp=tcp, frame=frame,
                                               branch=options.branch, start=start)
    for t, ok, why in zip(parsed.targets, nominal.found, nominal.reasons):
        if not ok:
            label = t.name or f"the {t.kind} target"
            config = f" (configuration {list(t.config)})" if t.config is not None and options.branch == "program" else ""
            hint = " Try --branch nearest if the program runs with configuration checks off." if config else ""
            raise ProgramError(f"{label}{config}: {why}.{hint}", t.line)
    comp = compensate_poses(model, wanted, nominal.joints, tcp=tcp)
    joints = np.where(comp.converged[:, None], comp.joints, nominal.joints)
    filtered_base = nominal_tool_frames(robot, tcp, joints)
    filtered = invert(frame) @ filtered_base
    # a controller resolving the filtered targets on the same branches must land on the compensated joints
    again = solve_nominal(robot, tcp, filtered_base, request=request, reference=np.vstack([start, joints[:-1]]),
                          sequential=False)
    geometry = ConfigurationGeometry.of(robot)
    flags_after = geometry.flags(joints)
    _, _, J = chain_pose_function(Chain.from_robot(robot), robot.parameter_vector, tcp)(joints)
    J[:, 3:] *= ORIENTATION_SCALE
    sv = np.linalg.svd(J, compute_uv=False)
    inverse_condition = sv[:, -1] / sv[:, 0]
    lo, hi = robot.joint_limits.T
    margin = np.radians(options.limit_margin_deg)
    turned = _angle_deg(filtered[:, :3, :3], programmed[:, :3, :3])
    out = []
    for i, t in enumerate(parsed.targets):
        d = filtered[i, :3, 3] - programmed[i, :3, 3]
        ft = FilteredTarget(t.index, t.name, t.line, t.kind, t.config, d, float(turned[i]), nominal.joints[i],
                            joints[i], float(comp.position_error[i]), float(inverse_condition[i]))
        if not comp.converged[i]:
            ft.flags.append(f"not compensated: the model cannot reach it ({comp.position_error[i]:.3g} mm, "
                            f"{np.degrees(comp.rotation_error[i]):.3g} deg left); left as written")
        if np.linalg.norm(d) > options.threshold_mm or turned[i] > options.threshold_deg:
            ft.flags.append(f"correction {np.linalg.norm(d):.3f} mm / {turned[i]:.3f} deg over the threshold "
                            f"({options.threshold_mm:g} mm / {options.threshold_deg:g} deg)")
        if inverse_condition[i] < options.singular:
            ft.flags.append(f"near a singularity (inverse condition {inverse_condition[i]:.2g})")
        close = np.flatnonzero((joints[i] - lo < margin) | (hi - joints[i] < margin))
        if len(close):
            ft.flags.append("near a joint limit: " + ", ".join(f"q{j + 1} {np.degrees(joints[i, j]):.2f} deg"
                                                              for j in close))
        if t.config is not None and options.branch == "program":
            same = np.all((request.flags[i] < 0) | (request.flags[i] == flags_after[i])) and \
                np.all((joints[i] >= request.lower[i]) & (joints[i] < request.upper[i]))
            if not same:
                after = language.configuration(joints[i], flags_after[i])
                ft.flags.append(f"configuration changed: written {list(t.config)}, the filtered joints give {list(after)}")
        if not again.found[i] or np.max(np.abs(again.joints[i] - joints[i])) > SAME_JOINTS:
            ft.flags.append("a controller would resolve the filtered target to other joints than the compensated ones")
        out.append(ft)
    frames = np.where(comp.converged[:, None, None], filtered, programmed)
    return FilterResult(parsed.language, language.rewrite(parsed, frames), out, parsed.notes, options)


def format_summary(result: FilterResult) -> str:
    """A readable table of a filter's corrections, flags and notes."""
    d = result.to_dict()
    lines = [f"{d['n_targets']} targets ({result.language}), largest correction {d['max_correction_mm']:.3f} mm / "
             f"{d['max_correction_deg']:.3f} deg, {d['n_flagged']} flagged", "",
             f"{'#':>4} {'line':>5}  {'target':<16}{'dx':>9}{'dy':>9}{'dz':>9}{'|d| mm':>9}{'deg':>8}  flags"]
    for t in result.targets:
        dx, dy, dz = t.correction_mm
        lines.append(f"{t.index:>4} {t.line:>5}  {(t.name or '(' + t.kind + ')')[:15]:<16}{dx:>9.3f}{dy:>9.3f}{dz:>9.3f}"
                     f"{np.linalg.norm(t.correction_mm):>9.3f}{t.correction_deg:>8.3f}  {'; '.join(t.flags)}")
    for line, note in result.notes:
        lines.append(f"note, line {line}: {note}")
    return "\n".join(lines)


def decode(content: bytes) -> tuple[str, str]:
    """Text and encoding of a program file: UTF-8 if it is, else Latin-1 (controllers' Windows
    files); encoding the text back with it gives the same bytes."""
    try:
        return content.decode("utf-8"), "utf-8"
    except UnicodeDecodeError:
        return content.decode("latin-1"), "latin-1"


__all__ = ["FilterOptions", "FilterResult", "FilteredTarget", "filter_program", "resolve_targets", "format_summary",
           "decode"]
