"""Robot models as data: the shipped JSON files and a validating loader.

A model file is JSON::

    {"key": "irb120", "name": "...", "convention": "dh" | "mdh",
     "units": {"length": "mm" | "m", "angle": "deg" | "rad"},
     "tool": [x, y, z],                       # optional, flange frame
     "alternatives": {"mdh": "irb120_mdh"},   # optional: other shipped files of the same arm
     "joints": [{"a": .., "d": .., "theta": .., "alpha": .., "beta": ..,  # beta optional
                 "limits": [lower, upper]}, ...]}

``theta`` is the joint's angle offset. Standard DH (``dh``) chains
``Rz(theta + q) Tz(d) Tx(a) Rx(alpha) [Ry(beta)]`` per joint; modified DH
(``mdh``, Craig) chains ``Rx(alpha) Tx(a) [Ry(beta)] Rz(theta + q) Tz(d)``.
A joint carries a ``beta`` (Hayati) parameter only when its entry names one.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

JOINT_FIELDS = ("a", "d", "theta", "alpha", "beta")
LENGTH_FIELDS = ("a", "d")
CONVENTIONS = ("dh", "mdh")


class RobotModelError(ValueError):
    """A robot model file that cannot be used; the message names the field."""


@dataclass(frozen=True)
class RobotModel:
    """Nominal kinematics of a serial arm, internally in mm and rad.

    Attributes
    ----------
    key, name : str
    convention : {'dh', 'mdh'}
    nominal : ndarray, shape (n_joints, 5)
        Columns a [mm], d [mm], theta offset [rad], alpha [rad], beta [rad].
    has_beta : ndarray of bool, shape (n_joints,)
    joint_limits : ndarray, shape (n_joints, 2)
        Lower and upper joint limit [rad].
    tool : ndarray, shape (3,)
        Default tool point in the flange frame [mm].
    alternatives : dict
        ``{convention: shipped key}`` of other parameterisations of the same arm with the same
        flange frame (the ensemble fits members on them).
    """

    key: str
    name: str
    convention: str
    nominal: np.ndarray
    has_beta: np.ndarray
    joint_limits: np.ndarray
    tool: np.ndarray = field(default_factory=lambda: np.zeros(3))
    alternatives: dict = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        return self.nominal.shape[0]

    @property
    def parameter_index(self) -> list[tuple[int, str]]:
        """(joint index, field) of each kinematic parameter, in vector order."""
        return [(j, f) for j in range(self.n_joints) for f in JOINT_FIELDS
                if f != "beta" or self.has_beta[j]]

    @property
    def parameter_names(self) -> list[str]:
        """Names like ``a1, d1, theta1, alpha1, ..., beta3``."""
        return [f"{f}{j + 1}" for j, f in self.parameter_index]

    @property
    def parameter_units(self) -> list[str]:
        return ["mm" if f in LENGTH_FIELDS else "rad" for _, f in self.parameter_index]

    @property
    def parameter_vector(self) -> np.ndarray:
        """Flat nominal kinematic vector, shape (n_kin,), mm and rad."""
        return np.array([self.nominal[j, JOINT_FIELDS.index(f)] for j, f in self.parameter_index])

    def to_dict(self) -> dict:
        """The model file's content (mm, deg) that :func:`parse_robot` reads back."""
        joints = []
        for j in range(self.n_joints):
            a, d, theta, alpha, beta = self.nominal[j]
            entry = {"a": a, "d": d, "theta": np.degrees(theta), "alpha": np.degrees(alpha)}
            if self.has_beta[j]:
                entry["beta"] = np.degrees(beta)
            entry["limits"] = np.degrees(self.joint_limits[j]).tolist()
            joints.append({k: float(v) if not isinstance(v, list) else v for k, v in entry.items()})
        out = {"key": self.key, "name": self.name, "convention": self.convention,
               "units": {"length": "mm", "angle": "deg"}, "tool": self.tool.tolist(),
               "joints": joints}
        if self.alternatives:
            out["alternatives"] = dict(self.alternatives)
        return out


