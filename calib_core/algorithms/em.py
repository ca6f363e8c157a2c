"""The ensemble: cross-validated stacking of diverse members (default), or AdaBoost.R2.

``combine='stack'`` (default; a super learner, van der Laan et al. 2007):

1. the training samples (non-zero weight) are cut into ``cv_folds`` folds
   (default 3);
   every member is fitted on the other folds and predicts the held-out one, so
   each member has an out-of-fold prediction of every training point; the
   test split is never used;
2. combination weights ``a >= 0, sum a = 1`` minimise the weighted squared
   error of ``sum_m a_m oof_m`` (non-negative least squares with the sum
   constraint as a heavy row), and are then shrunk towards equal weights:
   ``a = lam * fitted + (1 - lam) / M``. ``lam`` (from ``SHRINKAGES``) is chosen by
   a 10-fold cross-validation of the combiner itself over the training points'
   out-of-fold predictions (no member is refitted), with the one-standard-error
   rule: the smallest ``lam`` whose mean per-point squared error is within one
   paired standard error of the best ``lam``'s. With ~100 cable poses the
   members' out-of-fold errors differ by less than their noise and equal weights
   win (lam about 0); with 785 positions, or where one member is clearly better
   (the paper preset's compliance), the fitted weights stand (lam 1).
   ``combine='select'`` instead keeps the one member with the lowest out-of-fold RMSE;
3. the members are refitted on the whole training set and the ensemble
   predicts ``sum_m a_m member_m(q)``.

The members are chosen to differ: geometric least squares (``lm``), the
extended Kalman filter (``ekf``: geometry shrunk towards the data sheet by its
prior, better than ``lm`` on ~100 cable poses), the physical non-geometric
model (``phys``, and ``phys3``: the same with harmonics up to three per
revolution, a variant in ``VARIANTS``), three networks on the residual of a
fitted member (``phys3+rbf``, ``phys3+bp``, ``ekf+svm``; "a+b" is method b
compensating what a fitted member a leaves; in each fold a base such as
``phys3`` is fitted once and its fit reused) and the kernel network alone
(``svm``: geometry + network on the nominal model, 5 networks, the best single
method on ~100 cable poses). Inside the ensemble the networks run fixed settings
(``MEMBER_OPTIONS``, and lighter ``COMPENSATOR_OPTIONS`` for the b of "a+b") so
that the K + 1 fits per member stay within seconds. The members, their settings
and the shrinkage rule were chosen on tuning seeds
(paper preset 20-29, cable seeds 0-9 and 20-39, real-data CV repeats 100-102),
not on the seeds ``benchmarks/bench_accuracy.py`` reports. ``staged_predict``
gives the stack of the first 1, 2, ... members (the same combiner on their
out-of-fold predictions): the Fig. 2 curve of the stack.

``combine='adaboost'``: the paper's boosting (Drucker 1997, AdaBoost.R2) over
``methods``. Round t fits base method t on the current sample weights. With
per-sample loss ``L_i = loss(e_i / max e)`` and average loss ``Lbar = sum w_i
L_i``, the round's confidence is ``beta_t = Lbar / (1 - Lbar)`` and the
weights become ``w_i * beta_t**(1 - L_i)``; a round with ``Lbar >= 0.5`` gets
no vote. The prediction is the weighted median of the rounds' predictions
with votes ``log(1 / beta_t)``. The rounds are fitted on all but an inner
validation share (``validation_fraction``) of the training set, and the
prediction stops at the round with the lowest validation RMSE (early stop);
``staged_predict`` still gives all rounds (paper Fig. 2). Each geometric round
is completed by ``member_compensator`` (default ``bp``) fitted on the same
weights. Consensus parameters: the vote-weighted median of the rounds that
identify parameters.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from scipy.optimize import nnls

from .constraints import Choice, Interval, Members, MethodOptions, Methods
from .. import metrics
from . import BASE_METHODS, make_calibrator
from .base import Calibrator, CalibrationResult, notify, share
from .compensator import compensate, cv_folds, inner_split, weighted_mse

LOSSES = {
    "linear": lambda r: r,
    "square": lambda r: r ** 2,
    "exponential": lambda r: 1.0 - np.exp(-r),
}
COMBINES = ("stack", "select", "adaboost")
DEFAULT_MEMBERS = ("lm", "ekf", "phys", "phys3", "phys3+rbf", "phys3+bp", "ekf+svm", "svm")
# Shares of the fitted weights the combiner may keep (the rest is equal weights).
SHRINKAGES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
MEMBER_COMPENSATORS = ("svm", "rbf", "ann", "bp")   # b of a member "a+b"
# Named member variants: name -> (method key, options).
VARIANTS = {"phys3": ("phys", {"harmonics": (1, 2, 3)})}
# Network settings inside the stack (K + 1 fits per member). A member on its own (``svm``:
# geometry + network on the nominal model) keeps svm's 5 networks of 400 iterations, with the
# sine-cosine features (no cross-validated choice of the kernel products): averaging several
# long-trained networks is what makes it good on ~100 cable poses (cable tuning seeds: 0.285-0.292
# mm against 0.32-0.35 with one network of 150 iterations, and the stack about 0.008 mm lower
# with it). A network on a fitted member's residual (the b of "a+b", ``COMPENSATOR_OPTIONS``)
# runs lighter, measured on the paper preset seeds 0-4 against the methods' own defaults.
MEMBER_OPTIONS = {
    "svm": {"features": "trig"},
    "bp": {"max_iter": 100},
    "rbf": {"width_factors": (1.0, 2.0), "lambdas": (1e-3, 1e-2, 1e-1)},
    "ann": {"n_networks": 1, "max_iter": 150},
}
COMPENSATOR_OPTIONS = {**MEMBER_OPTIONS, "svm": {"n_networks": 1, "features": "trig", "max_iter": 150}}


def weighted_median(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Median over axis 0 of values (T, ...) with weights (T,) >= 0, sum > 0."""
    order = np.argsort(values, axis=0)
    sorted_values = np.take_along_axis(values, order, axis=0)
    cum = np.cumsum(weights[order], axis=0)
    pick = np.argmax(cum >= 0.5 * cum[-1], axis=0)
    return np.take_along_axis(sorted_values, pick[None], axis=0)[0]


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


