"""The stacking ensemble's combiner: folds, convex weights, and the discrete super learner.

* :func:`~.inner_validation.cv_folds` and :func:`joint_blocks` cut the training samples into folds: at random,
  or blocked in joint space (k-means clusters of the standardised joint angles, so that a held-out
  fold is a part of the workspace the other folds did not cover and the out-of-fold predictions
  include extrapolation);
* :func:`convex_weights` fits ``a >= 0, sum a = 1`` to out-of-fold predictions;
* :func:`member_prior` is what the stack shrinks towards: equal shares for groups of members whose
  out-of-fold predictions nearly coincide (``ALIKE``), split equally inside a group, so that
  near-copies of one model (lm, ekf, ekf+svm) are not counted as independent opinions;
* :func:`stack_losses` cross-validates the combiner itself over the points (no member refitted):
  per point, the squared error of the convex combination shrunk towards the prior by each
  share of ``SHRINKAGES``;
* :func:`screened` marks the members whose out-of-fold error is within ``SCREEN`` paired standard
  errors of the best member's; only those get fitted weights (a clearly worse member earns a
  fitted weight only by correcting the others' out-of-fold errors, which did not hold on test
  rows), while every member keeps its share of the prior (the geometric members' share is what
  holds the stack when it extrapolates);
* :func:`choose` is the discrete super learner: every member alone and the stack are candidates;
  the stack keeps its shrinkage by the one-standard-error rule, and a member replaces the stack
  when its out-of-fold error is lower by more than ``margin`` paired standard errors.

Losses are per point ``w_i |y_i - p_i|^2`` (mm^2) over the points of non-zero weight.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import nnls

from calib_core.methods.inner_validation import cv_folds
from calib_core.methods.rbf import kmeans

# Shares of the fitted weights the stack may keep (the rest is the prior of member_prior).
SHRINKAGES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
# Members closer than this (RMS difference of their out-of-fold predictions over the RMS error of
# their mean) form one group of the prior.
ALIKE = 0.3
# Paired standard errors of out-of-fold loss beyond the best member's that leave a member out of
# the fitted weights (chosen on the tuning seeds' stored out-of-fold predictions among 1-6).
SCREEN = 2.0


def joint_blocks(joints: np.ndarray, weight: np.ndarray, k: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``k`` folds of the samples with non-zero weight, blocked in joint space.

    The joints (N, nj) rad of those samples are standardised per joint and cut into ``k``
    k-means clusters (seeded from ``rng``); each cluster is a fold. Empty clusters are dropped;
    with fewer than two left the folds are random.
    """
    active = np.flatnonzero(weight > 0)
    if not 2 <= k <= len(active):
        raise ValueError(f"cv_folds: expected 2 <= cv_folds <= {len(active)} (weighted samples), got {k}")
    q = joints[active]
    sd = q.std(axis=0)
    X = (q - q.mean(axis=0)) / np.where(sd > 1e-12, sd, 1.0)
    centres = kmeans(X, np.ones(len(X)), k, rng)
    label = np.argmin(((X[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
    folds = [active[label == c] for c in range(len(centres)) if np.any(label == c)]
    return folds if len(folds) >= 2 else cv_folds(weight, k, rng)


def convex_weights(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``a >= 0, sum a = 1`` minimising ``sum_i w_i |target_i - sum_m a_m P_mi|^2``.

    predictions (M, N, dim), target (N, dim), weight (N,) -> a (M,).
    """
    ref = predictions.mean(axis=0)
    sw = np.sqrt(weight)[:, None]
    D = ((predictions - ref) * sw).reshape(len(predictions), -1).T
    r = ((target - ref) * sw).ravel()
    big = 1e3 * max(float(np.linalg.norm(D)), 1.0)
    A = np.vstack([D, np.full((1, len(predictions)), big)])
    a, _ = nnls(A, np.concatenate([r, [big]]))
    return a / a.sum()


def point_losses(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """``w_i |target_i - P_mi|^2``: (M, N) for predictions (M, N, dim)."""
    return weight * np.sum((target - predictions) ** 2, axis=-1)


def member_groups(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray,
                  alike: float = ALIKE) -> np.ndarray:
    """Group label (M,) of each member: single linkage of the members whose predictions (M, N, dim)
    differ by less than ``alike`` times the RMS error of their mean (weights (N,))."""
    m = len(predictions)
    scale = np.sqrt(np.sum(weight * np.sum((target - predictions.mean(axis=0)) ** 2, axis=-1)))
    diff = np.sqrt(np.einsum("n,abn->ab", weight, np.sum((predictions[:, None] - predictions[None]) ** 2, axis=-1)))
    near = diff <= alike * max(float(scale), 1e-300)
    label = np.full(m, -1)
    for start in range(m):
        if label[start] >= 0:
            continue
        label[start], todo = start, [start]
        while todo:
            j = todo.pop()
            for k in np.flatnonzero(near[j] & (label < 0)):
                label[k] = start
                todo.append(k)
    return np.unique(label, return_inverse=True)[1]


def screened(losses: np.ndarray, screen: float | None = SCREEN) -> np.ndarray:
    """Mask (M,) of the members whose mean loss (rows of ``losses`` (M, N)) exceeds the lowest by at
    most ``screen`` paired standard errors; the best member always stays, ``None`` keeps all."""
    m, n = losses.shape
    if screen is None or m == 1 or n < 2:
        return np.ones(m, dtype=bool)
    best = int(np.argmin(losses.mean(axis=1)))
    d = losses - losses[best]
    keep = d.mean(axis=1) <= screen * d.std(axis=1, ddof=1) / np.sqrt(n)
    keep[best] = True
    return keep


def member_prior(groups: np.ndarray) -> np.ndarray:
    """Prior weights (M,) from group labels (M,): each group an equal share, split equally in it."""
    size = np.bincount(groups)
    return 1.0 / (len(size) * size[groups])


def stack_losses(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray,
                 rng: np.random.Generator, folds: int = 10, prior: np.ndarray | None = None,
                 fit: np.ndarray | None = None) -> np.ndarray:
    """Cross-validated per-point losses (L, N) of the shrunk stack, one row per ``SHRINKAGES``.

    The points (all of non-zero weight) are cut into ``folds`` folds by ``rng``; convex weights
    of the members in ``fit`` (bool (M,), default all) fitted on the other folds, shrunk
    ``lam * a + (1 - lam) * prior`` (equal weights unless given), predict each held-out point.
    """
    m, n = predictions.shape[:2]
    base = np.full(m, 1.0 / m) if prior is None else prior
    lams = np.array(SHRINKAGES)
    loss = np.zeros((len(lams), n))
    for fold in np.array_split(rng.permutation(n), min(folds, n)):
        rest = np.delete(np.arange(n), fold)
        a = fitted_weights(predictions[:, rest], target[rest], weight[rest], fit)
        mix = lams[:, None] * a + (1.0 - lams[:, None]) * base           # (L, M)
        r = target[fold] - np.einsum("lm,mnd->lnd", mix, predictions[:, fold])
        loss[:, fold] = weight[fold] * np.sum(r ** 2, axis=-1)
    return loss


def fitted_weights(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray,
                   fit: np.ndarray | None = None) -> np.ndarray:
    """:func:`convex_weights` (M,) of the members in ``fit`` (bool (M,), default all), zero for the others."""
    if fit is None:
        return convex_weights(predictions, target, weight)
    a = np.zeros(len(predictions))
    a[fit] = convex_weights(predictions[fit], target, weight)
    return a


def one_standard_error(loss: np.ndarray) -> int:
    """Index of the first row (the simplest) of ``loss`` (K, N) whose mean is within one paired
    standard error of the lowest row's."""
    d = loss - loss[int(np.argmin(loss.sum(axis=1)))]
    within = d.mean(axis=1) <= d.std(axis=1, ddof=1) / np.sqrt(loss.shape[1])
    return int(np.argmax(within))


def choose(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray, rng: np.random.Generator,
           margin: float = 1.0, alike_groups: bool = True, screen: float | None = SCREEN) -> dict:
    """The discrete super learner over out-of-fold predictions (M, N, dim) of M members.

    Candidates: the stack (convex weights of the members kept by :func:`screened`, shrunk towards
    :func:`member_prior` of all members by the one-standard-error share; with
    ``alike_groups=False`` towards equal weights per member) and each member alone. The member
    with the lowest mean loss replaces the stack when its paired difference to the stack's
    cross-validated loss is below ``-margin`` standard errors.

    Returns
    -------
    dict
        ``{"weights" (M,), "choice" ('stack' or a member index), "shrinkage", "stack_loss",
        "member_loss" (M,), "difference": {"mean", "se"}, "groups" (M,), "screened" (M,) bool}``
        (mean losses, mm^2; groups as :func:`member_groups`; screened True for a member that may
        get a fitted weight).
    """
    active = np.flatnonzero(weight > 0)
    P, y, w = predictions[:, active], target[active], weight[active]
    m = len(P)
    members = point_losses(P, y, w)
    keep = screened(members, screen) if len(active) >= 4 else np.ones(m, dtype=bool)
    fitted = fitted_weights(P, y, w, keep)
    groups = member_groups(P, y, w) if alike_groups else np.arange(m)
    out = {"member_loss": members.mean(axis=1), "groups": groups, "screened": keep}
    if m == 1 or len(active) < 4:
        return {**out, "weights": fitted, "choice": "stack", "shrinkage": 1.0, "stack_loss": float(members[0].mean()),
                "difference": {"mean": 0.0, "se": 0.0}}
    prior = member_prior(groups)
    losses = stack_losses(P, y, w, rng, prior=prior, fit=keep)
    k = one_standard_error(losses)
    lam = float(SHRINKAGES[k])
    stack = losses[k]
    best = int(np.argmin(members.mean(axis=1)))
    d = members[best] - stack
    se = float(d.std(ddof=1) / np.sqrt(len(d)))
    out.update({"shrinkage": lam, "stack_loss": float(stack.mean()), "difference": {"mean": float(d.mean()), "se": se}})
    if d.mean() < -margin * se:
        return {**out, "weights": np.eye(m)[best], "choice": best}
    return {**out, "weights": lam * fitted + (1.0 - lam) * prior, "choice": "stack"}
