"""The registry of saved-form block types, and what every block reads with.

A method's fitted prediction is a tree of block objects (its *predictor*): each block class
predicts (``predict(joints)``, ``predict_for_tool(joints, tool)``; joints (N, nj) rad,
measurements (N, dim) mm) and owns its saved form next to that code: ``to_block()`` gives the
block's dictionary (``{"type": ..., "name": ..., ...}``, numpy arrays allowed) and the
classmethod ``from_dict(d, ctx, where)`` reads it back (``where`` names the field in errors).
A class registers its type with :func:`register_block`; :func:`load_block` reads any registered
type. The block classes of the methods live beside the methods, which register them when their
module is imported (every method's module is imported when a type is first looked up, so this
module imports none of them); :class:`KinematicBlock`, the plain geometry every other block ends
in, lives here.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from importlib import import_module

import numpy as np

from calib_core.io.dataset import DEFAULT_ORIENTATION_WEIGHT, MEASUREMENT_WIDTH, check_targets
from calib_core.models.measurement import CalibrationModel, build_model
from calib_core.models.robots import RobotModelError, parse_robot
from calib_core.methods.registry import REGISTRY

BLOCKS: dict[str, type] = {}


class ModelFileError(ValueError):
    """A model file that cannot be read or a fitted method that cannot be written; names the field."""


def register_block(type_name: str):
    """Class decorator: ``BLOCKS[type_name] = cls`` and ``cls.type_name = type_name``.

    The class gives ``from_dict(d, ctx, where)`` (classmethod), ``predict(joints)`` and
    ``blocks()`` (itself and its non-geometric parts), and for a method's own block
    ``to_block()``, ``predict_for_tool``, ``geometry()`` and ``transfer``.
    """
    def add(cls):
        BLOCKS[type_name] = cls
        cls.type_name = type_name
        return cls
    return add


def known_blocks() -> dict[str, type]:
    """Every registered block type (every method's module imported)."""
    for module, _, _ in REGISTRY.values():
        import_module(f"{__package__}.{module}")
    return BLOCKS


def load_block(d: dict, ctx: "Context", where: str = "predictor"):
    """The block object of a block dictionary ``d`` (a model file's ``predictor`` or a part of it)."""
    kind = read_field(d, "type", where)
    blocks = known_blocks()
    if kind not in blocks:
        raise ModelFileError(f"{where}.type: unknown block type {kind!r}; this reader knows "
                             f"{', '.join(sorted(blocks))} (a newer ArmCal wrote it?)")
    return blocks[kind].from_dict(d, ctx, where)


@dataclass
class Context:
    """What every block shares: the model layout (robot, measurement, parameters, tracker R0)."""

    template: CalibrationModel

    def model(self, values) -> CalibrationModel:
        values = read_array(values, "values", (len(self.template.values),))
        return self.template.with_values(values)


def read_array(value, where: str, shape: tuple | None = None) -> np.ndarray:
    """``value`` as a finite float array (of ``shape`` when given); ModelFileError naming ``where``."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelFileError(f"{where}: expected an array of numbers") from None
    if shape is not None and a.shape != shape:
        raise ModelFileError(f"{where}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ModelFileError(f"{where}: must be finite numbers")
    return a


def read_field(d: dict, key: str, where: str):
    """``d[key]``; ModelFileError naming the missing field."""
    if not isinstance(d, dict) or key not in d:
        raise ModelFileError(f"{where}: missing field '{key}'")
    return d[key]


def read_ranges(d: dict, ctx: Context, where: str):
    """``(low, high)`` rad (nj,) from a block's optional ``ranges_deg``, or None."""
    value = d.get("ranges_deg")
    if value is None:
        return None
    ranges = np.radians(read_array(value, f"{where}.ranges_deg", (ctx.template.robot.n_joints, 2)))
    if np.any(ranges[:, 0] > ranges[:, 1]):
        raise ModelFileError(f"{where}.ranges_deg: a range's low end is above its high end")
    return ranges[:, 0], ranges[:, 1]


def ranges_deg(ranges) -> list:
    """``(low, high)`` rad (nj,) as a block's ``ranges_deg`` ([[low, high], ...] deg, JSON lists)."""
    return np.degrees(np.column_stack(ranges)).tolist()


def held(ranges, joints: np.ndarray) -> np.ndarray:
    """Joints (N, nj) held within the ranges ``(low, high)`` (unchanged for None)."""
    return joints if ranges is None else np.clip(joints, *ranges)


def layout(robot_dict, measurement, params: dict, where: str = "") -> CalibrationModel:
    """The model layout (robot, measurement, parameter names, nominal values, identified mask,
    fixed tracker rotation, targets and a pose model's orientation weight) of a file's ``robot``,
    ``measurement`` and ``parameters`` fields (a file without ``targets`` has one unnamed target,
    one without ``orientation_weight`` the default weight)."""
    at = f"{where}." if where else ""
    try:
        robot = parse_robot(read_field({"robot": robot_dict} if robot_dict is not None else {}, "robot",
                                       where or "model file"))
    except RobotModelError as exc:
        raise ModelFileError(f"{at}robot: {exc}") from None
    if measurement not in MEASUREMENT_WIDTH:
        raise ModelFileError(f"{at}measurement: expected 'cable', 'position' or 'pose', got {measurement!r}")
    targets, weight = _targets(params, measurement, at), _orientation_weight(params, at)
    width = MEASUREMENT_WIDTH[measurement] * (1 if targets is None else len(targets))
    start = build_model(robot, measurement, np.zeros((1, robot.n_joints)), np.zeros((1, width)),
                        targets=targets, orientation_weight=weight)
    names = list(read_field(params, "names", f"{at}parameters"))
    if names != list(start.params.names):
        raise ModelFileError(f"{at}parameters.names: expected {list(start.params.names)} for {robot.key} "
                             f"({measurement}), got {names}")
    nominal = read_array(read_field(params, "nominal", f"{at}parameters"), f"{at}parameters.nominal",
                         (len(names),))
    mask = np.asarray(read_field(params, "identified", f"{at}parameters"), dtype=bool)
    if mask.shape != (len(names),):
        raise ModelFileError(f"{at}parameters.identified: expected {len(names)} flags")
    R0 = read_array(read_field(params, "base2tracker_fixed", f"{at}parameters"),
                    f"{at}parameters.base2tracker_fixed", (3, 3))
    return replace(start, params=replace(start.params, nominal=nominal), values=nominal.copy(), mask=mask,
                   base2tracker=R0)


def _targets(params: dict, measurement: str, at: str) -> tuple | None:
    """The ``parameters.targets`` names (None: one unnamed target); ModelFileError naming the field."""
    value = params.get("targets") if isinstance(params, dict) else None
    if value is None:
        return None
    if not isinstance(value, (list, tuple)):
        raise ModelFileError(f"{at}parameters.targets: expected a list of target names, got {value!r}")
    try:
        return check_targets(value, measurement)
    except ValueError as exc:
        raise ModelFileError(f"{at}parameters.targets: {exc}") from None


def _orientation_weight(params: dict, at: str) -> float:
    """``parameters.orientation_weight`` (mm per deg; missing: the default); ModelFileError naming it."""
    value = params.get("orientation_weight", DEFAULT_ORIENTATION_WEIGHT) if isinstance(params, dict) else \
        DEFAULT_ORIENTATION_WEIGHT
    weight = float(read_array(value, f"{at}parameters.orientation_weight", ()))
    if weight <= 0:
        raise ModelFileError(f"{at}parameters.orientation_weight: must be a positive number (mm per deg)")
    return weight


@register_block("kinematic")
class KinematicBlock:
    """A geometric model: the measurement model at the stored parameter ``values`` (n_full,)."""

    transfer = "moves with the tool"

    def __init__(self, model: CalibrationModel, name: str = "geometry"):
        self.model, self.name = model, name

    def to_block(self) -> dict:
        return {"type": "kinematic", "name": self.name, "values": self.model.values}

    @classmethod
    def from_dict(cls, d, ctx, where):
        return cls(ctx.model(read_field(d, "values", where)), d.get("name", "geometry"))

    def predict(self, joints):
        return self.model.predict(None, joints)

    def predict_for_tool(self, joints, tool):
        return self.model.with_tool(tool).predict(None, joints)

    def geometry(self) -> CalibrationModel:
        return self.model

    def joint_errors(self, joints):
        """Plain geometry corrects no joint: zeros (N, nj)."""
        return np.zeros_like(joints)

    def blocks(self):
        return []
