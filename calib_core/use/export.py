"""Exports of a calibrated model for controllers and ROS: URDF, a DH/MDH table, ArmCal JSON.

URDF: a serial chain whose revolute joint origins carry the calibrated geometry, so that a
URDF forward kinematics puts the ``armcal_flange`` link exactly where the model's geometric
prediction puts the flange (and ``armcal_tool`` at the calibrated tool point). The tool link is a
full frame when the data give one: a pose model's ``armcal_tool`` has the calibrated measured
frame's orientation; a multi-target model has one fixed link ``armcal_target_NAME`` per target
(NAME with characters other than letters, digits, ``_`` and ``-`` replaced by ``_``) at its point,
in the flange's orientation, instead of ``armcal_tool``. Without a
template the chain is generated from the robot model (links ``base_link``, ``link_1`` ...,
joint axes z). With a user's URDF as template its links, inertials, visuals and limits are kept:
the template's chain must match the robot's nominal kinematics (checked), the constant offset
``C_j`` between each template link frame and the robot's joint frame is measured at nominal, and
each joint's origin and axis are rewritten as ``C_{j-1}^-1 G_j C_j`` and ``C_j^T z`` from the
calibrated fixed transform ``G_j``. Lengths are metres in the URDF (its convention), full
precision (``repr``), so the flange agrees to well below 1e-6 mm.

The geometry exported is the model file's ``export_geometry``: a geometric method's own; for a
method whose correction is not geometric, the better on the training rows of a geometry fitted to
the whole model's predictions and lm's (:mod:`calib_core.use.export_geometry`). Then every export says
which it holds, its test RMSE beside the method's and lm's, and what it leaves out (for ``phys``,
and an ensemble with it, the gravity compliance and joint-angle harmonics: joint-angle corrections
dq(q) that no URDF or DH table holds). A file written before the export geometry was stored
exports its geometric part, as then.
"""
from __future__ import annotations

import csv
import io
import json
import re
import xml.etree.ElementTree as ET

import numpy as np

from calib_core.models.frames import make_frames, matrix_to_abc
from calib_core.use.model_file import CalibratedModel, ModelFileError, each_once
from calib_core.models.parameters import to_display

FORMATS = ("urdf", "dh-csv", "json")


