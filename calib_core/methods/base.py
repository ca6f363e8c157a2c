"""The estimator contract every calibration method follows (scikit-learn style).

``__init__`` stores options only; ``fit(train, model, sample_weight=None,
progress=None)`` returns ``self`` and sets ``result_`` (and ``model_`` for the
geometric part); ``predict(joints)`` gives measurements of shape (N, dim).
Randomness only comes through ``random_state`` (int or Generator), turned
into a Generator once per ``fit``.

Every method declares ``_parameter_constraints`` (see :mod:`.constraints`) for each
of its public options; :func:`check_options` checks a user's options against them
at the edge (CLI, ``POST /jobs``). A hybrid is a nested estimator: each of its stages
(``stages``: ``{stage: method key}``) is an estimator object held in the ``__init__``
option of that name, and a stage's option is ``stage__option`` through deep
``get_params`` / ``set_params`` (scikit-learn's convention). The names hybrids took before
(``ekf_n_passes``, ``geometric_options``, ...) are translated by each hybrid's
``legacy_names`` table, so stored rows and scripts keep working.

``progress(fraction, message)`` is the one callback of a fit; when it also has ``check()``
(the service's job: cancel and time limit), loops that report nothing call it through
:func:`check_stop`; :func:`share` keeps it for a part of the work.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from calib_core.blas_threads import single_blas_thread
from calib_core.io.dataset import Dataset
from calib_core.models.measurement import CalibrationModel
from calib_core.analysis.region import Region
from calib_core.methods.blocks import KinematicBlock, ModelFileError
from calib_core.methods.constraints import OptionError, check_options
from calib_core.methods.registry import REGISTRY, calibrator_class

Progress = Callable[[float, str], None]   # progress(fraction, message); optionally .check()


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


def check_stop(progress: Progress | None) -> None:
    """Raise (``progress.check()``'s exception) when the run must stop; loops that report no
    progress call it, so a cancel stops them too. A no-op for a callback without ``check``."""
    check = getattr(progress, "check", None)
    if check is not None:
        check()


def notify(progress: Progress | None, fraction: float, message: str) -> None:
    if progress is not None:
        progress(float(min(max(fraction, 0.0), 1.0)), message)


@dataclass(frozen=True)
class Share:
    """The progress of one part of the work: ``f`` in [0, 1] is reported to ``progress`` as
    ``lo + (hi - lo) f``, the message after ``prefix``; its ``check`` is ``progress``'s."""

    progress: Progress
    lo: float
    hi: float
    prefix: str = ""

    def __call__(self, fraction: float, message: str = "") -> None:
        notify(self.progress, self.lo + (self.hi - self.lo) * fraction, f"{self.prefix}{message}")

    def check(self) -> None:
        check_stop(self.progress)


@dataclass(frozen=True)
class Silent:
    """A part of the work that reports nothing but stops when ``progress`` says so."""

    progress: Progress | None

    def __call__(self, fraction: float, message: str = "") -> None:
        pass

    def check(self) -> None:
        check_stop(self.progress)


def share(progress: Progress | None, lo: float, hi: float, prefix: str = "") -> Share | None:
    """The :class:`Share` ``[lo, hi]`` of ``progress`` (``message`` optional); None without ``progress``."""
    return None if progress is None else Share(progress, lo, hi, prefix)


class Calibrator:
    """Base of all methods; subclasses define ``key``, ``kind``, ``__init__``, ``_fit`` and
    ``_parameter_constraints`` (own public options; a hybrid's ``stage__option`` ones come
    from its stages' methods).

    A hybrid declares ``stages`` (``{stage: method key}``: the ``__init__`` option holding that
    stage's estimator), ``stage_defaults`` (``{stage: {option: value}}`` where its default stage
    differs from the method's defaults), ``stage_options`` (``{stage: options}`` when only some
    of a stage's options are public; all of them otherwise) and ``legacy_names`` (its option
    names from before nested stages: ``{old name: "stage__option"}``, or ``{old dict option:
    stage}`` for a dict of that stage's options).
    """

    key: str = ""
    kind: str = "geometric"
    stages: dict[str, str] = {}
    stage_defaults: dict[str, dict] = {}
    stage_options: dict[str, tuple] = {}
    legacy_names: dict[str, str] = {}
    # What carries over to another tool point (predict_for_tool): 'full' or 'partial', and how.
    transfer: str = "full"
    transfer_note: str = "the calibrated geometry: the new tool point on the calibrated kinematics"

    @classmethod
    def _option_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    @classmethod
    def default_stage(cls, stage: str) -> "Calibrator":
        """A new estimator of ``stage`` with this hybrid's defaults for it."""
        return calibrator_class(cls.stages[stage])(**cls.stage_defaults.get(stage, {}))

    @classmethod
    def _public_stage_options(cls, stage: str, method) -> list[str]:
        """The options of ``stage`` (an estimator of class ``method``) reachable as ``stage__option``."""
        public = cls.stage_options.get(stage)
        return [n for n in method.option_names() if public is None or n in public]

    @classmethod
    def option_names(cls) -> list[str]:
        """The public options (``random_state`` is the run's seed; stage options as ``stage__option``)."""
        own = [n for n in cls._option_names() if n != "random_state" and n not in cls.stages]
        return own + [f"{stage}__{option}" for stage, key in cls.stages.items()
                      for option in cls._public_stage_options(stage, calibrator_class(key))]

    @classmethod
    def option_constraints(cls) -> dict[str, list]:
        """``{public option: [constraint, ...]}``; an option without a declared constraint is absent."""
        out = dict(getattr(cls, "_parameter_constraints", {}))
        out = {n: out[n] for n in cls.option_names() if n in out}
        for stage, key in cls.stages.items():
            stage_constraints = calibrator_class(key).option_constraints()
            out.update({f"{stage}__{o}": stage_constraints[o] for o in cls._public_stage_options(
                stage, calibrator_class(key)) if o in stage_constraints})
        return out

    @classmethod
    def option_constraints_for(cls, options: dict) -> dict[str, list]:
        """The constraints that check ``options`` (an ensemble's depend on its member list)."""
        return cls.option_constraints()

    @classmethod
    def option_defaults(cls) -> dict:
        """``{public option: default}`` (a stage option's default is its default stage's)."""
        params = cls().get_params()
        return {name: params[name] for name in cls.option_names()}

    def get_params(self, deep: bool = True) -> dict:
        """Options as given to ``__init__`` (JSON-able for the scalar ones); ``deep``: each stage
        as its public ``stage__option`` values instead of the stage's estimator."""
        out = {}
        for name in self._option_names():
            value = getattr(self, name)
            if deep and name in self.stages:
                params = value.get_params()
                out.update({f"{name}__{o}": params[o] for o in self._public_stage_options(name, type(value))})
            else:
                out[name] = value
        return out

    @classmethod
    def translate_legacy(cls, options: dict) -> dict:
        """``{new name: (value, the name the user gave)}``: ``legacy_names`` applied to ``options``."""
        out = {}
        for name, value in options.items():
            new = cls.legacy_names.get(name)
            if new in cls.stages:                 # a dict of that stage's options
                out.update({f"{new}__{k}": (v, f"{name}.{k}") for k, v in (value or {}).items()})
            else:
                out[new or name] = (value, name)
        return out

    def set_params(self, **options) -> "Calibrator":
        """Set options by ``__init__`` name, a stage's estimator by the stage's name, a stage's
        option as ``stage__option``, or by a name the hybrid took before (``legacy_names``).

        Raises ValueError naming each unknown option as it was given; nothing is set then.
        """
        given = self.translate_legacy(options)
        own = set(self._option_names())
        stages = {**{s: getattr(self, s) for s in self.stages}, **{n: v for n, (v, _) in given.items()
                                                                    if n in self.stages}}
        unknown = []
        for name, (_, label) in given.items():
            stage, _, option = name.partition("__")
            if option and stage in self.stages:
                reachable = isinstance(stages[stage], Calibrator) and \
                    option in self._public_stage_options(stage, type(stages[stage]))
            else:
                reachable = name in own
            if not reachable:
                unknown.append(label)
        if unknown:
            raise ValueError(f"{self.key}: unknown option(s) {sorted(unknown)}; "
                             f"known: {self.option_names()}")
        for name, (value, _) in given.items():
            stage, _, option = name.partition("__")
            if option and stage in self.stages:
                stages[stage].set_params(**{option: value})
            else:
                setattr(self, name, value)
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
        work; a stage must be an estimator (of its method, for a registered hybrid). Classes
        outside the registry (internal stages) declare no constraints and skip the option check.
        """
        cls = type(self)
        registered = REGISTRY.get(cls.key, (None, None))[1] == cls.__name__
        for stage, key in cls.stages.items():
            expected = calibrator_class(key) if registered else Calibrator
            if not isinstance(getattr(self, stage), expected):
                raise OptionError(f"options.{stage}: expected {expected.__name__} (the {stage} stage), "
                                  f"got {type(getattr(self, stage)).__name__}")
        if registered:
            check_options(cls, {n: v for n, v in self.get_params().items() if n != "random_state"})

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


def clone(estimator: Calibrator, **options) -> Calibrator:
    """A new unfitted estimator with ``estimator``'s options (its stages and a dict of named
    estimators cloned too), then ``options`` set (``set_params`` names)."""
    def copy(value):
        if isinstance(value, Calibrator):
            return clone(value)
        if isinstance(value, dict) and value and all(isinstance(v, Calibrator) for v in value.values()):
            return {k: clone(v) for k, v in value.items()}
        return value

    params = {name: copy(value) for name, value in estimator.get_params(deep=False).items()}
    return type(estimator)(**params).set_params(**options)
