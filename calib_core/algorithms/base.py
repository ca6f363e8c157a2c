"""The estimator contract every calibration method follows (scikit-learn style).

``__init__`` stores options only; ``fit(train, model, sample_weight=None,
progress=None)`` returns ``self`` and sets ``result_`` (and ``model_`` for the
geometric part); ``predict(joints)`` gives measurements of shape (N, dim).
Randomness only comes through ``random_state`` (int or Generator), turned
into a Generator once per ``fit``.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..data import Dataset
from ..measurement import CalibrationModel

Progress = Callable[[float, str], None]


@dataclass
class CalibrationResult:
    """What a fit learned, in internal units (mm, rad).

    Attributes
    ----------
    algorithm : str
    kind : {'geometric', 'compensator', 'hybrid', 'ensemble'}
    values : ndarray, shape (n_full,)
        Parameter vector of the final kinematic model.
    std : ndarray, shape (n_full,)
        Standard deviation per parameter; NaN where the method gives none or
        the parameter was not identified.
    residuals : ndarray, shape (N_train, dim)
        Training residuals ``measured - predicted`` of the final predictor.
    """

    algorithm: str
    kind: str
    values: np.ndarray
    std: np.ndarray
    residuals: np.ndarray
    n_iter: int = 0
    history: list = field(default_factory=list)
    fit_seconds: float = 0.0
    success: bool = True
    message: str = ""
    nfev: int = 0
    cost: float = float("nan")
    optimality: float = float("nan")
    options: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)


def check_random_state(random_state) -> np.random.Generator:
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None or isinstance(random_state, (int, np.integer)):
        return np.random.default_rng(random_state)
    raise ValueError(f"random_state: expected an int, None or a numpy Generator, got {random_state!r}")


def check_sample_weight(sample_weight, n: int) -> np.ndarray:
    """Weights (n,) scaled so the non-zero ones average 1; None -> ones."""
    if sample_weight is None:
        return np.ones(n)
    w = np.asarray(sample_weight, dtype=float)
    if w.shape != (n,):
        raise ValueError(f"sample_weight: expected shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("sample_weight: must be finite and non-negative")
    nonzero = w > 0
    if not nonzero.any():
        raise ValueError("sample_weight: all weights are zero")
    return w / w[nonzero].mean()


def weighted_problem(model: CalibrationModel, train: Dataset, weight: np.ndarray):
    """``fun_jac(x) -> (r, J)`` of the weighted residual ``sqrt(w) (pred - y)``.

    Rows of zero weight are left out, so they are exactly as if removed:
    r has shape (N_nonzero * dim,), J (N_nonzero * dim, n).
    """
    keep = weight > 0
    sw = np.sqrt(weight[keep])[:, None]
    joints, y = train.joints[keep], train.measurements[keep]

    def fun_jac(x):
        pred, J = model.jacobian(x, joints)
        r = (sw * (pred - y)).ravel()
        return r, (sw[:, :, None] * J).reshape(len(r), -1)

    return fun_jac


def notify(progress: Progress | None, fraction: float, message: str) -> None:
    if progress is not None:
        progress(float(min(max(fraction, 0.0), 1.0)), message)


class Calibrator:
    """Base of all methods; subclasses define ``key``, ``kind``, ``__init__`` and ``_fit``."""

    key: str = ""
    kind: str = "geometric"

    @classmethod
    def _option_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def get_params(self) -> dict:
        """Options as given to ``__init__`` (JSON-able for the scalar ones)."""
        return {name: getattr(self, name) for name in self._option_names()}

    def set_params(self, **options) -> "Calibrator":
        unknown = set(options) - set(self._option_names())
        if unknown:
            raise ValueError(f"{self.key}: unknown option(s) {sorted(unknown)}; "
                             f"known: {self._option_names()}")
        for k, v in options.items():
            setattr(self, k, v)
        return self

    def fit(self, train: Dataset, model: CalibrationModel, sample_weight=None,
            progress: Progress | None = None) -> "Calibrator":
        """Fit on the training set; ``model`` holds the start point and the identified mask."""
        weight = check_sample_weight(sample_weight, len(train))
        rng = check_random_state(self.random_state)
        start = time.perf_counter()
        notify(progress, 0.0, f"{self.key}: start")
        self._fit(train, model, weight, rng, progress)
        self.result_.fit_seconds = time.perf_counter() - start
        self.result_.options = self.get_params()
        self.result_.residuals = train.measurements - self.predict(train.joints)
        notify(progress, 1.0, f"{self.key}: done")
        return self

    def _fit(self, train, model, weight, rng, progress) -> None:
        raise NotImplementedError

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """Predicted measurements (N, dim) for joints (N, nj) rad."""
        return self.model_.predict(None, np.asarray(joints, dtype=float))

    def _geometric_result(self, model: CalibrationModel, std: np.ndarray | None = None, **info):
        full_std = np.full(len(model.values), np.nan)
        if std is not None:
            full_std[model.mask] = std
        self.model_ = model
        self.result_ = CalibrationResult(algorithm=self.key, kind=self.kind, values=model.values.copy(),
                                         std=full_std, residuals=np.empty((0, model.dim)), **info)
