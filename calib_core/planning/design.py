"""Optimal design on regressor rows: the information of poses, D/A criteria, selection, refinement.

``rows`` (m, dim, k) are candidate poses' scaled regressor rows; the information of a set is
``M = M0 + sum_i G_i^T G_i``. :func:`select_poses` picks poses greedily from the candidates and
improves the pick by exchange; :func:`refine_poses` moves the picked poses' joint angles by
projected gradient ascent of the criterion (:func:`criterion_gradient`). The planner that builds
the rows from a robot and a set-up is :mod:`calib_core.planning.optimal_poses`.
"""
from __future__ import annotations

import numpy as np

def information(rows: np.ndarray) -> np.ndarray:
    return np.einsum("kdi,kdj->ij", rows, rows)


def ridge(rows: np.ndarray) -> np.ndarray:
    """A tiny ridge (k, k) that keeps M invertible before k poses are chosen: 1e-9 of a mean pose's information."""
    k = rows.shape[2]
    return 1e-9 * max(np.trace(information(rows)) / len(rows), 1e-12) * np.eye(k)


CRITERIA = ("D", "A")


def criterion_value(M: np.ndarray, criterion: str) -> float:
    """The criterion to maximise: log det M (D) or -trace M^-1 (A)."""
    if criterion == "D":
        sign, value = np.linalg.slogdet(M)
        return value if sign > 0 else -np.inf
    try:
        return -float(np.trace(np.linalg.inv(M)))
    except np.linalg.LinAlgError:
        return -np.inf


def _change(rows: np.ndarray, Minv: np.ndarray, criterion: str, sign: float) -> np.ndarray:
    """Change of the criterion when each candidate's rows are added (sign +1) or removed (-1).

    D: log det(I +- S), S = G M^-1 G^T; A: +- trace((I +- S)^-1 G M^-2 G^T) (the drop of
    trace M^-1), from the Woodbury identity; shape (C,).
    """
    I = np.eye(rows.shape[1])
    GM = np.einsum("cdi,ij->cdj", rows, Minv)
    S = I + sign * np.einsum("cdj,cej->cde", GM, rows)
    if criterion == "D":
        det_sign, value = np.linalg.slogdet(S)
        return np.where(det_sign > 0, value, -np.inf)
    T = np.einsum("cdj,cej->cde", GM, GM)
    det_sign, _ = np.linalg.slogdet(S)
    safe = np.where(det_sign[:, None, None] > 0, S, I)
    value = sign * np.trace(np.linalg.solve(safe, T), axis1=1, axis2=2)
    return np.where(det_sign > 0, value, -np.inf)


def _greedy(rows: np.ndarray, n: int, M0: np.ndarray, first: list, criterion: str) -> list:
    chosen = list(first)
    M = M0 + information(rows[chosen]) if chosen else M0.copy()
    available = np.ones(len(rows), dtype=bool)
    available[chosen] = False
    while len(chosen) < n:
        gain = _change(rows, np.linalg.inv(M), criterion, +1.0)
        gain[~available] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        available[best] = False
        M = M + rows[best].T @ rows[best]
    return chosen


def _exchange(rows: np.ndarray, chosen: list, M0: np.ndarray, max_swaps: int,
              criterion: str) -> tuple[list, int]:
    """DETMAX-style excursions: add the best candidate, drop the cheapest planned pose."""
    chosen = list(chosen)
    M = M0 + information(rows[chosen])
    current = criterion_value(M, criterion)
    swaps = 0
    for _ in range(max_swaps):
        available = np.ones(len(rows), dtype=bool)
        available[chosen] = False
        gain = _change(rows, np.linalg.inv(M), criterion, +1.0)
        gain[~available] = -np.inf
        add = int(np.argmax(gain))
        M_add = M + rows[add].T @ rows[add]
        sel = rows[chosen]
        drop = int(np.argmax(_change(sel, np.linalg.inv(M_add), criterion, -1.0)))
        M_new = M_add - sel[drop].T @ sel[drop]
        new = criterion_value(M_new, criterion)
        if not new > current + 1e-9 * max(abs(current), 1.0):
            break
        chosen[drop] = add
        M, current = M_new, new
        swaps += 1
    return chosen, swaps


