"""Helpers of the robot-side checks on simulated truth (tests and benchmarks/bench_robot_side.py).

``program_text(language, frames, configs)`` writes a program of Cartesian targets the way a
programmer would (declarations, inline targets, comments, several routines); ``filter_on_truth``
filters it with a model, lets a nominal controller resolve the filtered and the unfiltered
targets and drives both on the true robot.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from calib_core.models.arm_configuration import ConfigurationGeometry
from calib_core.models.frames import matrix_to_abc
from calib_core.models.measurement import build_model
from calib_core.use.model_file import CalibratedModel, geometric_document
from calib_core.models.kinematics import Chain
from calib_core.use.nominal_ik import chain_pose_function, nominal_tool_frames
from calib_core.use.pose_compensate import default_tcp
from calib_core.robot.program_filter import FilterOptions, filter_program, resolve_targets
from calib_core.robot.programs import LANGUAGES
from calib_core.models.robots import load_robot
from calib_core.simulate.robot import SimulatedRobot


def _rapid(frames, configs):
    head = ["MODULE CellPaths", "    ! cell 3, weld seam fixture (taught 2024-03)",
            "    PERS tooldata tSMR:=[TRUE,[[0,0,118],[1,0,0,0]],[0.3,[0,0,40],[1,0,0,0],0,0,0]];"]
    body = ["    PROC seam_a()"]
    tail = ["    ENDPROC", "", "    PROC seam_b()", "        ! second pass"]
    for i, (T, cf) in enumerate(zip(frames, configs)):
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        trans = ",".join(f"{v:.2f}" for v in T[:3, 3])
        rot = ",".join(f"{v:.6f}" for v in (w, x, y, z))
        conf = ",".join(str(c) for c in cf)
        lit = f"[[{trans}],[{rot}],[{conf}],[9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]]"
        if i % 3 == 0:
            head.append(f"    CONST robtarget p{10 * (i + 1)}:={lit};")
            body.append(f"        MoveL p{10 * (i + 1)}, v200, fine, tSMR\\WObj:=wobj0;  ! point {i + 1}")
        elif i % 3 == 1:
            head.append(f"    CONST robtarget p{10 * (i + 1)}:=[[{trans}],\n        [{rot}],\n        [{conf}],"
                        f"\n        [9E+09,9E+09,9E+09,9E+09,9E+09,9E+09]];")
            body.append(f"        MoveJ p{10 * (i + 1)}, v500, z10, tSMR;")
        else:
            tail.append(f"        MoveL {lit}, v100, fine, tSMR;")
    return "\n".join(head + [""] + body + tail + ["    ENDPROC", "ENDMODULE", ""])


def _urscript(frames, configs):
    out = ["def cell_paths():", "  # cell 3, recorded on the pendant", "  set_tcp(p[0, 0, 0.118, 0, 0, 0])"]
    for i, T in enumerate(frames):
        r = Rotation.from_matrix(T[:3, :3]).as_rotvec()
        values = ", ".join(f"{v:.6f}" for v in np.r_[T[:3, 3] / 1000.0, r])
        if i % 3 == 0:
            out.insert(1, f"  global pt{i + 1} = p[{values}]")
            out.append(f"  movel(pt{i + 1}, a=1.2, v=0.25)  # point {i + 1}")
        elif i % 3 == 1:
            out.append(f"  movej(p[{values}], a=1.4, v=1.05)")
        else:
            xyz = ", ".join(f"{v:.6f}" for v in T[:3, 3] / 1000.0)
            rv = ", ".join(f"{v:.6f}" for v in r)
            out.append(f"  movel(p[{xyz},\n        {rv}], a=1.2, v=0.25, r=0)")
    return "\n".join(out + ["end", ""])


def _krl(frames, configs):
    decl, moves = [], []
    for i, (T, (s, t)) in enumerate(zip(frames, configs)):
        a, b, c = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX", degrees=True)
        x, y, z = T[:3, 3]
        agg = f"X {x:.3f},Y {y:.3f},Z {z:.3f},A {a:.4f},B {b:.4f},C {c:.4f},S {s},T {t}"
        if i % 2 == 0:
            decl.append(f"  DECL E6POS XP{i + 1}={{{agg},E1 0.0,E2 0.0,E3 0.0,E4 0.0,E5 0.0,E6 0.0}}")
            moves.append(f";FOLD PTP P{i + 1} Vel=100 % PDAT{i + 1} Tool[1] Base[0];%{{PE}}%R 8.3.31")
            moves.append(f"  PTP XP{i + 1}")
            moves.append(";ENDFOLD")
        else:
            moves.append(f"  LIN {{{agg}}} C_DIS  ; point {i + 1}")
    return "\n".join(["&ACCESS RVP", "&REL 12", "DEF cell_paths( )", *decl, "  ; cell 3", *moves, "END", ""])


BUILDERS = {"rapid": _rapid, "urscript": _urscript, "krl": _krl}


def program_text(language: str, robot, tcp, joints: np.ndarray) -> str:
    """A program of the nominal tool frames of ``joints`` (N, nj) rad, with their configuration data."""
    frames = nominal_tool_frames(robot, tcp, joints)
    flags = ConfigurationGeometry.of(robot).flags(joints)
    module = LANGUAGES[language]
    configs = [module.configuration(q, f) for q, f in zip(joints, flags)]
    return BUILDERS[language](frames, configs)


def regular_poses(robot, tcp, n: int, seed: int, share: float = 0.8, least: float = 0.01) -> np.ndarray:
    """``n`` random poses (n, nj) rad inside ``share`` of the joint ranges whose Jacobian
    (orientation rows times 200 mm) has an inverse condition of at least ``least`` (about 6 deg
    from a wrist or elbow singularity): the poses a programmer teaches."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_limits.T * share
    pose = chain_pose_function(Chain.from_robot(robot), robot.parameter_vector, tcp)
    out = np.empty((0, robot.n_joints))
    while len(out) < n:
        q = rng.uniform(lo, hi, size=(4 * n, robot.n_joints))
        _, _, J = pose(q)
        J[:, 3:] *= 200.0
        s = np.linalg.svd(J, compute_uv=False)
        out = np.vstack([out, q[s[:, -1] / s[:, 0] >= least]])
    return out[:n]


