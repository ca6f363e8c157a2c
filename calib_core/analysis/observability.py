"""How well a set of poses determines the identified parameters.

Everything here works on the *scaled regressor* ``G = J diag(s)``: the
measurement Jacobian (rows: readings, mm; columns: identified parameters)
times each parameter's typical error size ``s`` (:data:`parameters.SETUP_SCALE`,
:data:`parameters.KINEMATIC_SCALE`), so that a column is "mm of reading per
typical error" whatever the parameter's unit. With the singular values
``s_1 >= ... >= s_n`` of ``G`` (m rows):

=====  ===========================  ===============================================
O1     (s_1 ... s_n)^(1/n) / sqrt(m)  D-optimality (Borm & Menq), per reading
O2     s_n / s_1                     inverse condition number
O3     s_n                           minimum singular value (worst direction)
O4     s_n^2 / s_1                   noise amplification index (Nahvi & Hollerbach)
O5     1 / sum(1 / s_i)              (Sun & Hollerbach)
=====  ===========================  ===============================================

The condition number warned about (rule of thumb: above 100) is that of the
unit-norm column scaling at the estimate (``condition_number_unit_columns``);
:mod:`identifiability` reports the same quantity at the start point, before the
fit, where it decides what to drop: the two differ as the linearisation points
do, so every output names which one it shows ("before the fit" / "at the
estimate"). ``condition_number`` here is that of the typical-error scaling. The
correlation matrix of the estimates and the variance inflation factors do not
depend on any column scaling.

``correlation`` is that of independent reading noise of one size, a property of the poses alone.
Given the fit's residuals, :func:`pose_clustered_correlation` gives the correlation the estimates
have when a pose's readings share their error (the several targets or a pose's position and
orientation, moved together by one flange error): the sandwich ``A (sum_i g_i g_i^T) A`` with
``A = (G^T G)^-1`` and ``g_i`` the score of pose i (Huber-White, clustered by pose).
"""
from __future__ import annotations

import re

import numpy as np

from calib_core.blas_threads import single_blas_thread
from calib_core.models.measurement import TOOL_NAMES, CalibrationModel, tool_names

CORRELATION_LIMIT = 0.9
CONDITION_LIMIT = 100.0


def scaled_regressor(model: CalibrationModel, joints: np.ndarray, values: np.ndarray | None = None,
                     mask: np.ndarray | None = None) -> np.ndarray:
    """``J diag(scale)`` of the identified parameters, shape (N * dim, n); mm per typical error."""
    values = model.values if values is None else values
    mask = model.mask if mask is None else mask
    _, J = model.jacobian_full(values, joints)
    return J[:, :, mask].reshape(-1, int(mask.sum())) * model.params.scale[mask]


def _triangular(G: np.ndarray) -> np.ndarray:
    """R of ``G = Q R`` (n, n) for a tall G: same singular values, column norms and G^T G."""
    return np.linalg.qr(G, mode="r") if G.shape[0] > G.shape[1] else G


def indices(G: np.ndarray) -> dict:
    """Observability indices O1-O5 and condition numbers of a regressor ``G`` (m, n)."""
    m, n = G.shape
    if n == 0 or m == 0:
        return {"O1": None, "O2": None, "O3": None, "O4": None, "O5": None,
                "condition_number": None, "condition_number_unit_columns": None, "log_det": None}
    G = _triangular(G)
    s = np.linalg.svd(G, compute_uv=False)
    smin, smax = s[-1], s[0]
    norms = np.linalg.norm(G, axis=0)
    unit = np.linalg.svd(G / np.where(norms > 0, norms, 1.0), compute_uv=False)
    with np.errstate(divide="ignore"):
        logs = np.log(s)
        return {"O1": float(np.exp(logs.mean()) / np.sqrt(m)), "O2": float(smin / smax), "O3": float(smin),
                "O4": float(smin ** 2 / smax), "O5": float(1.0 / np.sum(1.0 / s)) if smin > 0 else 0.0,
                "condition_number": float(smax / smin) if smin > 0 else float("inf"),
                "condition_number_unit_columns": float(unit[0] / unit[-1]) if unit[-1] > 0 else float("inf"),
                "log_det": float(2.0 * logs.sum())}