def select_poses(rows: np.ndarray, n: int, existing: np.ndarray | None = None, *, criterion: str = "D",
                 prior: np.ndarray | None = None, restarts: int = 4, max_swaps: int = 500,
                 rng: np.random.Generator | None = None) -> tuple[np.ndarray, dict]:
    """Indices of ``n`` candidates that (with ``existing``) maximise the criterion.

    Parameters
    ----------
    rows : ndarray, shape (C, dim, k)
        Candidates' scaled regressor rows.
    existing : ndarray, shape (E, dim, k), optional
        Rows of the poses already measured (kept, counted in the information).
    prior : ndarray, shape (k, k), optional
        Prior information added to it (:meth:`~calib_core.planning.optimal_poses.PlanningRows.prior`).
    criterion : {'D', 'A'}
        D-optimality (log det M, equivalently O1) or A-optimality (trace M^-1: the mean
        squared parameter sd in units of the typical errors).
    restarts : int
        Greedy runs; the first starts from nothing, the others from two random picks.
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion: expected one of {', '.join(CRITERIA)}, got {criterion!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    if n < 1 or n > len(rows):
        raise ValueError(f"n: expected 1 to {len(rows)} new poses, got {n}")
    k = rows.shape[2]
    M_exist = information(existing) if existing is not None and len(existing) else np.zeros((k, k))
    M0 = M_exist + ridge(rows) + (0.0 if prior is None else prior)
    best, best_value = None, -np.inf
    for r in range(max(restarts, 1)):
        first = [] if r == 0 else list(rng.choice(len(rows), size=min(2, n), replace=False))
        chosen = _greedy(rows, n, M0, first, criterion)
        value = criterion_value(M0 + information(rows[chosen]), criterion)
        if value > best_value:
            best, best_value = chosen, value
    greedy_value = best_value
    best, swaps = _exchange(rows, best, M0, max_swaps, criterion)
    final = criterion_value(M0 + information(rows[best]), criterion)
    return np.asarray(best), {"criterion": criterion, "greedy_value": greedy_value, "value": final,
                              "swaps": swaps}


def _criterion_weight(M: np.ndarray, criterion: str) -> np.ndarray:
    """W (k, k) with d criterion = trace(W dM): M^-1 (D, log det M) or M^-2 (A, -trace M^-1)."""
    Minv = np.linalg.inv(M)
    return Minv if criterion == "D" else Minv @ Minv


def criterion_gradient(rows, joints: np.ndarray, M_fixed: np.ndarray, criterion: str = "D",
                       G: np.ndarray | None = None, h: float = 1e-6) -> np.ndarray:
    """d criterion / d joints (n, nj) of the information ``M_fixed + sum_i G_i^T G_i``.

    ``2 trace(W G_i^T dG_i/dq_j)`` with W from :func:`_criterion_weight` and dG/dq by forward
    differences of the rows (one batched call over all n x nj shifted poses); rad^-1.
    """
    Q = np.asarray(joints, dtype=float)
    n, nj = Q.shape
    G = rows(Q) if G is None else G
    W = _criterion_weight(M_fixed + information(G), criterion)
    shifted = (Q[:, None, :] + h * np.eye(nj)).reshape(-1, nj)
    dG = (rows(shifted).reshape(n, nj, *G.shape[1:]) - G[:, None]) / h
    return 2.0 * np.einsum("ndi,ij,nqdj->nq", G, W, dG)


def refine_poses(rows, joints: np.ndarray, M_fixed: np.ndarray, bounds: np.ndarray,
                 is_feasible, criterion: str = "D", iterations: int = 60, step_deg: float = 4.0,
                 h: float = 1e-6) -> tuple[np.ndarray, dict]:
    """Move the planned poses' joint angles continuously uphill in the criterion.

    Projected gradient ascent over all poses at once (:func:`criterion_gradient`): each pose
    moves by at most ``step`` (first ``step_deg``) per joint, its gradient scaled to that,
    clipped to ``bounds``; a pose whose new angles break the floor or cable range stays where
    it is. A step is kept when the criterion grows (then step x1.5), else halved; stops below
    0.01 deg or after ``iterations`` steps. The exchange picks among a finite pool; this takes
    each pick to the nearby local optimum (on the realistic preset, N = 40: log det +2.8).

    Parameters
    ----------
    rows : callable
        ``(m, nj) -> (m, dim, k)`` scaled regressor rows (a :class:`~calib_core.planning.optimal_poses.PlanningRows`).
    joints : ndarray, shape (n, nj), rad
    M_fixed : ndarray, shape (k, k)
        Information of what stays: existing poses, the prior, a ridge.
    bounds : ndarray, shape (2, nj), rad
    is_feasible : callable
        ``(m, nj) -> bool (m,)``: the floor and cable range.
    """
    Q = np.array(joints, dtype=float)
    lo, hi = bounds
    G = rows(Q)
    current = criterion_value(M_fixed + information(G), criterion)
    start, step, kept = current, np.radians(step_deg), 0
    for _ in range(iterations):
        if step < np.radians(0.01):
            break
        grad = criterion_gradient(rows, Q, M_fixed, criterion, G, h)
        scale = np.abs(grad).max(axis=1, keepdims=True)
        trial = np.clip(Q + step * grad / np.where(scale > 0, scale, 1.0), lo, hi)
        moved = is_feasible(trial)
        trial[~moved] = Q[~moved]
        G_trial = rows(trial)
        value = criterion_value(M_fixed + information(G_trial), criterion)
        if value > current:
            Q, G, current, step, kept = trial, G_trial, value, 1.5 * step, kept + 1
        else:
            step *= 0.5
    return Q, {"refined_from": start, "refined_value": current, "refine_steps": kept}