def shrunk_weights(predictions: np.ndarray, target: np.ndarray, weight: np.ndarray,
                   rng: np.random.Generator, folds: int = 10) -> tuple[np.ndarray, float]:
    """Convex weights shrunk towards equal ones: ``lam * convex_weights + (1 - lam) / M``.

    ``lam`` from ``SHRINKAGES`` by ``folds``-fold cross-validation of the combiner over the
    weighted points (``rng`` permutes them), one-standard-error rule: the smallest ``lam``
    whose mean per-point weighted squared error is within one standard error of the paired
    differences to the best ``lam``'s. predictions (M, N, dim), target (N, dim), weight (N,)
    -> (a (M,), lam).
    """
    m = len(predictions)
    fitted = convex_weights(predictions, target, weight)
    active = np.flatnonzero(weight > 0)
    if m == 1 or len(active) < 4:
        return fitted, 1.0
    equal = np.full(m, 1.0 / m)
    lams = np.array(SHRINKAGES)
    loss = np.zeros((len(lams), len(active)))
    for fold in np.array_split(rng.permutation(len(active)), min(folds, len(active))):
        fit = np.delete(active, fold)
        a = convex_weights(predictions[:, fit], target[fit], weight[fit])
        mix = lams[:, None] * a + (1.0 - lams[:, None]) * equal          # (L, M)
        held = active[fold]
        r = target[held] - np.einsum("lm,mnd->lnd", mix, predictions[:, held])
        loss[:, fold] = weight[held] * np.sum(r ** 2, axis=-1)
    d = loss - loss[int(np.argmin(loss.sum(axis=1)))]
    within = d.mean(axis=1) <= d.std(axis=1, ddof=1) / np.sqrt(len(active))
    lam = float(lams[int(np.argmax(within))])
    return lam * fitted + (1.0 - lam) * equal, lam


