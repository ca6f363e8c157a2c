"""The ensemble's predictions and their saved forms: members combined by weights (``stack``) or
by a weighted median (``weighted_median``), a member on another parameterisation of the arm
(``robot_model``) and a joint-error network at joints another member corrected
(``shifted_joints``). Members are blocks (:mod:`.blocks`); joints (N, nj) rad, measurements
(N, dim) mm.
"""
from __future__ import annotations

import numpy as np

from calib_core.models.measurement import CalibrationModel
from calib_core.methods.blocks import (Context, ModelFileError, layout, load_block, read_array, read_field,
    register_block)


def weighted_median(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Median over axis 0 of values (T, ...) with weights (T,) >= 0, sum > 0."""
    order = np.argsort(values, axis=0)
    sorted_values = np.take_along_axis(values, order, axis=0)
    cum = np.cumsum(weights[order], axis=0)
    pick = np.argmax(cum >= 0.5 * cum[-1], axis=0)
    return np.take_along_axis(sorted_values, pick[None], axis=0)[0]


@register_block("weighted_median")
class WeightedMedianBlock:
    """Per coordinate, the median of the members' predictions weighted by their ``votes`` (T,)."""

    transfer = "each member by its own rule"

    def __init__(self, members: list, votes: np.ndarray, name: str = "weighted median"):
        self.members, self.votes, self.name = members, votes, name

    def to_block(self) -> dict:
        return {"type": "weighted_median", "name": self.name, "members": [m.to_block() for m in self.members],
                "votes": self.votes}

    @classmethod
    def from_dict(cls, d, ctx, where):
        members = [load_block(m, ctx, f"{where}.members[{i}]")
                   for i, m in enumerate(read_field(d, "members", where))]
        votes = read_array(read_field(d, "votes", where), f"{where}.votes", (len(members),))
        if not members or votes.sum() <= 0 or np.any(votes < 0):
            raise ModelFileError(f"{where}.votes: expected non-negative votes with a positive sum")
        return cls(members, votes, d.get("name", "weighted median"))

    def predict(self, joints):
        return weighted_median(np.stack([m.predict(joints) for m in self.members]), self.votes)

    def predict_for_tool(self, joints, tool):
        return weighted_median(np.stack([m.predict_for_tool(joints, tool) for m in self.members]), self.votes)

    def blocks(self):
        return [self] + [b for m in self.members for b in m.blocks()]


@register_block("stack")
class StackBlock:
    """``sum_m weight_m member_m(q)``: the members' predictions combined with convex weights.

    ``members`` are blocks with ``names``, ``weights`` (M,) and out-of-fold RMSEs ``oof_rmse``
    (M,) mm; ``left_out`` names the members of weight 0; ``combine`` 'stack' or 'select'.
    """

    transfer = "each member by its own rule, with the same weights"

    def __init__(self, members: list, weights: np.ndarray, names: list[str], combine: str, name: str,
                 oof_rmse=None, left_out=()):
        self.members, self.weights, self.names, self.combine, self.name = members, weights, names, combine, name
        self.oof_rmse, self.left_out = oof_rmse, list(left_out)

    def to_block(self) -> dict:
        return {"type": "stack", "name": self.name, "combine": self.combine,
                "members": [{"name": n, "weight": float(w), "oof_rmse": float(e), "block": m.to_block()}
                            for n, w, e, m in zip(self.names, self.weights, self.oof_rmse, self.members)],
                "left_out": self.left_out}

    @classmethod
    def from_dict(cls, d, ctx, where):
        items = read_field(d, "members", where)
        if not isinstance(items, list) or not items:
            raise ModelFileError(f"{where}.members: expected a non-empty list of members")
        members = [load_block(read_field(m, "block", f"{where}.members[{i}]"), ctx, f"{where}.members[{i}].block")
                   for i, m in enumerate(items)]
        weights = read_array([read_field(m, "weight", f"{where}.members[{i}]") for i, m in enumerate(items)],
                             f"{where}.members[].weight")
        if np.any(weights < 0) or weights.sum() <= 0:
            raise ModelFileError(f"{where}.members[].weight: expected non-negative weights with a positive sum")
        return cls(members, weights, [str(m.get("name", i)) for i, m in enumerate(items)],
                   d.get("combine", "stack"), d.get("name", "stack"), [m.get("oof_rmse") for m in items],
                   d.get("left_out", []))

    @property
    def description(self) -> str:
        if self.combine == "select":
            return f"the member chosen by cross-validation ({', '.join(self.names)})"
        count = len(self.members)
        return (f"the prediction is a weighted sum of {count} member{'' if count == 1 else 's'} "
                f"({', '.join(f'{n} {w:.2f}' for n, w in zip(self.names, self.weights))})")

    def predict(self, joints):
        return np.tensordot(self.weights, np.stack([m.predict(joints) for m in self.members]), axes=1)

    def predict_for_tool(self, joints, tool):
        return np.tensordot(self.weights, np.stack([m.predict_for_tool(joints, tool) for m in self.members]), axes=1)

    def blocks(self):
        return [self] + [b for m in self.members for b in m.blocks()]


@register_block("robot_model")
class RobotModelBlock:
    """A ``block`` on another parameterisation of the same arm (its own ``robot`` and
    ``parameters``, e.g. the modified-DH file of an ensemble member), same set-up and sensor;
    ``model`` is that parameterisation's layout."""

    def __init__(self, block, model: CalibrationModel, name: str):
        self.block, self.model, self.name = block, model, name
        self.transfer = block.transfer if hasattr(block, "transfer") else "moves with the tool"

    def to_block(self) -> dict:
        return {"type": "robot_model", "name": self.name, **self.model.layout(), "block": self.block.to_block()}

    @classmethod
    def from_dict(cls, d, ctx, where):
        template = layout(read_field(d, "robot", where), ctx.template.measurement, read_field(d, "parameters", where),
                          where)
        return cls(load_block(read_field(d, "block", where), Context(template), f"{where}.block"), template,
                   d.get("name", f"on {template.robot.key}"))

    @property
    def description(self) -> str:
        return f"a member on the robot file {self.model.robot.key} (another parameterisation of the same arm)"

    def predict(self, joints):
        return self.block.predict(joints)

    def predict_for_tool(self, joints, tool):
        return self.block.predict_for_tool(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.block.geometry()

    def blocks(self):
        return [self] + self.block.blocks()


@register_block("shifted_joints")
class ShiftedJointsBlock:
    """The ``network`` block at ``q + dq(q)``, dq from the ``shift`` block's joint errors (em's bp
    on the joints phys corrected), plus the shift block's tool tilt where it has one."""

    description = "a joint-error network acts at the joint angles the physical terms corrected"
    transfer = "its joint-angle corrections move with the tool"

    def __init__(self, shift, network, name: str = "bp network on phys-corrected joints"):
        self.shift, self.network, self.name = shift, network, name

    def to_block(self) -> dict:
        return {"type": "shifted_joints", "name": self.name, "joint_errors": self.shift.to_block(),
                "network": self.network.to_block()}

    @classmethod
    def from_dict(cls, d, ctx, where):
        shift = load_block(read_field(d, "joint_errors", where), ctx, f"{where}.joint_errors")
        if not hasattr(shift, "joint_errors"):
            raise ModelFileError(f"{where}.joint_errors: a {shift.type_name} block gives no joint errors")
        return cls(shift, load_block(read_field(d, "network", where), ctx, f"{where}.network"),
                   d.get("name", "shifted joints"))

    def _tilt(self, joints, tool=None):
        """The shift block's tool tilt (N, dim) mm (``phys``'s, on several targets), 0 without one."""
        tilt = getattr(self.shift, "tilt_offset", None)
        return 0.0 if tilt is None else tilt(joints, tool)

    def predict(self, joints):
        return self.network.predict(joints + self.shift.joint_errors(joints)) + self._tilt(joints)

    def predict_for_tool(self, joints, tool):
        return self.network.predict_for_tool(joints + self.shift.joint_errors(joints), tool) + self._tilt(joints, tool)

    def geometry(self) -> CalibrationModel:
        return self.network.geometry()

    def blocks(self):
        return [self] + self.network.blocks() + self.shift.blocks()