def _number(value, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotModelError(f"{where}: expected a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:
        number = float("inf")
    if not np.isfinite(number):
        shown = repr(value) if len(repr(value)) <= 30 else repr(value)[:30] + "..."
        raise RobotModelError(f"{where}: must be a finite number, got {shown}")
    return number


def parse_robot(spec: dict) -> RobotModel:
    """Validate a model dictionary (the JSON file's content) into a RobotModel.

    Raises
    ------
    RobotModelError
        Naming the offending field, e.g. ``joints[2].limits``.
    """
    if not isinstance(spec, dict):
        raise RobotModelError("robot model: expected a JSON object")
    for name in ("key", "convention", "joints"):
        if name not in spec:
            raise RobotModelError(f"robot model: missing field '{name}'")
    key = spec["key"]
    if not isinstance(key, str) or not key.replace("_", "").replace("-", "").isalnum():
        raise RobotModelError(f"key: expected letters, digits, '_' or '-', got {key!r}")
    convention = spec["convention"]
    if convention not in CONVENTIONS:
        raise RobotModelError(f"convention: expected one of {CONVENTIONS}, got {convention!r}")
    units = spec.get("units", {})
    length_scale = {"mm": 1.0, "m": 1000.0}.get(units.get("length", "mm"))
    angle_scale = {"deg": np.pi / 180.0, "rad": 1.0}.get(units.get("angle", "deg"))
    if length_scale is None:
        raise RobotModelError(f"units.length: expected 'mm' or 'm', got {units.get('length')!r}")
    if angle_scale is None:
        raise RobotModelError(f"units.angle: expected 'deg' or 'rad', got {units.get('angle')!r}")
    joints = spec["joints"]
    if not isinstance(joints, list) or not 1 <= len(joints) <= 12:
        raise RobotModelError("joints: expected a list of 1 to 12 joint entries")
    nominal = np.zeros((len(joints), 5))
    has_beta = np.zeros(len(joints), dtype=bool)
    limits = np.zeros((len(joints), 2))
    for j, entry in enumerate(joints):
        where = f"joints[{j}]"
        if not isinstance(entry, dict):
            raise RobotModelError(f"{where}: expected an object")
        unknown = set(entry) - set(JOINT_FIELDS) - {"limits"}
        if unknown:
            raise RobotModelError(f"{where}: unknown field(s) {sorted(unknown)}")
        for i, f in enumerate(JOINT_FIELDS):
            if f == "beta" and f not in entry:
                continue
            if f not in entry:
                raise RobotModelError(f"{where}.{f}: missing")
            scale = length_scale if f in LENGTH_FIELDS else angle_scale
            nominal[j, i] = _number(entry[f], f"{where}.{f}") * scale
        has_beta[j] = "beta" in entry
        lim = entry.get("limits")
        if not isinstance(lim, list) or len(lim) != 2:
            raise RobotModelError(f"{where}.limits: expected [lower, upper]")
        lo, hi = (_number(v, f"{where}.limits") * angle_scale for v in lim)
        if not lo < hi:
            raise RobotModelError(f"{where}.limits: lower {lim[0]} must be below upper {lim[1]}")
        limits[j] = lo, hi
    tool = spec.get("tool", [0.0, 0.0, 0.0])
    if not isinstance(tool, list) or len(tool) != 3:
        raise RobotModelError("tool: expected [x, y, z]")
    tool = np.array([_number(v, "tool") for v in tool]) * length_scale
    alternatives = spec.get("alternatives", {})
    if not isinstance(alternatives, dict) or not all(
            c in CONVENTIONS and isinstance(k, str) and k.replace("_", "").isalnum() for c, k in alternatives.items()):
        raise RobotModelError(f"alternatives: expected {{convention: shipped robot key}}, got {alternatives!r}")
    return RobotModel(key=key, name=str(spec.get("name", key)), convention=convention,
                      nominal=nominal, has_beta=has_beta, joint_limits=limits, tool=tool,
                      alternatives=dict(alternatives))


def list_robots() -> list[str]:
    """Keys of the models shipped with the package."""
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(".json"))


def load_robot(key_or_path: str | Path) -> RobotModel:
    """A shipped model by key (``irb120``) or a user's model file by path."""
    if str(key_or_path) in list_robots():
        text = resources.files(__name__).joinpath(f"{key_or_path}.json").read_text()
        source = str(key_or_path)
    else:
        path = Path(key_or_path)
        if not path.is_file():
            raise RobotModelError(
                f"robot: {str(key_or_path)!r} is neither a shipped model ({', '.join(list_robots())}) "
                "nor a model file")
        text, source = path.read_text(), str(path)
    try:
        spec = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RobotModelError(f"{source}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return parse_robot(spec)
