"""The flat parameter vector: names, units, groups, nominal values, masks.

One vector holds the kinematic parameters followed by the setup unknowns of
the measurement (tool point, cable anchor and zero offset, or the tracker
frame). Which entries are identified is a boolean mask over it (pybotics
style); :func:`read` takes the identified entries out and :func:`write` puts
them back.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models.robots import RobotModel

# Typical size of an error, per unit kind: GA/PF search box and column scaling.
KINEMATIC_SCALE = {"mm": 1.0, "rad": np.radians(0.25)}
SETUP_SCALE = {"tool": 5.0, "anchor": 10.0, "cable": 10.0, "tracker_rotation": np.radians(0.5),
               "tracker_translation": 5.0, "tool_rotation": np.radians(0.5)}
ANGLE_GROUPS = ("tracker_rotation", "tool_rotation")


@dataclass(frozen=True)
class ParameterSet:
    """Description of the full parameter vector, shape (n,) each.

    Attributes
    ----------
    names : tuple of str
    units : tuple of str
        'mm' or 'rad' (reported in degrees at the edges).
    groups : tuple of str
        'kinematic', 'tool', 'anchor', 'cable', 'tracker_rotation', 'tracker_translation' or
        'tool_rotation' (a pose model's measured frame in the flange frame).
    nominal : ndarray
        Data-sheet values and the user's setup guesses (mm, rad).
    scale : ndarray
        Typical size of each parameter's error (mm, rad).
    fitted : ndarray of bool
        The run's choice of what may be identified.
    """

    names: tuple
    units: tuple
    groups: tuple
    nominal: np.ndarray
    scale: np.ndarray
    fitted: np.ndarray

    def __len__(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def group_mask(self, *groups: str) -> np.ndarray:
        return np.array([g in groups for g in self.groups])


def kinematic_parameters(robot: RobotModel, fitted: bool = True) -> ParameterSet:
    units = tuple(robot.parameter_units)
    n = len(units)
    return ParameterSet(names=tuple(robot.parameter_names), units=units,
                        groups=("kinematic",) * n, nominal=robot.parameter_vector,
                        scale=np.array([KINEMATIC_SCALE[u] for u in units]),
                        fitted=np.full(n, fitted))


def setup_parameters(group_names: dict, values: dict, fitted: dict) -> ParameterSet:
    """Setup unknowns, e.g. ``{"tool": ("tool_x", "tool_y", "tool_z")}`` with values per group."""
    names, units, groups, nominal, scale, fit = [], [], [], [], [], []
    for group, members in group_names.items():
        unit = "rad" if group in ANGLE_GROUPS else "mm"
        names += members
        units += [unit] * len(members)
        groups += [group] * len(members)
        nominal += list(np.atleast_1d(values[group]).astype(float))
        scale += [SETUP_SCALE[group]] * len(members)
        fit += [fitted[group]] * len(members)
    return ParameterSet(tuple(names), tuple(units), tuple(groups), np.array(nominal),
                        np.array(scale), np.array(fit, dtype=bool))


def concat(*sets: ParameterSet) -> ParameterSet:
    return ParameterSet(
        names=sum((s.names for s in sets), ()), units=sum((s.units for s in sets), ()),
        groups=sum((s.groups for s in sets), ()),
        nominal=np.concatenate([s.nominal for s in sets]),
        scale=np.concatenate([s.scale for s in sets]),
        fitted=np.concatenate([s.fitted for s in sets]))


def read(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Identified entries of full vectors: (..., n) -> (..., mask.sum())."""
    return np.asarray(values)[..., mask]


def write(values: np.ndarray, mask: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Full vectors with the identified entries replaced: x (..., k) -> (..., n)."""
    x = np.asarray(x, dtype=float)
    out = np.broadcast_to(values, x.shape[:-1] + values.shape[-1:]).copy()
    out[..., mask] = x
    return out


def to_display(value, unit: str):
    """Internal value (mm, rad) to the edge unit (mm, deg); returns (value, unit)."""
    if unit == "rad":
        return np.degrees(value), "deg"
    return value, unit
