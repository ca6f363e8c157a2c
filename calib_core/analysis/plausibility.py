"""Is a finished fit believable? Warnings that turn a run into "succeeded with warnings".

A fit can converge to nonsense (a5 = 154 mm on an arm whose data sheet says 0) or not
converge at all; neither may pass as a plain success. :func:`judge` looks at one fitted part
(a calibrator's own parameter vector):

* ``convergence``: the method reported ``success: false`` (iteration limit and the like);
* ``change``: a kinematic parameter moved from the data sheet by more than
  ``max_change_mm`` / ``max_change_deg``, or a setup value the user guessed (tool, anchor)
  moved from the guess by more than ``max_guess_change_mm``;
* ``undetermined``: a parameter's standard deviation exceeds that same limit: the data do not
  pin it within the plausible range.

With several targets or pose data the tool points the run guessed from the data are judged
against their start (the guess, with the setup fitted on nominal kinematics) with
``max_guess_change_mm`` (a tool point that moves that far in the calibration is a wrong target
or a weakly determined direction, not a calibration), and a pose model's tool frame
(``tool_rx..rz``, against its start) may turn by as much as the kinematics may turn the flange:
the joints' count times ``max_change_deg``. The other setup values the run
made up from the data (the tracker frame, a multilaterated anchor, the cable offset) and the
robot file's default tool (the flange, not the tool) are not judged. The limits are
:class:`calib_core.runspec.Checks` (defaults 5 mm, 1 deg, 25 mm).
"""
from __future__ import annotations

import numpy as np

from calib_core.models.measurement import CalibrationModel
from calib_core.models.parameters import to_display
from calib_core.runspec import Checks


def _limit(group: str, unit: str, source: str, checks: Checks, n_joints: int) -> float | None:
    """The allowed change (mm or rad) of one parameter, or None when it is not judged."""
    if group == "kinematic":
        return checks.max_change_mm if unit == "mm" else np.radians(checks.max_change_deg)
    if group in ("tool", "anchor") and source == "guess":
        return checks.max_guess_change_mm
    if group == "tool" and source == "fitted start":
        return checks.max_guess_change_mm
    if group == "tool_rotation":
        return np.radians(n_joints * checks.max_change_deg)
    return None


REFERENCES = {"kinematic": "the data sheet", "guess": "your guess",
              "fitted start": "its start (guessed from the data, the setup fitted on nominal kinematics)"}


def _shown(value: float, unit: str) -> str:
    shown, display_unit = to_display(value, unit)
    return f"{float(shown):.4g} {display_unit}"


def judge(model: CalibrationModel, values: np.ndarray, std: np.ndarray, sources: list[str],
          converged: bool, message: str, checks: Checks = Checks(), label: str = "",
          start: dict | None = None) -> list[dict]:
    """Warnings ``{"check", "name", "message"}`` for one fitted parameter vector.

    Parameters
    ----------
    model : CalibrationModel
        The layout (names, units, groups, nominal values, identified mask) of ``values``.
    values, std : ndarray, shape (n_full,)
        Estimates and standard deviations (mm, rad; NaN sd where the method gives none).
    sources : list of str
        Per parameter 'nominal', 'guess' or 'fitted start' (:func:`calibrate.start_sources`).
    converged, message : bool, str
        The method's ``success`` and ``message``.
    label : str
        Prefix of each message (an ensemble member's name).
    start : dict of str to float, optional
        The run's start values by name (the setup fitted on nominal kinematics): the reference
        of a value guessed from the data ('fitted start'); without, its guess (``nominal``).
    """
    where = f"{label}: " if label else ""
    out = []
    if not converged:
        out.append({"check": "convergence", "name": label or None,
                    "message": f"{where}did not converge ({message})"})
    p = model.params
    for i in np.flatnonzero(model.mask):
        limit = _limit(p.groups[i], p.units[i], sources[i], checks, model.robot.n_joints)
        if limit is None:
            continue
        reference = REFERENCES["kinematic" if p.groups[i] == "kinematic" else sources[i]]
        was = p.nominal[i] if sources[i] != "fitted start" or start is None else start.get(p.names[i], p.nominal[i])
        change, sd = float(values[i] - was), float(std[i])
        if not abs(change) <= limit:
            out.append({"check": "change", "name": p.names[i], "message": (
                f"{where}{p.names[i]} moved {_shown(change, p.units[i])} from {reference} "
                f"({_shown(was, p.units[i])}), beyond the plausible {_shown(limit, p.units[i])}; "
                "check the set-up guesses and the dropped parameters, or fix it")})
        elif np.isfinite(sd) and sd > limit:
            out.append({"check": "undetermined", "name": p.names[i], "message": (
                f"{where}{p.names[i]} has sd {_shown(sd, p.units[i])}, beyond the plausible change "
                f"{_shown(limit, p.units[i])}: the data do not determine it (drop it or measure poses "
                "that do)")})
    return out