def taught_path(robot, tcp, n: int, seed: int, step_deg: float = 12.0, share: float = 0.75,
                least: float = 0.01) -> np.ndarray:
    """A path of ``n`` poses (n, nj) rad, each within ``step_deg`` of the one before on every joint
    (a program's targets follow each other), inside ``share`` of the ranges and as regular as
    :func:`regular_poses` asks; it starts at a regular pose."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.joint_limits.T * share
    pose = chain_pose_function(Chain.from_robot(robot), robot.parameter_vector, tcp)
    path = [regular_poses(robot, tcp, 1, seed, share, least)[0]]
    while len(path) < n:
        q = np.clip(path[-1] + np.radians(rng.uniform(-step_deg, step_deg, size=(32, robot.n_joints))), lo, hi)
        _, _, J = pose(q)
        J[:, 3:] *= 200.0
        s = np.linalg.svd(J, compute_uv=False)
        ok = np.flatnonzero(s[:, -1] / s[:, 0] >= least)
        if len(ok):
            path.append(q[ok[0]])
    return np.array(path)


def iso_campaign(robot, model, plan, joints, rng, noise_deg=0.003, sensor=0.01):
    """Readings (base frame as the model names it) of 30 cycles at the plan's poses, commanded ``joints``."""
    M, t = model.base2tracker()
    rows = []
    abc_c = matrix_to_abc(np.broadcast_to(plan.orientation, (1, 3, 3)))[0]
    for cycle, pose in plan.rows():
        q = joints[pose - 1] + np.radians(rng.normal(0, noise_deg, 6))
        T = robot.tool_frames(q[None])[0]
        x = M.T @ (T[:3, 3] + rng.normal(0, sensor, 3) - t)
        abc = matrix_to_abc((M.T @ T[:3, :3])[None])[0]
        rows.append([pose, cycle, *plan.points[pose - 1], *x, *abc_c, *abc, *np.degrees(plan.joints[pose - 1])])
    head = "pose,cycle,x_c,y_c,z_c,x,y,z,a_c,b_c,c_c,a,b,c" + "," + ",".join(f"q{j + 1}" for j in range(6))
    return head + "\n" + "\n".join(",".join(repr(float(v)) if i > 1 else str(int(v)) for i, v in enumerate(r))
                                   for r in rows) + "\n"


