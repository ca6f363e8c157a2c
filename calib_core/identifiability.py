"""Which parameters the data can separate: rank of the column-scaled regressor.

The candidates' Jacobian columns at the start point are scaled to unit norm
and walked in priority order (setup unknowns first, then the kinematic
parameters from base to tip). A column whose least-squares residual on the
columns kept so far is below ``tol`` cannot be told apart from them: it is
dropped, and the reason names the kept parameters it is a combination of.
The tests run on the triangular factor R of ``J = Q R``, which has the same
column dependencies as J at n x n size.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .measurement import CalibrationModel

PRIORITY = ("tracker_rotation", "tracker_translation", "anchor", "cable", "tool", "kinematic")


@dataclass
class IdentifiabilityReport:
    """Outcome of :func:`analyse`.

    Attributes
    ----------
    mask : ndarray of bool, shape (n_full,)
        Identified parameters.
    dropped : list of dict
        ``{"name", "reason"}`` per dropped candidate.
    condition_number : float
        Of the column-scaled regressor of the identified parameters.
    rank : int
    n_candidates : int
    """

    mask: np.ndarray
    dropped: list = field(default_factory=list)
    condition_number: float = float("nan")
    rank: int = 0
    n_candidates: int = 0

    def to_dict(self) -> dict:
        return {"rank": self.rank, "n_candidates": self.n_candidates,
                "condition_number": self.condition_number, "dropped": list(self.dropped)}


def _reason(names, coefs) -> str:
    order = np.argsort(-np.abs(coefs))[:3]
    terms = [f"{names[i]} ({coefs[i]:+.2f})" for i in order if abs(coefs[i]) > 1e-3]
    return "not separable from " + ", ".join(terms) if terms else "not separable from the kept parameters"


def analyse(model: CalibrationModel, joints: np.ndarray, tol: float = 1e-6) -> IdentifiabilityReport:
    """Reduce the model's candidate mask to an identifiable set.

    Parameters
    ----------
    model : CalibrationModel
        Its ``mask`` holds the candidates; its ``values`` the start point.
    joints : ndarray, shape (N, nj), rad
        Training joints.
    tol : float
        Smallest relative independent part of a unit column that counts.
    """
    _, J = model.jacobian_full(model.values, joints)
    J = J.reshape(-1, J.shape[-1])
    names, groups = model.params.names, model.params.groups
    candidates = [i for g in PRIORITY for i in np.flatnonzero(model.mask) if groups[i] == g]
    norms = np.linalg.norm(J, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    # Column dependencies of J equal those of R in J = Q R: work in the small R.
    R = np.linalg.qr(J / safe, mode="r")
    kept, dropped = [], []
    for i in candidates:
        if norms[i] <= 1e-12 * max(norms.max(), 1.0):
            dropped.append({"name": names[i], "reason": "has no effect on the measurements"})
            continue
        if kept:
            coefs, *_ = np.linalg.lstsq(R[:, kept], R[:, i], rcond=None)
            independent = np.linalg.norm(R[:, i] - R[:, kept] @ coefs)
        else:
            independent = 1.0
        if independent < tol:
            dropped.append({"name": names[i], "reason": _reason([names[k] for k in kept], coefs)})
            continue
        kept.append(i)
    mask = np.zeros(len(names), dtype=bool)
    mask[kept] = True
    cond = float(np.linalg.cond(R[:, kept])) if kept else float("nan")
    return IdentifiabilityReport(mask=mask, dropped=dropped, condition_number=cond,
                                 rank=len(kept), n_candidates=len(candidates))
