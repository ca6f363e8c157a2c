"""Which parameters the data can separate: rank of the column-scaled regressor.

The candidates' Jacobian columns at the start point are scaled to unit norm
and walked in priority order (setup unknowns first, then the kinematic
parameters from base to tip). A column whose least-squares residual on the
columns kept so far is below ``tol`` cannot be told apart from them: it is
dropped, and the reason names the kept parameters it is a combination of.
The tests run on the triangular factor R of ``J = Q R``, which has the same
column dependencies as J at n x n size.

With a ``noise_sd`` (mm) the walk is followed by a noise-tied step that also
drops *near*-degenerate parameters: while some kept parameter's predicted
standard deviation ``noise_sd * sqrt([(J^T J)^-1]_ii)`` exceeds its typical
error size (``params.scale``; the data would then tell less about it than the
data sheet does), the worst one is dropped and its reason gives the figures
and its most correlated partner.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib_core.models.measurement import CalibrationModel, build_model
from calib_core.models.robots import RobotModel

PRIORITY = ("tracker_rotation", "tracker_translation", "anchor", "cable", "tool", "tool_rotation", "kinematic")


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


def _shown(value: float, unit: str) -> str:
    return f"{np.degrees(value):.3g} deg" if unit == "rad" else f"{value:.3g} mm"


def _near_degenerate(R, norms, kept, names, units, scale, noise_sd):
    """Backward elimination of kept columns whose predicted sd exceeds their scale."""
    kept, dropped = list(kept), []
    while len(kept) > 1:
        cov = np.linalg.pinv(R[:, kept].T @ R[:, kept]) / np.outer(norms[kept], norms[kept])
        sd = noise_sd * np.sqrt(np.clip(np.diag(cov), 0, None))
        ratio = sd / scale[kept]
        worst = int(np.argmax(ratio))
        if ratio[worst] <= 1.0:
            break
        corr = cov[worst] / np.sqrt(cov[worst, worst] * np.diag(cov))
        corr[worst] = 0.0
        partner = int(np.argmax(np.abs(corr)))
        i = kept[worst]
        dropped.append({"name": names[i], "reason": (
            f"near-degenerate: at noise {noise_sd:.3g} mm its sd would be {_shown(sd[worst], units[i])}, "
            f"{ratio[worst]:.1f} times its typical error {_shown(scale[i], units[i])}; "
            f"most correlated with {names[kept[partner]]} (r = {corr[partner]:+.3f})")})
        kept.pop(worst)
    return kept, dropped


def analyse(model: CalibrationModel, joints: np.ndarray, tol: float = 1e-6,
            noise_sd: float | None = None) -> IdentifiabilityReport:
    """Reduce the model's candidate mask to an identifiable set.

    Parameters
    ----------
    model : CalibrationModel
        Its ``mask`` holds the candidates; its ``values`` the start point.
    joints : ndarray, shape (N, nj), rad
        Training joints.
    tol : float
        Smallest relative independent part of a unit column that counts.
    noise_sd : float, optional
        Reading noise (mm); also drop near-degenerate parameters (see the module docstring).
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
    if noise_sd is not None:
        if not (np.isfinite(noise_sd) and noise_sd > 0):
            raise ValueError(f"noise_sd: expected a positive number of mm, got {noise_sd!r}")
        kept, near = _near_degenerate(R, norms, kept, names, model.params.units, model.params.scale, float(noise_sd))
        dropped += near
    mask = np.zeros(len(names), dtype=bool)
    mask[kept] = True
    cond = float(np.linalg.cond(R[:, kept])) if kept else float("nan")
    return IdentifiabilityReport(mask=mask, dropped=dropped, condition_number=cond,
                                 rank=len(kept), n_candidates=len(candidates))


def same_setup_model(model: CalibrationModel, robot: RobotModel, joints: np.ndarray) -> CalibrationModel:
    """``model``'s set-up on another parameterisation of the same arm (e.g. its modified DH file).

    The setup values (tool, anchor and cable offset, or the tracker frame) and which of them are
    fitted are copied; the kinematic parameters start at ``robot``'s nominal values, all
    candidates, reduced by :func:`analyse` on ``joints`` (N, nj) rad at ``model.identify_noise``.
    The two files must describe the same flange frame (their nominal kinematics agree).
    """
    n_setup = len(model.values) - model.n_kin
    start = build_model(robot, model.measurement, joints, model.predict(None, joints),
                        tool=dict(zip(model.target_names, model.tools)), targets=model.targets,
                        orientation_weight=model.orientation_weight)
    if len(start.values) - start.n_kin != n_setup:
        raise ValueError(f"{robot.key}: its set-up parameters do not match {model.robot.key}'s")
    values, fitted = start.values.copy(), start.params.fitted.copy()
    values[start.n_kin:] = model.values[model.n_kin:]
    fitted[start.n_kin:] = model.params.fitted[model.n_kin:]
    nominal = start.params.nominal.copy()
    nominal[start.n_kin:] = model.params.nominal[model.n_kin:]
    other = replace(start, params=replace(start.params, nominal=nominal, fitted=fitted), values=values,
                    mask=fitted, base2tracker=model.base2tracker, identify_noise=model.identify_noise)
    report = analyse(other, joints, noise_sd=model.identify_noise)
    return other.with_mask(report.mask)