def perturbed_model(tool=(0.5, -0.3, 118.0)) -> CalibratedModel:
    """A geometric model file of the IRB120 with 1 mm and 0.1 deg kinematic errors (tracker layout):
    a calibrated model without a calibration, for fast checks."""
    robot = load_robot("irb120")
    rng = np.random.default_rng(2)
    m = build_model(robot, "position", rng.uniform(-1, 1, (20, 6)), np.zeros((20, 3)), tool=tool)
    v = m.values.copy()
    units = np.array(m.params.units[:m.n_kin])
    v[:m.n_kin] += np.where(units == "mm", rng.normal(0, 1.0, m.n_kin), rng.normal(0, np.radians(0.1), m.n_kin))
    return CalibratedModel(geometric_document(m.with_values(v)))


def rms(e) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def filter_on_truth(language: str, model: CalibratedModel, robot: SimulatedRobot, joints: np.ndarray,
                    start: np.ndarray | None = None) -> dict:
    """Filter a program of targets made from ``joints`` and drive it on the true robot.

    Returns the true position errors (mm; tracker frame, against the programmed points as the
    model's base frame names them) of the unfiltered and the filtered program, each resolved by a
    nominal controller, and the model's own true error at the filtered program's joints.
    """
    module = LANGUAGES[language]
    tcp = default_tcp(model)
    text = program_text(language, model.robot, tcp, joints)
    result = filter_program(model, text, module, FilterOptions(start_joints=start))
    programmed = module.parse(text)
    filtered = module.parse(result.text)
    _, _, before = resolve_targets(model.robot, programmed, module, tcp=tcp, start=start)
    _, _, after = resolve_targets(model.robot, filtered, module, tcp=tcp, start=start)
    assert before.found.all() and after.found.all()
    M, t = model.base2tracker()
    wanted = np.stack([p.frame[:3, 3] for p in programmed.targets]) @ M.T + t
    reached_before = robot.positions(before.joints)
    reached_after = robot.positions(after.joints)
    model_points = model.tool_positions(after.joints) @ M.T + t
    true_R = robot.tool_frames(after.joints)[:, :3, :3]
    wanted_R = M @ np.stack([p.frame[:3, :3] for p in programmed.targets])
    true_R_before = robot.tool_frames(before.joints)[:, :3, :3]
    angle = lambda A, B: np.degrees(np.linalg.norm(Rotation.from_matrix(A @ np.swapaxes(B, 1, 2)).as_rotvec(), axis=1))  # noqa: E731
    return {"language": language, "text": text, "filtered_text": result.text, "result": result,
            "unfiltered": np.linalg.norm(reached_before - wanted, axis=1),
            "filtered": np.linalg.norm(reached_after - wanted, axis=1),
            "model_own": np.linalg.norm(reached_after - model_points, axis=1),
            "orientation_unfiltered_deg": angle(true_R_before, wanted_R),
            "orientation_filtered_deg": angle(true_R, wanted_R),
            "joints_filtered": after.joints, "joints_compensated": np.stack([t.joints for t in result.targets])}


__all__ = ["program_text", "filter_on_truth", "regular_poses", "taught_path", "iso_campaign", "perturbed_model", "rms",
           "BUILDERS"]