def _rot(axis: int, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    T[i, i], T[j, j], T[j, i], T[i, j] = c, c, s, -s
    return T


def _trans(axis: int, value: float) -> np.ndarray:
    T = np.eye(4)
    T[axis, 3] = value
    return T


def joint_transforms(chain, kin: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """Fixed transforms ``G_j`` (4x4, mm) before each joint's rotation about its local z, and
    the flange's fixed transform after the last joint: FK = G_1 Rz(q1) G_2 Rz(q2) ... G_flange;
    ``kin`` (n_kin,) mm and rad of the robot's ``chain``."""
    fixed, origins = np.eye(4), []
    for p_index, joint, kind, axis in chain.steps:
        value = kin[p_index]
        if joint >= 0:
            origins.append(fixed @ _rot(2, value))
            fixed = np.eye(4)
        else:
            fixed = fixed @ (_rot(axis, value) if kind == "R" else _trans(axis, value))
    return origins, fixed


def exported_parts(model: CalibratedModel) -> tuple[np.ndarray, np.ndarray]:
    """Kinematics (n_kin,) mm/rad and tool (3,) mm of the geometry an export holds
    (``model.export_geometry``: see :mod:`calib_core.use.export_geometry`)."""
    g = model.export_geometry
    return g.values[:g.n_kin].copy(), g.values[g.n_kin:g.n_kin + 3].copy()


def exported_tool_frames(model: CalibratedModel) -> list[tuple[str, np.ndarray]]:
    """``(link name, frame (4, 4) mm in the flange frame)`` of each tool link of the export geometry:
    ``armcal_tool`` (a pose model's with its tool frame's orientation), or per target of a
    multi-target model ``armcal_target_NAME`` (unique names)."""
    g = model.export_geometry
    if g.targets is None:
        return [("armcal_tool", make_frames(g.tool_rotation, g.tools[0]))]
    out, used = [], set()
    for name, point in zip(g.targets, g.tools):
        link = "armcal_target_" + re.sub(r"[^A-Za-z0-9_-]", "_", name)
        while link in used:
            link += "_"
        used.add(link)
        out.append((link, make_frames(np.eye(3), point)))
    return out


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw with ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:          # gimbal lock: put it all in yaw
        return 0.0, pitch, float(np.arctan2(-R[0, 1], R[1, 1]))
    return float(np.arctan2(R[2, 1], R[2, 2])), pitch, float(np.arctan2(R[1, 0], R[0, 0]))


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    for old in parent.findall("origin"):
        parent.remove(old)
    el = ET.SubElement(parent, "origin")
    el.set("xyz", " ".join(repr(float(v) / 1000.0) for v in T[:3, 3]))
    el.set("rpy", " ".join(repr(v) for v in rpy(T[:3, :3])))


def _fixed_joint(root, name, parent, child, T):
    ET.SubElement(root, "link", name=child)
    joint = ET.SubElement(root, "joint", name=name, type="fixed")
    _origin(joint, T)
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)


def _urdf_transform(el: ET.Element | None) -> np.ndarray:
    """4x4 (mm) of a URDF ``<origin>`` element (metres, rpy)."""
    T = np.eye(4)
    if el is None:
        return T
    xyz = [float(v) * 1000.0 for v in el.get("xyz", "0 0 0").split()]
    r, p, y = [float(v) for v in el.get("rpy", "0 0 0").split()]
    T[:3, :3] = (_rot(2, y) @ _rot(1, p) @ _rot(0, r))[:3, :3]
    T[:3, 3] = xyz
    return T


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return T


def template_chain(root: ET.Element, n_joints: int) -> list[ET.Element]:
    """The template's moving joints from its root link to the tip, in order (n_joints of them)."""
    joints = root.findall("joint")
    children = {j.find("child").get("link") for j in joints}
    roots = [link.get("name") for link in root.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ModelFileError(f"template URDF: expected one root link, found {roots}")
    chain, link = [], roots[0]
    while len(chain) < n_joints:
        below = [j for j in joints if j.find("parent").get("link") == link]
        moving = [j for j in below if j.get("type") in ("revolute", "continuous")]
        if len(moving) > 1:
            raise ModelFileError(f"template URDF: link {link!r} has {len(moving)} moving joints; "
                                 f"expected a serial chain")
        if moving:
            chain.append(moving[0])
            step = moving[0]
        elif len(below) == 1 and below[0].get("type") == "fixed" and chain:
            raise ModelFileError(f"template URDF: fixed joint {below[0].get('name')!r} sits between the "
                                 f"moving joints; expected {n_joints} revolute joints in a row")
        else:
            break
        link = step.find("child").get("link")
    if len(chain) != n_joints:
        raise ModelFileError(f"template URDF: found {len(chain)} revolute joints from {roots[0]!r}, "
                             f"the robot has {n_joints}")
    return chain


def _template_frames(chain, q):
    """Template link frames after each joint (4x4, mm) at joints q (nj,)."""
    T, frames = np.eye(4), []
    for joint, angle in zip(chain, q):
        axis = np.array([float(v) for v in (joint.find("axis").get("xyz") if joint.find("axis") is not None
                                            else "1 0 0").split()])
        T = T @ _urdf_transform(joint.find("origin")) @ _axis_rotation(axis, angle)
        frames.append(T)
    return frames


def _model_frames(origins, q):
    T, frames = np.eye(4), []
    for G, angle in zip(origins, q):
        T = T @ G @ _rot(2, angle)
        frames.append(T)
    return frames


def _nominal_offsets(model: CalibratedModel, chain) -> list[np.ndarray]:
    """C_j with template frame = robot joint frame @ C_j, checked at random poses (1e-6 mm/rad)."""
    origins, _ = joint_transforms(model.geometry.chain, model.geometry.params.nominal[:model.geometry.n_kin])
    zero = np.zeros(len(chain))
    offsets = [np.linalg.inv(F) @ L for F, L in zip(_model_frames(origins, zero), _template_frames(chain, zero))]
    rng = np.random.default_rng(0)
    for q in rng.uniform(-2.0, 2.0, size=(5, len(chain))):
        for j, (F, L, C) in enumerate(zip(_model_frames(origins, q), _template_frames(chain, q), offsets)):
            gap = np.abs(F @ C - L)
            if gap[:3, 3].max() > 1e-3 or gap[:3, :3].max() > 1e-6:
                raise ModelFileError(
                    f"template URDF: joint {chain[j].get('name')!r} does not match {model.robot.key}'s nominal "
                    f"kinematics ({gap[:3, 3].max():.3g} mm apart at another pose): wrong zero, axis or sign")
    return offsets


def _mm(value) -> str:
    return "n/a" if value is None else f"{value:.4f} mm"


def export_summary(model: CalibratedModel) -> dict:
    """Which geometry the URDF and DH table hold and what it scores (mm):
    ``{"source", "note", "test_rmse": {"export", "method", "lm"}, "train_rmse": {...}, "left_out"}``.

    ``source`` is 'method' (a geometric method: its own geometry, no note), 'fitted' or 'lm' (see
    :mod:`calib_core.use.export_geometry`), or 'geometric part' for a file written before the export
    geometry was stored (the method's geometric part, as then).
    """
    algorithm = model.document.get("algorithm")
    full = model.metrics.get("after", {}).get("test", {}).get("rmse")
    if model.is_geometric:
        return {"source": "method", "note": None, "test_rmse": {"export": full, "method": full, "lm": None},
                "train_rmse": None, "left_out": []}
    left_out = [f"{b['name']} ({b['type']}): {b['corrects']}" for b in model.non_geometric]
    joints = ("The joint-angle terms depend on the joint angles, so no URDF joint origin or DH row can "
              "hold them: a controller applies them by adding dq(q) to the commanded angles, from the "
              "named terms (joint, function, value, std) in the ArmCal JSON model. "
              if any(b["type"] == "joint_errors" for b in model.non_geometric) else "")
    stored = model.document.get("export_geometry")
    if stored is None:
        geo = model.metrics.get("geometric", {}).get("test", {}).get("rmse")
        note = (f"This export holds the calibrated geometry only. Left out: {each_once(left_out)}. {joints}"
                f"Test RMSE of the geometric part alone: {_mm(geo)} (the whole {algorithm} model: {_mm(full)}). "
                f"The ArmCal JSON model keeps everything.")
        return {"source": "geometric part", "note": note, "test_rmse": {"export": geo, "method": full, "lm": None},
                "train_rmse": None, "left_out": left_out}
    source, scores = stored["source"], stored["candidates"]
    other = "lm" if source == "fitted" else "fitted"
    train = {k: v["train"]["rmse"] for k, v in scores.items()}
    test = {"export": scores[source]["test"]["rmse"], "method": full, "lm": scores["lm"]["test"]["rmse"],
            "fitted": scores["fitted"]["test"]["rmse"]}
    n_train = model.document.get("training", {}).get("n_train")
    fitted_what = (f"the geometry fitted to the whole {algorithm} model's own predictions over its {n_train} "
                   f"training poses and {stored['dense']['n']} poses sampled in the calibrated region")
    what = {"fitted": fitted_what, "lm": "lm's geometry of the training rows"}
    note = (f"This export holds {what[source]}, which is closer to the training rows than {what[other]} "
            f"({_mm(train[source])} against {_mm(train[other])}, the sensor set-up registered on the training "
            f"rows). Test RMSE: this geometry {_mm(test['export'])}, the whole {algorithm} model {_mm(full)}, "
            f"lm's geometry {_mm(test['lm'])}. Left out: {each_once(left_out)}. {joints}"
            f"The ArmCal JSON model keeps everything.")
    return {"source": source, "note": note, "test_rmse": test, "train_rmse": train, "left_out": left_out}


def export_line(model: CalibratedModel) -> str | None:
    """One line on what the URDF and DH table hold, for a terminal (None for a geometric method)."""
    summary = export_summary(model)
    if summary["source"] == "method":
        return None
    t = summary["test_rmse"]
    what = {"fitted": "the geometry fitted to the model's predictions", "lm": "lm's geometry (better on the "
            "training rows than the one fitted to the model's predictions)",
            "geometric part": "the method's geometric part"}[summary["source"]]
    return (f"URDF and DH table hold {what}: test RMSE {_mm(t['export'])} against {_mm(t['method'])} for the whole "
            f"{model.document.get('algorithm')} model and {_mm(t['lm'])} for lm's geometry")


def _comment_text(text: str) -> str:
    """``text`` as the inside of an XML comment, which may not hold ``--``: ``evil---x`` (a robot
    key) becomes ``evil- - -x``."""
    return re.sub(r"-(?=-)", "- ", text)


def to_urdf(model: CalibratedModel, template: str | None = None) -> str:
    """URDF text of the calibrated geometry (see the module docstring)."""
    kin, _ = exported_parts(model)
    origins, flange = joint_transforms(model.geometry.chain, kin)
    note = export_summary(model)["note"]
    if template is None:
        root = ET.Element("robot", name=f"{model.robot.key}_calibrated")
        ET.SubElement(root, "link", name="base_link")
        parent = "base_link"
        for j, G in enumerate(origins):
            child = f"link_{j + 1}"
            ET.SubElement(root, "link", name=child)
            joint = ET.SubElement(root, "joint", name=f"joint_{j + 1}", type="revolute")
            _origin(joint, G)
            ET.SubElement(joint, "parent", link=parent)
            ET.SubElement(joint, "child", link=child)
            ET.SubElement(joint, "axis", xyz="0 0 1")
            lo, hi = model.robot.joint_limits[j]
            ET.SubElement(joint, "limit", lower=repr(float(lo)), upper=repr(float(hi)), effort="0", velocity="0")
            parent = child
        last_offset = np.eye(4)
    else:
        try:
            root = ET.fromstring(template)
        except ET.ParseError as exc:
            raise ModelFileError(f"template URDF: not XML ({exc})") from None
        chain = template_chain(root, model.robot.n_joints)
        C = _nominal_offsets(model, chain)
        for j, (joint, G) in enumerate(zip(chain, origins)):
            before = np.eye(4) if j == 0 else C[j - 1]
            _origin(joint, np.linalg.inv(before) @ G @ C[j])
            axis = joint.find("axis")
            if axis is None:
                axis = ET.SubElement(joint, "axis")
            axis.set("xyz", " ".join(repr(float(v)) for v in C[j][:3, :3].T[:, 2]))
        parent = chain[-1].find("child").get("link")
        last_offset = np.linalg.inv(C[-1])
        root.set("name", f"{root.get('name', 'robot')}_calibrated")
    _fixed_joint(root, "armcal_flange_joint", parent, "armcal_flange", last_offset @ flange)
    tools = exported_tool_frames(model)
    for link, T_tool in tools:
        _fixed_joint(root, f"{link}_joint", "armcal_flange", link, T_tool)
    ET.indent(root)
    what = ("armcal_tool the calibrated tool point." if model.measurement != "pose" and len(tools) == 1 else
            "armcal_tool the calibrated measured frame (position and orientation)." if len(tools) == 1 else
            f"{', '.join(link for link, _ in tools)} the calibrated points of the targets "
            f"{', '.join(model.targets)}.")
    header = (f"Calibrated by ArmCal ({model.document.get('algorithm')}, robot {model.robot.key}, "
              f"{model.measurement} data). Lengths in metres. armcal_flange is the flange, {what}")
    comments = "".join(f"<!-- {_comment_text(c)} -->\n" for c in (header, note) if c)
    return '<?xml version="1.0"?>\n' + comments + ET.tostring(root, encoding="unicode") + "\n"


def to_dh_csv(model: CalibratedModel) -> str:
    """The calibrated DH/MDH table per joint (mm, deg), the setup and any caveat as ``#`` lines."""
    out = io.StringIO()
    summary = export_summary(model)
    kin, tool = exported_parts(model)
    out.write(f"# ArmCal calibrated {model.robot.convention.upper()} table, robot {model.robot.key}, "
              f"method {model.document.get('algorithm')}; lengths mm, angles deg\n")
    g = model.export_geometry
    if g.targets is None:
        out.write(f"# tool_mm (flange frame): {','.join(repr(float(v)) for v in tool)}\n")
    for name, point in zip(g.targets or (), g.tools):
        out.write(f"# tool_mm[{name}] (flange frame): {','.join(repr(float(v)) for v in point)}\n")
    if g.measurement == "pose":
        angles = matrix_to_abc(g.tool_rotation[None])[0]
        out.write(f"# tool_rotation_deg (rx,ry,rz, XYZ fixed axes, flange frame): "
                  f"{','.join(repr(float(v)) for v in angles)}\n")
    if summary["note"]:
        out.write(f"# geometry: {summary['source']}\n")
        out.write("# test_rmse_mm: " + ", ".join(f"{k} {_mm(v)}" for k, v in summary["test_rmse"].items()) + "\n")
        out.write(f"# {summary['note']}\n")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["joint", "a_mm", "d_mm", "theta_offset_deg", "alpha_deg", "beta_deg"])
    names = model.geometry.params.names
    values = kin
    for j in range(model.robot.n_joints):
        row = [j + 1]
        for f in ("a", "d", "theta", "alpha", "beta"):
            name = f"{f}{j + 1}"
            if name in names:
                i = names.index(name)
                row.append(repr(float(to_display(values[i], model.geometry.params.units[i])[0])))
            else:
                row.append("")
        writer.writerow(row)
    return out.getvalue()


def export(model: CalibratedModel, fmt: str, template: str | None = None) -> str:
    """Text of the model in ``fmt`` ('urdf', 'dh-csv' or 'json')."""
    if fmt == "urdf":
        return to_urdf(model, template)
    if fmt == "dh-csv":
        return to_dh_csv(model)
    if fmt == "json":
        doc = dict(model.document)
        doc["geometric_export_note"] = export_summary(model)["note"]
        return json.dumps(doc, indent=1)
    raise ValueError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")


__all__ = ["FORMATS", "export", "export_summary", "export_line", "exported_parts", "exported_tool_frames", "to_urdf",
           "to_dh_csv", "joint_transforms", "rpy"]