class _ShiftedJoints:
    """A joint-error network (bp) on top of ``phys``: bp sees the joints phys corrected."""

    kind = "compensator"

    def __init__(self, base, network):
        self.base, self.network = base, network
        self.model_, self.result_ = network.model_, network.result_

    def predict(self, joints):
        joints = np.asarray(joints, dtype=float)
        return self.network.predict(joints + self.base.joint_errors(joints))

    def model_block(self, encode) -> dict:
        """``shifted_joints``: the network's block at the joints corrected by the base's block."""
        return {"type": "shifted_joints", "name": "bp network on phys-corrected joints",
                "joint_errors": encode(self.base), "network": encode(self.network)}


class BoostingEnsemble(Calibrator):
    """The ensemble: stacking of diverse members (default) or AdaBoost.R2.

    Parameters
    ----------
    combine : {'stack', 'select', 'adaboost'}
        Out-of-fold stacking with convex weights (default), out-of-fold selection
        of the best member, or the paper's boosting.
    members : tuple of str
        Members of 'stack'/'select': method keys or ``VARIANTS`` names, or "a+b" for
        compensator b on the fitted member a (default ``DEFAULT_MEMBERS``).
    member_options : dict or None
        ``{member key or variant: {option: value}}`` over ``MEMBER_OPTIONS`` (a member on its
        own) or ``COMPENSATOR_OPTIONS`` (the b of "a+b"); e.g. ``{"svm": ...}`` reaches both.
    cv_folds : int
        Folds of the stacking cross-validation (2 <= cv_folds <= min(50, samples); default 3).
        With the combiner shrunk towards equal weights the fold count hardly matters on ~100
        cable poses (tuning seeds 0-9, 20-39, the same members: 3 folds 0.004 +- 0.004 mm
        below 5 folds) nor on the 785 positions (real-data CV repeats 100-102: 0.4433 and
        0.4432 mm), and 3 folds take 4 fits per member instead of 6, which pays for the
        5-network ``svm`` member.
    methods : tuple of str
        Base method per round of 'adaboost' (default the paper's eight).
    loss : {'linear', 'square', 'exponential'}
        Drucker's loss of the relative point error ('adaboost').
    learning_rate : float
        Shrinks each boosting round's reweighting and vote (> 0; 1 is Drucker's).
    base_options : dict or None
        ``{method key: {option: value}}`` for the boosting rounds.
    member_compensator : {'bp', 'svm', 'ann', 'rbf'} or None
        Completes each geometric boosting round (default 'bp'; not ``phys``, a hybrid whose
        joint corrections a network on its geometry alone would drop).
    validation_fraction : float
        Inner validation share for the boosting early stop (default 0.2, in [0, 1); 0 keeps all rounds).
    random_state : int or Generator
        Folds, inner splits and each member's seed.
    """

    key = "em"
    kind = "ensemble"
    _parameter_constraints = {
        "combine": [Choice(COMBINES)],
        "members": [Members(variants=tuple(VARIANTS), compensators=MEMBER_COMPENSATORS, exclude=("em",))],
        "member_options": [None, MethodOptions(aliases=tuple((n, k) for n, (k, _) in VARIANTS.items()),
                                               exclude=("em",))],
        "cv_folds": [Interval(int, 2, 50)],
        "validation_fraction": [Interval(float, 0, 1, closed="left")],
        "methods": [Methods(1, 32, exclude=("em",))],
        "loss": [Choice(("linear", "square", "exponential"))],
        "learning_rate": [Interval(float, 0, 10, closed="right")],
        "base_options": [None, MethodOptions()],
        "member_compensator": [None, Choice(("bp", "svm", "ann", "rbf"))],
    }

    def __init__(self, combine: str = "stack", members=DEFAULT_MEMBERS, member_options=None,
                 cv_folds: int = 3, methods=BASE_METHODS, loss: str = "linear", learning_rate: float = 1.0,
                 base_options=None, member_compensator: str | None = "bp",
                 validation_fraction: float = 0.2, random_state=0):
        self.combine = combine
        self.members = members
        self.member_options = member_options
        self.cv_folds = cv_folds
        self.methods = methods
        self.loss = loss
        self.learning_rate = learning_rate
        self.base_options = base_options
        self.member_compensator = member_compensator
        self.validation_fraction = validation_fraction
        self.random_state = random_state

    # ---- stacking -------------------------------------------------------------------------

    def _options(self, name, defaults=MEMBER_OPTIONS):
        """Method key and options of a member or variant ``name`` (``defaults``: the role's settings)."""
        key, options = VARIANTS.get(name, (name, {}))
        return key, {**defaults.get(key, {}), **options, **(self.member_options or {}).get(name, {})}

    def _make(self, name, seed, defaults=MEMBER_OPTIONS):
        key, options = self._options(name, defaults)
        return make_calibrator(key, **options, random_state=seed)

    def _fit_members(self, train, model, weight, seeds, cache=None, progress=None):
        """Fitted member per name on ``weight``; members sharing a base reuse its fit.

        ``progress(fraction, message)`` over the members, each an equal share, within it the
        member's own fraction."""
        fitted, cache = {}, {} if cache is None else cache
        for i, name in enumerate(self.members):
            member_progress = share(progress, i / len(self.members), (i + 1) / len(self.members),
                                    f"member {i + 1} of {len(self.members)} ({name}): ")
            notify(member_progress, 0.0, "start")
            base_key, _, comp_key = name.partition("+")
            if base_key not in cache:
                start = time.perf_counter()
                cache[base_key] = self._make(base_key, seeds[base_key]).fit(train, model, sample_weight=weight,
                                                                            progress=member_progress)
                cache[base_key].seconds_ = time.perf_counter() - start
            base = cache[base_key]
            start = time.perf_counter()
            if not comp_key:
                fitted[name] = base
                continue
            seed = seeds[name]
            if comp_key == "bp":
                shift = getattr(base, "joint_errors", None)
                shifted = train if shift is None else replace(train, joints=train.joints + shift(train.joints))
                net = self._make("bp", seed, COMPENSATOR_OPTIONS)
                net.fit(shifted, base.model_, sample_weight=weight, progress=member_progress)
                member = net if shift is None else _ShiftedJoints(base, net)
            else:
                key, options = self._options(comp_key, COMPENSATOR_OPTIONS)
                member = compensate(base, train, key, sample_weight=weight, random_state=seed,
                                    progress=member_progress, **options)
            member.seconds_ = time.perf_counter() - start + base.seconds_
            fitted[name] = member
        return fitted

    def _fit_stack(self, train, model, weight, rng, progress):
        for name in self.members:
            for part in filter(None, name.split("+")):
                self._make(part, 0)   # unknown keys and options fail before any fitting
        names = list(self.members)
        seeds = {n: int(s) for n, s in zip(sorted({*names, *(n.partition("+")[0] for n in names)}),
                                           rng.integers(0, 2 ** 31, size=2 * len(names)))}
        folds = cv_folds(weight, int(self.cv_folds), rng)
        oof = np.zeros((len(names),) + train.measurements.shape)
        seconds = np.zeros(len(names))
        for k, fold in enumerate(folds):
            w_fold = weight.copy()
            w_fold[fold] = 0.0
            fitted = self._fit_members(train, model, w_fold, seeds, progress=share(
                progress, k / (len(folds) + 1), (k + 1) / (len(folds) + 1), f"em: fold {k + 1} of {len(folds)}, "))
            for m, name in enumerate(names):
                oof[m, fold] = fitted[name].predict(train.joints[fold])
                seconds[m] += fitted[name].seconds_
        y, active = train.measurements, weight > 0
        self.oof_rmse_ = np.array([np.sqrt(weighted_mse(y - p, weight)) for p in oof])
        combiner_seed = int(rng.integers(2 ** 31))

        def combine(t):   # weights of the first t members (and the shrinkage kept)
            if self.combine == "select":
                return np.eye(t)[int(np.argmin(self.oof_rmse_[:t]))], 1.0
            return shrunk_weights(oof[:t, active], y[active], weight[active], np.random.default_rng(combiner_seed))

        self.weights_, self.shrinkage_ = combine(len(names))
        self.staged_weights_ = [np.pad(self.weights_ if t == len(names) else combine(t)[0],
                                       (0, len(names) - t)) for t in range(1, len(names) + 1)]
        self.fitted_ = self._fit_members(train, model, weight, seeds, progress=share(
            progress, len(folds) / (len(folds) + 1), 1.0, "em: refitting on the training set, "))
        for m, name in enumerate(names):
            seconds[m] += self.fitted_[name].seconds_
        self.members_ = [self.fitted_[n] for n in names]
        self.round_methods_ = names
        lead = self.members_[int(np.argmax(self.weights_))]
        self.model_ = lead.model_
        stacked = np.tensordot(self.weights_, oof, axes=1)
        table = [{"member": n, "weight": float(a), "oof_rmse": float(e), "fit_seconds": float(s)}
                 for n, a, e, s in zip(names, self.weights_, self.oof_rmse_, seconds)]
        self.result_ = CalibrationResult(
            algorithm=self.key, kind=self.kind, values=lead.result_.values.copy(), std=lead.result_.std.copy(),
            residuals=np.empty((0, model.dim)), n_iter=len(folds) + 1, history=table,
            message=f"{self.combine} of {len(names)} members over {len(folds)} folds"
                    + (f", fitted weights kept at {self.shrinkage_:.2f} (rest equal)" if self.combine == "stack" else "")
                    + "; " + ", ".join(f"{n} {a:.2f}" for n, a in zip(names, self.weights_)),
            extra={"combine": self.combine, "cv_folds": len(folds), "members": table,
                   "shrinkage": self.shrinkage_,
                   "oof_rmse": float(np.sqrt(weighted_mse(y - stacked, weight))),
                   "parameters_from": names[int(np.argmax(self.weights_))]})
        physical = self.fitted_.get(names[int(np.argmax(self.weights_))].partition("+")[0])
        if physical is not None and "nongeometric" in physical.result_.extra:
            # the joint-error coefficients of the member whose geometry is reported
            self.result_.extra["nongeometric"] = physical.result_.extra["nongeometric"]

    # ---- AdaBoost.R2 ----------------------------------------------------------------------

    def _fit_adaboost(self, train, model, weight, rng, progress):
        if self.loss not in LOSSES:
            raise ValueError(f"em: loss must be one of {sorted(LOSSES)}, got {self.loss!r}")
        loss = LOSSES[self.loss]
        options = self.base_options or {}
        w_fit, w_val = inner_split(weight, float(self.validation_fraction), rng)
        w = w_fit / w_fit.sum()
        active = w > 0
        self.estimators_, self.members_, votes, rounds = [], [], [], []
        for t, key in enumerate(self.methods):
            seed = int(rng.integers(2 ** 31))
            share = (t / len(self.methods), (t + 1) / len(self.methods))

            def sub(fraction, message, share=share):
                notify(progress, share[0] + fraction * (share[1] - share[0]), f"em round {t + 1}: {message}")

            cal = make_calibrator(key, **options.get(key, {}), random_state=seed)
            cal.fit(train, model, sample_weight=w * active.sum(), progress=sub)
            member = cal
            if self.member_compensator and cal.kind == "geometric":
                member = make_calibrator(self.member_compensator, random_state=seed,
                                         **options.get(self.member_compensator, {}))
                member.fit(train, cal.model_, sample_weight=w * active.sum())
            e = np.abs(metrics.point_errors(train.measurements, member.predict(train.joints)))
            rel = e / max(e[active].max(), 1e-300)
            average = float(np.sum(w * loss(rel)))
            if average >= 0.5:
                vote = 0.0
            else:
                beta = max(average, 1e-10) / (1.0 - average)
                vote = self.learning_rate * float(np.log(1.0 / beta))
                w = w * beta ** ((1.0 - loss(rel)) * self.learning_rate)
                w /= w.sum()
            self.estimators_.append(cal)
            self.members_.append(member)
            votes.append(vote)
            rounds.append({"round": t + 1, "method": key, "average_loss": average, "vote": vote,
                           "fit_seconds": cal.result_.fit_seconds})
        self.votes_ = np.array(votes)
        if not np.any(self.votes_ > 0):
            self.votes_[:] = 1.0   # every round lost: fall back to a plain median
        self.round_methods_ = list(self.methods)
        self.n_rounds_ = len(self.methods)
        if w_val.any():
            staged = list(self.staged_predict(train.joints))
            val = [float(np.sqrt(weighted_mse(train.measurements - p, w_val))) for p in staged]
            for r, v in zip(rounds, val):
                r["validation_rmse"] = v
            self.n_rounds_ = int(np.argmin(val)) + 1
        members = [i for i, c in enumerate(self.estimators_[:self.n_rounds_])
                   if c.kind in ("geometric", "hybrid") and self.votes_[i] > 0]
        values = model.values.copy()
        if members:
            stack = np.stack([self.estimators_[i].result_.values for i in members])
            values = weighted_median(stack, self.votes_[members])
        self.model_ = model.with_values(values)
        self.result_ = CalibrationResult(
            algorithm=self.key, kind=self.kind, values=values, std=np.full(len(values), np.nan),
            residuals=np.empty((0, model.dim)), n_iter=len(self.methods), history=rounds,
            message=f"{len(self.methods)} rounds, prediction stopped at round {self.n_rounds_} (best on "
                    f"inner validation); consensus parameters from "
                    f"{', '.join(self.methods[i] for i in members) or 'none (start point)'}",
            extra={"combine": "adaboost", "rounds": rounds, "stopped_at_round": self.n_rounds_,
                   "consensus_members": [self.methods[i] for i in members],
                   "consensus_train_rmse": metrics.rmse(train.measurements,
                                                        self.model_.predict(None, train.joints))})

    # ---- shared ---------------------------------------------------------------------------

    def _fit(self, train, model, weight, rng, progress):
        if self.combine not in COMBINES:
            raise ValueError(f"em: combine must be one of {COMBINES}, got {self.combine!r}")
        if self.combine == "adaboost":
            self._fit_adaboost(train, model, weight, rng, progress)
        else:
            self._fit_stack(train, model, weight, rng, progress)

    def member_calibrators(self) -> dict:
        """Fitted members by name (stacking) or by round (boosting)."""
        if self.combine == "adaboost":
            return {f"{t + 1}:{k}": m for t, (k, m) in enumerate(zip(self.round_methods_, self.members_))}
        return dict(self.fitted_)

    def staged_predict(self, joints: np.ndarray):
        """Predictions (N, dim) after 1, 2, ... rounds (boosting) or members (stacking)."""
        preds = np.stack([m.predict(joints) for m in self.members_])
        for t in range(1, len(preds) + 1):
            if self.combine == "adaboost":
                votes = self.votes_[:t]
                yield weighted_median(preds[:t], votes if votes.sum() > 0 else np.ones(t))
            else:
                yield np.tensordot(self.staged_weights_[t - 1], preds, axes=1)

    def _votes(self) -> np.ndarray:
        """Votes of the rounds the prediction uses; equal votes when none of them has one
        (as in ``staged_predict``, which chose ``n_rounds_``)."""
        votes = self.votes_[:self.n_rounds_]
        return votes if votes.sum() > 0 else np.ones(len(votes))

    def predict(self, joints: np.ndarray) -> np.ndarray:
        if self.combine == "adaboost":
            preds = np.stack([m.predict(joints) for m in self.members_[:self.n_rounds_]])
            return weighted_median(preds, self._votes())
        preds = np.stack([m.predict(joints) for m in self.members_])
        return np.tensordot(self.weights_, preds, axes=1)

    def model_block(self, encode) -> dict:
        """The model-file block: ``weighted_median`` of the rounds up to the early stop
        (boosting), or ``stack``: each member of positive weight with its block and weight
        (stacking and selection; members of weight 0 are named in ``left_out``)."""
        if self.combine == "adaboost":
            t = self.n_rounds_
            return {"type": "weighted_median", "name": f"em boosting: rounds 1-{t} of {len(self.members_)}",
                    "members": [encode(m) for m in self.members_[:t]], "votes": self._votes()}
        names = self.round_methods_
        keep = [m for m, a in enumerate(self.weights_) if a > 0]
        return {"type": "stack", "name": f"em {self.combine} of {len(names)} members", "combine": self.combine,
                "members": [{"name": names[m], "weight": float(self.weights_[m]),
                             "oof_rmse": float(self.oof_rmse_[m]), "block": encode(self.members_[m])}
                            for m in keep],
                "left_out": [n for n, a in zip(names, self.weights_) if not a > 0]}

