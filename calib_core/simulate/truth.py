"""The truth behind a stored session when it is a simulated one: recognised by its label and its
joints (the simulation run once per preset and seed, cached), and a fit's estimates compared
against it."""
from __future__ import annotations

import re
from functools import lru_cache

import numpy as np

from calib_core.models.kinematics import Chain, forward_tools
from calib_core.models.measurement import euler_zyx, kabsch
from calib_core.simulate.presets import PRESETS
from calib_core.models.robots import RobotModel
from calib_core.simulate.session import SimulationTruth, simulate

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
                     joints: np.ndarray, base2tracker: np.ndarray | None = None) -> dict:
    """Estimates against the truth of a simulated session.

    Parameters
    ----------
    table : list of dict
        Every parameter of the fitted model: ``name``, ``unit`` (mm|deg), ``estimate``,
        ``std``, ``identified`` (the stored model table).
    joints : ndarray, shape (N, nj), rad
        Poses on which the tool points are compared.
    base2tracker : ndarray, shape (3, 3), optional
        The fit's fixed tracker rotation (``model.base2tracker``), to which its ``tracker_r*``
        are relative: when given, the tracker frame is compared too (the true angles re-expressed
        relative to it); without it the tracker rows are left out.

    Returns
    -------
    dict
        ``parameters``: rows ``{name, unit, true, estimate, std, error, z}`` for the
        parameters with the same meaning in both models (the setup unknowns, and the kinematics
        when the truth has the fitted model's convention); ``tool_points``: RMS and max
        distance (mm) over every target between the true tool points and the nominal /
        calibrated geometric model's, after the best rigid alignment of the two base frames
        (the part of the base a sensor cannot see).
    """
    tparams = truth.model.params
    true = {n: (np.degrees(v) if u == "rad" else v) for n, u, v in zip(tparams.names, tparams.units, truth.values)}
    if base2tracker is not None:
        M, _ = truth.model._tracker(truth.model._split(truth.values)[2])
        true.update(zip(("tracker_rx", "tracker_ry", "tracker_rz"), np.degrees(euler_zyx(base2tracker.T @ M))))
    same_family = truth.model.robot.convention == robot.convention and \
        truth.model.robot.parameter_names == robot.parameter_names
    rows = []
    for row in table:
        group = row.get("group", "")
        tracker = group.startswith("tracker") or row["name"].startswith("tracker_")
        if row["name"] not in true or (tracker and base2tracker is None) or \
                (group == "kinematic" and not same_family):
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
    kin_t, tools_t, _ = truth.model._split(truth.values)
    _, p_true = forward_tools(truth.model.chain, kin_t, joints, tools_t)
    tool_names = [n for n in tparams.names if n.startswith("tool_") and n[5] in "xyz"]
    guess = truth.run_spec.setup.tool
    start = np.array(guess if guess is not None else robot.tool, dtype=float)
    tools_before = np.broadcast_to(start, tools_t.shape)
    tools_fit = np.array([by_name.get(n, t) for n, t in zip(tool_names, tools_before.ravel())]).reshape(-1, 3)
    out = {"preset": truth.preset, "seed": truth.seed, "truth_robot": truth.model.robot.key,
           "fitted_robot": robot.key, "kinematics_comparable": bool(same_family), "parameters": rows,
           "tool_points": {}}
    for stage, kin, tools in (("before", robot.parameter_vector, tools_before), ("after", fitted, tools_fit)):
        if kin is None:
            continue
        _, p = forward_tools(chain, kin, joints, tools)
        R, t = kabsch(p_true.reshape(-1, 3), p.reshape(-1, 3))
        d = np.linalg.norm(p.reshape(-1, 3) - (p_true.reshape(-1, 3) @ R.T + t), axis=1)
        out["tool_points"][stage] = {"rmse": float(np.sqrt(np.mean(d ** 2))), "max": float(d.max())}
    return out


def run_z_scores(run, truth: SimulationTruth) -> dict:
    """``{name: (estimate - true) / sd}`` of a :class:`~calib_core.calibrate.CalibrationRun`'s
    parameters on ``truth``'s session, the tracker rotation relative to the run's fixed one."""
    rows = truth_comparison(truth, run.prepared.model.robot, run.parameters(), run.prepared.train.joints,
                            run.prepared.model.base2tracker)["parameters"]
    return {row["name"]: row["z"] for row in rows if row["z"] is not None}
