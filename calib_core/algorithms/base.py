"""The estimator contract every calibration method follows (scikit-learn style).

``__init__`` stores options only; ``fit(train, model, sample_weight=None,
progress=None)`` returns ``self`` and sets ``result_`` (and ``model_`` for the
geometric part); ``predict(joints)`` gives measurements of shape (N, dim).
Randomness only comes through ``random_state`` (int or Generator), turned
into a Generator once per ``fit``.

Every method declares ``_parameter_constraints`` (see :mod:`.constraints`) for each
of its public options; :func:`check_options` checks a user's options against them
at the edge (CLI, ``POST /jobs``). Hybrids name their stages in ``stages``
(``{stage: method key}``) and take a stage's option as ``stage__option``, the
one way to reach it; ``_stage_route`` says where each lands in the hybrid.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..blas_threads import single_blas_thread
from ..data import Dataset
from ..measurement import CalibrationModel
from ..region import Region
from .blocks import KinematicBlock, ModelFileError
from .constraints import OptionError, check_options, check_value
from .registry import REGISTRY, calibrator_class

Progress = Callable[[float, str], None]


class NotFittedError(ValueError, AttributeError):
    """A learned attribute (``model_``, ``result_``, ...) read before ``fit``; names the method."""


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


_stop_check: Callable[[], None] | None = None


def set_stop_check(check: Callable[[], None] | None) -> None:
    """Install the process's stop check (the service's worker: cancel and time limit); None removes it."""
    global _stop_check
    _stop_check = check


def check_stop() -> None:
    """Raise (the installed check's exception) when the run must stop; inner loops without a
    progress report call it, so a cancel stops them too. A no-op without a check."""
    if _stop_check is not None:
        _stop_check()


def notify(progress: Progress | None, fraction: float, message: str) -> None:
    if progress is not None:
        progress(float(min(max(fraction, 0.0), 1.0)), message)


def share(progress: Progress | None, lo: float, hi: float, prefix: str) -> Callable | None:
    """The ``progress`` of one part of the work: ``f`` in [0, 1] is reported as ``lo + (hi - lo) f``,
    the message after ``prefix`` (``message`` optional); None without ``progress``."""
    if progress is None:
        return None
    return lambda f, message="": notify(progress, lo + (hi - lo) * f, f"{prefix}{message}")


class Calibrator:
    """Base of all methods; subclasses define ``key``, ``kind``, ``__init__``, ``_fit`` and
    ``_parameter_constraints`` (own public options; a hybrid's ``stage__option`` ones come
    from its stages' methods)."""

    key: str = ""
    kind: str = "geometric"
    stages: dict[str, str] = {}
    # What carries over to another tool point (predict_for_tool): 'full' or 'partial', and how.
    transfer: str = "full"
    transfer_note: str = "the calibrated geometry: the new tool point on the calibrated kinematics"

    @classmethod
    def _option_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    @classmethod
    def _stage_route(cls, stage: str, option: str):
        """Where ``stage__option`` lands: an own option's name (str), or ``(dict option, key)``
        for a stage that takes its options as one dict; None: not reachable."""
        return None

    @classmethod
    def _routes(cls) -> dict[str, object]:
        """``{"stage__option": route}`` for every stage option this hybrid exposes."""
        own = set(cls._option_names())
        out = {}
        for stage, key in cls.stages.items():
            for option in calibrator_class(key).option_names():
                route = cls._stage_route(stage, option)
                if (isinstance(route, str) and route in own) or isinstance(route, tuple):
                    out[f"{stage}__{option}"] = route
        return out

    @classmethod
    def option_names(cls) -> list[str]:
        """The public options (``random_state`` is the run's seed; stage options as ``stage__option``)."""
        routes = cls._routes()
        routed = {r if isinstance(r, str) else r[0] for r in routes.values()}
        return [n for n in cls._option_names() if n != "random_state" and n not in routed] + list(routes)

    @classmethod
    def option_constraints(cls) -> dict[str, list]:
        """``{public option: [constraint, ...]}``; an option without a declared constraint is absent."""
        own = getattr(cls, "_parameter_constraints", {})
        out = {n: own[n] for n in cls.option_names() if n in own}
        for name in cls._routes():
            stage, option = name.split("__", 1)
            stage_constraints = calibrator_class(cls.stages[stage]).option_constraints()
            if option in stage_constraints:
                out[name] = stage_constraints[option]
        return out

    @classmethod
    def option_defaults(cls) -> dict:
        """``{public option: default}`` (a stage option's default is the hybrid's, else its method's)."""
        sig = inspect.signature(cls.__init__).parameters
        out = {}
        for name in cls.option_names():
            if "__" not in name:
                out[name] = sig[name].default
                continue
            route = cls._routes()[name]
            stage, option = name.split("__", 1)
            out[name] = sig[route].default if isinstance(route, str) else \
                calibrator_class(cls.stages[stage]).option_defaults()[option]
        return out

    def get_params(self) -> dict:
        """Options as given to ``__init__`` (JSON-able for the scalar ones)."""
        return {name: getattr(self, name) for name in self._option_names()}

    def set_params(self, **options) -> "Calibrator":
        """Set options by ``__init__`` name or, for a stage of a hybrid, ``stage__option``."""
        routes = self._routes()
        unknown = set(options) - set(self._option_names()) - set(routes)
        if unknown:
            raise ValueError(f"{self.key}: unknown option(s) {sorted(unknown)}; "
                             f"known: {self.option_names()}")
        for k, v in options.items():
            route = routes.get(k, k)
            if isinstance(route, tuple):
                attr, option = route
                setattr(self, attr, {**(getattr(self, attr) or {}), option: v})
            else:
                setattr(self, route, v)
        return self

    def __getattr__(self, name: str):
        # only reached when normal lookup fails: a learned attribute before fit
        if name.endswith("_") and not name.startswith("_"):
            raise NotFittedError(f"{type(self).key or type(self).__name__}: not fitted yet ({name} is "
                                 f"learned by fit); call fit(train, model) before predict")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _validate_params(self) -> None:
        """OptionError naming the option when a value breaks the declared constraints.

        The same check as at the edge (:func:`check_options`), run by ``fit`` so that a
        calibrator built in Python with ``n_passes=0`` or ``max_iter="many"`` fails before any
        work. Classes outside the registry (internal stages) declare no constraints and skip it.
        """
        cls = type(self)
        if REGISTRY.get(cls.key, (None, None))[1] != cls.__name__:
            return
        routes = cls._routes()
        values = {}
        for name in cls.option_names():
            route = routes.get(name, name)
            if isinstance(route, tuple):
                attr, option = route
                given = getattr(self, attr) or {}
                if option not in given:
                    continue
                values[name] = given[option]
            else:
                values[name] = getattr(self, route)
        check_options(cls, values)

    def fit(self, train: Dataset, model: CalibrationModel, sample_weight=None,
            progress: Progress | None = None) -> "Calibrator":
        """Fit on the training set; ``model`` holds the start point and the identified mask.

        Raises OptionError (naming the option) when an option breaks its declared constraint.
        """
        self._validate_params()
        weight = check_sample_weight(sample_weight, len(train))
        rng = check_random_state(self.random_state)
        start = time.perf_counter()
        notify(progress, 0.0, f"{self.key}: start")
        self.region_ = Region.fit(train.joints[weight > 0])
        with single_blas_thread():
            self._fit(train, model, weight, rng, progress)
            self.result_.fit_seconds = time.perf_counter() - start
            self.result_.options = self.get_params()
            self.result_.residuals = train.measurements - self.predict(train.joints)
        notify(progress, 1.0, f"{self.key}: done")
        return self

    def _fit(self, train, model, weight, rng, progress) -> None:
        raise NotImplementedError

    def predict(self, joints: np.ndarray) -> np.ndarray:
        """Predicted measurements (N, dim) for joints (N, nj) rad (the :meth:`predictor`'s)."""
        return self.predictor().predict(np.asarray(joints, dtype=float))

    def predict_for_tool(self, joints: np.ndarray, tool) -> np.ndarray:
        """Measurements (N, dim) of another tool point ``tool`` (3,) mm in the flange frame, same
        sensor set-up, from what transfers (:attr:`transfer_note`); joints (N, nj) rad."""
        return self.predictor().predict_for_tool(np.asarray(joints, dtype=float), tool)

    def predictor(self):
        """The fitted prediction as a block object (:mod:`.blocks`: ``predict``, ``to_block``, ...):
        the calibrated geometry, :class:`KinematicBlock`; a method that predicts otherwise gives
        its own. ModelFileError (naming the method) for one that overrides ``predict`` only."""
        if type(self).predict is not Calibrator.predict:
            raise ModelFileError(f"{self.key or type(self).__name__}: no model-file block for "
                                 f"{type(self).__name__}; its prediction cannot be saved")
        return KinematicBlock(self.model_)

    def model_block(self, encode) -> dict:
        """The saved form of the fitted prediction (``predictor().to_block()``); ``encode`` encodes
        a nested fitted method, for a block a method composes itself."""
        return self.predictor().to_block()

    def _geometric_result(self, model: CalibrationModel, std: np.ndarray | None = None, **info):
        full_std = np.full(len(model.values), np.nan)
        if std is not None:
            full_std[model.mask] = std
        self.model_ = model
        self.result_ = CalibrationResult(algorithm=self.key, kind=self.kind, values=model.values.copy(),
                                         std=full_std, residuals=np.empty((0, model.dim)), **info)