def correlation(G: np.ndarray) -> np.ndarray:
    """Correlation matrix (n, n) of least-squares estimates with regressor G: from (G^T G)^-1."""
    norms = np.linalg.norm(G, axis=0)
    cov = np.linalg.pinv((G / norms).T @ (G / norms))
    sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return np.clip(cov / np.outer(sd, sd), -1.0, 1.0)


def pose_clustered_correlation(G: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """Correlation matrix (n, n) of least-squares estimates whose errors are shared within a pose.

    G (N, dim, n): the regressor per pose (rows: a pose's readings), residuals (N, dim) mm: the
    fit's residuals at the estimate. Sandwich ``A B A``, ``A = (G^T G)^-1``, ``B = sum_i g_i g_i^T``,
    ``g_i = G_i^T r_i`` (no column scaling matters).
    """
    n = G.shape[-1]
    norms = np.linalg.norm(G.reshape(-1, n), axis=0)
    Gs = G / np.where(norms > 0, norms, 1.0)
    A = np.linalg.pinv(Gs.reshape(-1, n).T @ Gs.reshape(-1, n))
    scores = np.einsum("idn,id->in", Gs, residuals)
    cov = A @ (scores.T @ scores) @ A
    sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    return np.clip(cov / np.outer(sd, sd), -1.0, 1.0)


def variance_inflation(G: np.ndarray) -> np.ndarray:
    """Uncentred variance inflation factors (n,): ``|g_i|^2 [(G^T G)^-1]_ii``.

    The factor by which the other columns inflate an estimate's variance, i.e.
    ``1 / (1 - R_i^2)`` with ``R_i^2`` the share of column i that the others explain.
    """
    norms = np.linalg.norm(G, axis=0)
    Gs = G / norms
    return np.diag(np.linalg.pinv(Gs.T @ Gs)).copy()


def common_condition(G: np.ndarray, common: np.ndarray) -> float:
    """Condition number (unit columns) of the columns ``common`` (bool, n) of a regressor G (m, n)
    once the other columns are projected out: how well the data determine those parameters with
    the others free (the unit-diagonal Schur complement of G^T G, square-rooted)."""
    A, B = G[:, common], G[:, ~common]
    if B.shape[1]:
        Q = np.linalg.qr(B)[0]
        A = A - Q @ (Q.T @ A)
    return indices(A)["condition_number_unit_columns"]


def _joint(name: str) -> int | None:
    match = re.fullmatch(r"(?:a|d|theta|alpha|beta)(\d+)", name)
    return int(match.group(1)) if match else None


SETUP_FIX = {"tool": "fix the tool point to a measured value (--fix-tool)",
             "anchor": "fix the cable exit point to a measured value (--fix-anchor)",
             "cable": "zero the cable sensor and fix its offset (--no-cable-offset)",
             "tracker_rotation": "give the tracker frame from a separate registration",
             "tracker_translation": "give the tracker frame from a separate registration"}


def advice(name_a: str, group_a: str, name_b: str, group_b: str, measurement: str) -> str:
    """What to do about one strongly correlated pair of estimates."""
    steps = []
    joints = sorted({j for j in (_joint(name_a), _joint(name_b)) if j is not None})
    if joints:
        what = ", ".join(f"joint {j}" for j in joints)
        steps.append(f"measure more poses that spread {what} over its range "
                     "(armcal plan --existing suggests them)")
        if any(j >= 4 for j in joints):
            steps.append("use a tool point further off the flange axis")
    for name, group in ((name_a, group_a), (name_b, group_b)):
        if group in SETUP_FIX and SETUP_FIX[group] not in steps:
            steps.append(SETUP_FIX[group])
    if not joints and measurement == "cable":
        steps.append("measure poses with more varied tool orientation and cable direction")
    return "; or ".join(steps)


def diagnose(model: CalibrationModel, joints: np.ndarray, values: np.ndarray | None = None,
             limit: float = CORRELATION_LIMIT, condition_limit: float = CONDITION_LIMIT,
             residuals: np.ndarray | None = None) -> dict:
    """Correlations, variance inflation, indices and warnings for the identified parameters.

    Parameters
    ----------
    model : CalibrationModel
        Its mask is the identified set.
    joints : ndarray, shape (N, nj), rad
        The poses the fit used.
    values : ndarray, shape (n_full,), optional
        Where to linearise (the estimate); default the model's values.
    residuals : ndarray, shape (N, dim), mm, optional
        The fit's residuals on ``joints``: adds ``correlation_pose_clustered``
        (:func:`pose_clustered_correlation`) and each correlated pair's ``r_pose_clustered``.

    Returns
    -------
    dict
        ``names``, ``correlation`` (n x n), ``vif`` (n,), ``indices`` (:func:`indices`),
        ``correlated_pairs`` (``{"a", "b", "r", "advice"}``, |r| > ``limit``, strongest
        first), ``weakest_direction`` (the parameters with the largest share in the
        worst-determined combination), ``warnings`` (plain sentences) and ``targets``
        (:func:`target_comparison`: what the other targets or a pose's orientation buy).
    The linear algebra runs on one BLAS thread (its matrices are small, see
    :mod:`calib_core.blas_threads`).
    """
    with single_blas_thread():
        return _diagnose(model, joints, values, limit, condition_limit, residuals)


def _diagnose(model, joints, values, limit, condition_limit, residuals) -> dict:
    G_rows = scaled_regressor(model, joints, values)
    G = _triangular(G_rows)
    n_rows = len(joints) * model.readings_per_row
    names = model.names
    groups = [g for g, m in zip(model.params.groups, model.mask) if m]
    ix = indices(G)
    ix["O1"] = None if ix["O1"] is None else ix["O1"] * np.sqrt(G.shape[0] / n_rows)   # per reading
    out = {"names": names, "indices": ix, "correlation_limit": limit,
           "condition_limit": condition_limit, "correlation": [], "vif": [], "correlated_pairs": [],
           "weakest_direction": [], "warnings": [], "targets": []}
    if not names:
        return out
    R = correlation(G)
    out["correlation"] = R
    clustered = None
    if residuals is not None:
        clustered = pose_clustered_correlation(G_rows.reshape(len(joints), model.dim, -1),
                                               np.asarray(residuals, dtype=float).reshape(len(joints), model.dim))
        out["correlation_pose_clustered"] = clustered
    out["targets"] = target_comparison(model, joints, values, limit, clustered)
    out["vif"] = variance_inflation(G)
    iu, ju = np.triu_indices(len(names), k=1)
    strong = np.flatnonzero(np.abs(R[iu, ju]) > limit)
    strong = strong[np.argsort(-np.abs(R[iu[strong], ju[strong]]))]
    for k in strong:
        i, j = iu[k], ju[k]
        out["correlated_pairs"].append({"a": names[i], "b": names[j], "r": float(R[i, j]),
                                        "advice": advice(names[i], groups[i], names[j], groups[j],
                                                         model.measurement)})
        if clustered is not None:
            out["correlated_pairs"][-1]["r_pose_clustered"] = float(clustered[i, j])
    norms = np.linalg.norm(G, axis=0)
    _, _, Vt = np.linalg.svd(G / norms, full_matrices=False)
    weak = Vt[-1] ** 2
    order = np.argsort(-weak)
    out["weakest_direction"] = [{"name": names[i], "share": float(weak[i])} for i in order[:4] if weak[i] > 0.05]
    cond = out["indices"]["condition_number_unit_columns"]
    if cond > condition_limit:
        members = ", ".join(d["name"] for d in out["weakest_direction"])
        out["warnings"].append(
            f"condition number at the estimate (unit columns) {cond:,.0f} exceeds {condition_limit:g}: the combination of "
            f"{members} is weakly determined; its estimates follow the noise and the non-geometric "
            "error (see the correlated pairs; --drop-near-degenerate drops such parameters)")
    for pair in out["correlated_pairs"][:5]:
        out["warnings"].append(f"{pair['a']} and {pair['b']} are correlated (r = {pair['r']:+.3f}): "
                               f"{pair['advice']}")
    return out


def _in_full(model: CalibrationModel, target: str | None, name: str) -> str:
    """The name in ``model`` of a parameter ``name`` of its one-target position model of ``target``."""
    if name not in TOOL_NAMES:
        return name
    k = model.target_names.index(target) if target is not None else 0
    return tool_names(model.targets)["tool"][3 * k + TOOL_NAMES.index(name)]


def target_comparison(model: CalibrationModel, joints: np.ndarray, values: np.ndarray | None = None,
                      limit: float = CORRELATION_LIMIT, clustered: np.ndarray | None = None) -> list[dict]:
    """What several targets, or a pose's orientation, buy over one target's positions.

    Per target (a pose: its position only), the one-target position fit of that target's readings
    alone with the parameters this fit identifies (:meth:`CalibrationModel.position_model`: the
    other targets' tool points and the tool frame left out), linearised at the same ``values``
    on the same ``joints`` (N, nj) rad. Empty for one position target and for cable data.

    Returns
    -------
    list of dict
        ``{"alone", "condition_number_unit_columns": {"alone", "joint"}, "condition_number_common":
        {"alone", "joint"}, "pairs", "summary"}``: ``alone`` the target's name (a pose:
        ``"position only"``), the two condition numbers (unit columns) of each fit's own
        parameters, the two of the parameters both fits share beyond the tool points and the tool
        frame (kinematics and tracker frame, :func:`common_condition`; the comparable pair, as the
        joint fit has more tool parameters), ``pairs`` the pairs correlated beyond ``limit`` in the fit alone
        (``{"a", "b", "r_alone", "r"}``, r in this fit, names as in this fit, strongest first;
        with ``clustered``, this fit's pose-clustered correlation matrix (n, n), also
        ``r_pose_clustered``) and ``summary`` a sentence.
    """
    if model.measurement == "cable" or (model.measurement == "position" and model.n_targets == 1):
        return []
    full = model if values is None else model.with_values(values)
    G = _triangular(scaled_regressor(full, joints))
    R, joint_cond = correlation(G), indices(G)["condition_number_unit_columns"]
    index = {n: i for i, n in enumerate(full.names)}
    shared = _shared(full)
    joint_common = common_condition(G, shared)
    pose = full.measurement == "pose"
    out = []
    for target in ((None,) if pose else full.target_names):
        alone = full.position_model(target)
        G_alone = _triangular(scaled_regressor(alone, joints))
        R_alone, cond = correlation(G_alone), indices(G_alone)["condition_number_unit_columns"]
        common = {"alone": common_condition(G_alone, _shared(alone)), "joint": joint_common}
        names = [_in_full(full, target, n) for n in alone.names]
        iu, ju = np.triu_indices(len(names), k=1)
        strong = np.flatnonzero(np.abs(R_alone[iu, ju]) > limit)
        strong = strong[np.argsort(-np.abs(R_alone[iu[strong], ju[strong]]))]
        pairs = [{"a": names[iu[k]], "b": names[ju[k]], "r_alone": float(R_alone[iu[k], ju[k]]),
                  "r": float(R[index[names[iu[k]]], index[names[ju[k]]]])} for k in strong]
        if clustered is not None:
            for pair in pairs:
                pair["r_pose_clustered"] = float(clustered[index[pair["a"]], index[pair["b"]]])
        label = "position only" if pose else target
        what = "the orientation" if pose else f"all {full.n_targets} targets"
        separated = [p for p in pairs if abs(p["r"]) <= limit]
        shown = "; ".join(f"{p['a']}/{p['b']} r {p['r_alone']:+.3f} -> {p['r']:+.3f}"
                          + (f" (pose-clustered {p['r_pose_clustered']:+.3f})" if "r_pose_clustered" in p else "")
                          for p in pairs[:5])
        by_pose = (f", {sum(abs(p['r_pose_clustered']) <= limit for p in pairs)} with a pose's readings sharing "
                   "their error" if clustered is not None else "")
        summary = (f"{label}: condition number (unit columns) {cond:,.0f}, with {what} {joint_cond:,.0f} "
                   f"(of the kinematic and tracker parameters: {common['alone']:,.0f} -> {common['joint']:,.0f}); "
                   + (f"{len(pairs)} pair(s) correlated beyond |r| {limit:g} alone, {len(separated)} separated "
                      f"with {what}{by_pose} ({shown})" if pairs else f"no pair correlated beyond |r| {limit:g} alone"))
        out.append({"alone": label, "condition_number_unit_columns": {"alone": cond, "joint": joint_cond},
                    "condition_number_common": common, "pairs": pairs, "summary": summary})
    return out


def _shared(model: CalibrationModel) -> np.ndarray:
    """Of the identified parameters (bool, n): the ones that are not a tool point or the tool frame."""
    return np.array([g not in ("tool", "tool_rotation") for g, m in zip(model.params.groups, model.mask) if m])
