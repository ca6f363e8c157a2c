"""Feature maps of the joint angles for the residual methods: the maps, their weighted
standardiser, and the first-order geometric term ``J(q) scale @ beta`` with its saved form."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib_core.models import parameters as prm
from calib_core.models.measurement import CalibrationModel
from calib_core.methods.blocks import ModelFileError, read_array, read_field

FEATURES = ("angles", "trig", "trig2", "kernel", "kernel_trig")


def joint_features(joints: np.ndarray, kind: str) -> np.ndarray:
    """Feature map of joint angles.

    Parameters
    ----------
    joints : ndarray, shape (N, nj), rad
    kind : str
        ``'angles'``: q (nj); ``'trig'``: sin q, cos q (2 nj); ``'trig2'``: sin q,
        cos q, sin 2q, cos 2q (4 nj); ``'kernel'``: q and the paper's kernel
        products K(q_i, q_j) = q_i q_j for i <= j (nj + nj(nj+1)/2); ``'kernel_trig'``:
        ``'kernel'`` plus sin q, cos q (for nj = 6: 39 features).

    Returns
    -------
    ndarray, shape (N, n_features)
    """
    q = np.asarray(joints, dtype=float)
    if kind == "angles":
        return q.copy()
    if kind in ("trig", "trig2"):
        parts = [np.sin(q), np.cos(q)]
        if kind == "trig2":
            parts += [np.sin(2 * q), np.cos(2 * q)]
        return np.hstack(parts)
    if kind in ("kernel", "kernel_trig"):
        i, j = np.triu_indices(q.shape[1])
        parts = [q, q[:, i] * q[:, j]]
        if kind == "kernel_trig":
            parts += [np.sin(q), np.cos(q)]
        return np.hstack(parts)
    raise ValueError(f"features: expected one of {FEATURES}, got {kind!r}")


@dataclass
class Standardizer:
    """Weighted centring and scaling of features: ``(X - mean) / scale``."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray, weight: np.ndarray) -> "Standardizer":
        w = weight / weight.sum()
        mean = w @ X
        sd = np.sqrt(w @ (X - mean) ** 2)
        return cls(mean, np.where(sd > 1e-12, sd, 1.0))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean) / self.scale


def geometric_basis(model: CalibrationModel, joints: np.ndarray) -> np.ndarray:
    """First-order geometric error basis: ``J(q) * scale``, shape (N, dim, n), mm.

    ``J`` is the model's analytic Jacobian in its identified parameters and
    ``scale`` their typical error sizes, so a residual ``basis @ beta`` with beta
    of order 1 is a typical small change of the geometric parameters.
    """
    return model.jacobian(None, joints)[1] * model.scale



class FirstOrderTerm:
    """The first-order geometric term ``geometric_basis(model, q) @ beta`` (N, dim) mm, 0 without a model.

    Saved as a block's ``basis`` field: ``{"values", "mask"}`` of the model (None without one);
    ``beta`` (m,) is stored with the block's own coefficients.
    """

    def __init__(self, model: CalibrationModel | None, beta: np.ndarray | None):
        self.model, self.beta = model, beta

    def to_block(self) -> dict | None:
        return None if self.model is None else {"values": self.model.values, "mask": self.model.mask}

    @classmethod
    def from_dict(cls, d, ctx, where, beta) -> "FirstOrderTerm":
        """The term of a ``basis`` field ``d`` (None: no term) with coefficients ``beta``."""
        if d is None:
            return cls(None, None)
        mask = np.asarray(read_field(d, "mask", where), dtype=bool)
        if mask.shape != ctx.template.values.shape:
            raise ModelFileError(f"{where}.mask: expected {len(ctx.template.values)} flags")
        model = ctx.model(read_field(d, "values", where)).with_mask(mask)
        return cls(model, read_array(beta, f"{where} coefficients", (int(mask.sum()),)))

    def __call__(self, joints, tool=None):
        """The term (N, dim) mm at the model's tool point, or (``tool`` (3,) mm) at another one:
        (N, 3) of the one-target model ``with_tool(tool)`` under the same parameter change
        (several targets or a pose: the geometry, the first target's tool point change and
        the tracker frame's, as :meth:`CalibrationModel.position_model` keeps them)."""
        if self.model is None:
            return 0.0
        if tool is None:
            return geometric_basis(self.model, joints) @ self.beta
        m = self.model
        change = m.with_values(prm.write(np.zeros_like(m.values), m.mask, m.scale * self.beta))
        moved = m.with_tool(tool)
        return moved.jacobian_full(moved.values, joints)[1] @ change.position_model().values
