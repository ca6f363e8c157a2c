"""The ensemble: cross-validated stacking of diverse members (default), or AdaBoost.R2.

``combine='stack'`` (default; a discrete super learner, van der Laan et al. 2007):

1. the training samples (non-zero weight) are cut into ``cv_folds`` folds (default 5), at random or
   blocked in joint space (``cv='blocked'``: k-means clusters of the standardised joints, so
   that a held-out fold lies where the other folds did not reach and the combiner sees each
   member extrapolate; :mod:`.combiner`); every member is fitted on the other folds and predicts
   the held-out one, so each member has an out-of-fold prediction of every training point
   (``oof_``, with the folds in ``folds_``); the test split is never used;
2. the candidates are the stack (convex weights ``a >= 0, sum a = 1`` fitted to the
   out-of-fold predictions and shrunk, by the share whose cross-validated error is within one
   paired standard error of the best share's, towards equal shares for groups of alike members
   (``stack_prior='groups'``; ``'equal'``: equal weights per member); only the members whose
   out-of-fold error is within ``stack_screen`` paired standard errors of the best member's get
   fitted weights, :func:`.combiner.screened`) and every member alone; a
   member replaces the stack when its out-of-fold error is lower than the stack's
   cross-validated error by more than ``select_margin`` paired standard errors
   (:func:`.combiner.choose`). ``combine='select'`` keeps the member with the lowest
   out-of-fold RMSE;
3. the members are refitted on the whole training set and the ensemble predicts
   ``sum_m a_m member_m(q)``.

Members differ: geometric least squares (``lm``), the extended Kalman filter (``ekf``,
geometry shrunk towards the data sheet by its prior), the physical non-geometric model
(``phys``, and ``phys3`` with harmonics up to three per revolution, a variant in
``VARIANTS``), networks on a fitted member's residual ("a+b" is method b compensating what
the fitted member a leaves; a base such as ``phys3`` is fitted once per fold and reused) and
the kernel network alone (``svm``). A member named ``base@mdh`` is fitted on the robot file's
modified-DH alternative (``RobotModel.alternatives``) with the same set-up; members whose
robot file has no such alternative are left out (``extra["left_out_members"]``). Its
parameters are not those of the run's robot file, so the reported parameters come from the
member of highest weight on the run's own parameterisation. Inside the ensemble the networks
run fixed settings (``MEMBER_OPTIONS``, and lighter ``COMPENSATOR_OPTIONS`` for the b of
"a+b"). Each member and each base is a named estimator, its options ``name__option``, and a
boosting round's method the ``base`` stage's estimator, ``base__key__option``
(:mod:`.ensemble_members`). Every member holds its learned corrections at the ends of its
calibrated ranges; the members, their settings and the combiner's rule were chosen on tuning seeds, not on the
ones ``benchmarks/bench_accuracy.py`` reports.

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

Several targets and pose data: every member fits the stacked residual (all targets' columns; a
pose's orientation columns at the data's orientation weight), so the combiner's losses, the
out-of-fold RMSEs (``oof_rmse``: root mean square of a row's norm) and AdaBoost's per-sample
loss (the norm of a row's stacked residual) are on that same residual, deliberately: they judge
what the members minimise. ``consensus_train_rmse`` is in mm per reading, pooled over the targets'
positions (:func:`metrics.target_errors`, :func:`metrics.pose_errors`).
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from calib_core.analysis import metrics
from calib_core.analysis.identifiability import same_setup_model
from calib_core.methods.base import CalibrationResult, Silent, clone, notify, share
from calib_core.methods.combiner import SCREEN, choose, joint_blocks
from calib_core.methods.compensator import fit_on
from calib_core.methods.constraints import Choice, Interval, MethodOptions
from calib_core.methods.ensemble_blocks import (RobotModelBlock, ShiftedJointsBlock, StackBlock,
    WeightedMedianBlock, weighted_median)
from calib_core.methods.ensemble_members import (MEMBER_COMPENSATORS, MEMBERS, METHODS, VARIANTS, NamedMembers,
    parse_member)
from calib_core.methods.inner_validation import cv_folds, inner_split, weighted_mse
from calib_core.methods.registry import BASE_METHODS
from calib_core.models.robots import load_robot

LOSSES = {
    "linear": lambda r: r,
    "square": lambda r: r ** 2,
    "exponential": lambda r: 1.0 - np.exp(-r),
}
COMBINES = ("stack", "select", "adaboost")
CV_KINDS = ("random", "blocked")
STACK_PRIORS = ("groups", "equal")
DEFAULT_MEMBERS = ("lm", "ekf", "phys", "phys3", "phys3+rbf", "phys3+bp", "ekf+svm", "svm", "phys@mdh", "phys3@mdh")
class _ShiftedJoints:
    """A joint-error network (bp) on top of ``phys``: bp sees the joints phys corrected."""

    kind = "compensator"

    def __init__(self, base, network):
        self.base, self.network = base, network
        self.model_, self.result_, self.region_ = network.model_, network.result_, network.region_

    def predict(self, joints):
        return self.predictor().predict(np.asarray(joints, dtype=float))

    def predict_for_tool(self, joints, tool):
        return self.predictor().predict_for_tool(np.asarray(joints, dtype=float), tool)

    def predictor(self) -> ShiftedJointsBlock:
        """The network's prediction at the joints corrected by the base's joint errors."""
        return ShiftedJointsBlock(self.base.predictor(), self.network.predictor())


class BoostingEnsemble(NamedMembers):
    """The ensemble: stacking of diverse members (default) or AdaBoost.R2.

    Parameters
    ----------
    combine : {'stack', 'select', 'adaboost'}
        Discrete super learner over the stack and each member alone (default), out-of-fold
        selection of the best member, or the paper's boosting.
    members : tuple of str
        Members of 'stack'/'select': method keys or ``VARIANTS`` names, optionally on another
        parameterisation (``"phys@mdh"``), or "a+b" for compensator b on the fitted member a
        (default ``DEFAULT_MEMBERS``).
    estimators : dict or None
        ``{name: unfitted estimator}`` of the members and their bases (:func:`estimator_names`)
        set otherwise than :func:`default_member`; reached as ``name__option``.
    member_options : dict or None
        The form's (and the older) name of the members' options: ``{member key or variant:
        {option: value}}``, each set as ``name__option`` of every estimator that runs it (the b
        of "a+b" or the member before "@"); e.g. ``{"svm": ...}`` reaches "svm" and "ekf+svm".
    cv : {'random', 'blocked'}
        Folds of the stacking cross-validation at random (default) or blocked in joint space
        (measured on random and joint-range splits: random did as well or better on both).
    cv_folds : int
        Folds of the stacking cross-validation (2 <= cv_folds <= min(50, samples); default 5:
        with fewer, the members' out-of-fold fits see too few poses and the weights favour the
        members with fewer terms).
    select_margin : float
        Paired standard errors by which a member's out-of-fold error must beat the stack's to
        replace it (default 1; 0 takes the lower, a large value always keeps the stack).
    stack_prior : {'groups', 'equal'}
        What the stack shrinks towards: equal shares for groups of alike members (default,
        :func:`~calib_core.methods.combiner.member_groups`) or equal weights per member (the rule
        before 2026-12-18).
    stack_screen : float or None
        Paired standard errors of out-of-fold loss beyond the best member's that leave a member
        out of the stack's fitted weights, not of its prior (default 2; None fits every member's
        weight, the rule before 2026-12-18).
    methods : tuple of str
        Base method per round of 'adaboost' (default the paper's eight).
    loss : {'linear', 'square', 'exponential'}
        Drucker's loss of the relative point error ('adaboost').
    learning_rate : float
        Shrinks each boosting round's reweighting and vote (> 0; 1 is Drucker's).
    base : dict or None
        The ``base`` stage: ``{method key: unfitted estimator}`` of the boosting rounds (and
        ``member_compensator``) set otherwise than the method's defaults; ``base__key__option``.
    base_options : dict or None
        The form's (and the older) name of the rounds' options: ``{method key: {option: value}}``
        (``base__key__option``).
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
    transfer = "partial"
    transfer_note = "each member's own rule (see the members' methods), with the same weights"
    _parameter_constraints = {
        "combine": [Choice(COMBINES)],
        "members": [MEMBERS],
        "member_options": [None, MethodOptions(aliases=tuple((n, k) for n, (k, _) in VARIANTS.items()),
                                               exclude=("em",))],
        "cv": [Choice(CV_KINDS)],
        "cv_folds": [Interval(int, 2, 50)],
        "select_margin": [Interval(float, 0, 100)],
        "stack_prior": [Choice(STACK_PRIORS)],
        "stack_screen": [None, Interval(float, 0, 100)],
        "validation_fraction": [Interval(float, 0, 1, closed="left")],
        "methods": [METHODS],
        "loss": [Choice(("linear", "square", "exponential"))],
        "learning_rate": [Interval(float, 0, 10, closed="right")],
        "base_options": [None, MethodOptions()],
        "member_compensator": [None, Choice(MEMBER_COMPENSATORS)],
    }

    def __init__(self, combine: str = "stack", members=DEFAULT_MEMBERS, estimators=None,
                 cv: str = "random", cv_folds: int = 5, select_margin: float = 1.0, stack_prior: str = "groups",
                 stack_screen: float | None = SCREEN,
                 methods=BASE_METHODS,
                 loss: str = "linear", learning_rate: float = 1.0, base=None,
                 member_compensator: str | None = "bp", validation_fraction: float = 0.2, random_state=0):
        self.combine = combine
        self.members = members
        self.estimators = dict(estimators or {})
        self.cv = cv
        self.cv_folds = cv_folds
        self.select_margin = select_margin
        self.stack_prior = stack_prior
        self.stack_screen = stack_screen
        self.methods = methods
        self.loss = loss
        self.learning_rate = learning_rate
        self.base = dict(base or {})
        self.member_compensator = member_compensator
        self.validation_fraction = validation_fraction
        self.random_state = random_state

    # ---- stacking -------------------------------------------------------------------------

    def _make(self, name, seed):
        return clone(self.member(name), random_state=seed)

    def _models(self, train, model, weight):
        """``{parameterisation: model}`` for the members ('' is the run's), and the members left
        out with the reason (their robot file has no such alternative)."""
        models, left_out = {"": model}, []
        active = train.joints[weight > 0]
        for name in self.members:
            p = parse_member(name)[1]
            if not p or p in models:
                continue
            alternative = model.robot.alternatives.get(p)
            if alternative is None:
                continue
            models[p] = same_setup_model(model, load_robot(alternative), active)
        for name in self.members:
            p = parse_member(name)[1]
            if p and p not in models:
                left_out.append({"member": name, "reason": f"{model.robot.key} names no {p} alternative"})
        return models, left_out

    def _fit_members(self, names, train, models, weight, seeds, progress=None):
        """Fitted member per name on ``weight``; members sharing a base reuse its fit (``bases``).

        ``progress(fraction, message)`` over the members, each an equal share, within it the
        member's own fraction."""
        fitted, bases = {}, {}
        for i, name in enumerate(names):
            member_progress = share(progress, i / len(names), (i + 1) / len(names),
                                    f"member {i + 1} of {len(names)} ({name}): ")
            notify(member_progress, 0.0, "start")
            base_name, parameterisation, comp_key = parse_member(name)
            model = models[parameterisation]
            if base_name not in bases:
                start = time.perf_counter()
                bases[base_name] = self._make(base_name, seeds[base_name]).fit(train, model, sample_weight=weight,
                                                                              progress=member_progress)
                bases[base_name].seconds_ = time.perf_counter() - start
            base = bases[base_name]
            start = time.perf_counter()
            if not comp_key:
                fitted[name] = base
                continue
            seed = seeds[name]
            if comp_key == "bp":
                shift = getattr(base, "joint_errors", None)
                tilt = getattr(base.predictor(), "tilt_offset", None)
                shifted = train if shift is None else replace(
                    train, joints=train.joints + shift(train.joints),
                    measurements=train.measurements - (0.0 if tilt is None else tilt(train.joints)))
                net = self._make(name, seed)
                net.fit(shifted, base.model_, sample_weight=weight, progress=member_progress)
                member = net if shift is None else _ShiftedJoints(base, net)
            else:
                member = fit_on(self._make(name, seed), base, train, weight, member_progress)
            member.seconds_ = time.perf_counter() - start + base.seconds_
            fitted[name] = member
        return fitted, bases

    def _folds(self, train, weight, rng):
        if self.cv == "blocked":
            return joint_blocks(train.joints, weight, int(self.cv_folds), rng)
        return cv_folds(weight, int(self.cv_folds), rng)

    def out_of_fold(self, names, train, models, weight, folds, seeds, progress=None):
        """Out-of-fold predictions (M, N, dim) of ``names`` over ``folds`` (rows outside every
        fold stay 0) and the summed fit seconds per member (M,)."""
        oof = np.zeros((len(names),) + train.measurements.shape)
        seconds = np.zeros(len(names))
        for k, fold in enumerate(folds):
            w_fold = weight.copy()
            w_fold[fold] = 0.0
            fitted, _ = self._fit_members(names, train, models, w_fold, seeds, progress=share(
                progress, k / (len(folds) + 1), (k + 1) / (len(folds) + 1), f"em: fold {k + 1} of {len(folds)}, "))
            for m, name in enumerate(names):
                oof[m, fold] = fitted[name].predict(train.joints[fold])
                seconds[m] += fitted[name].seconds_
        return oof, seconds

    def _fit_stack(self, train, model, weight, rng, progress):
        models, left_out = self._models(train, model, weight)
        names = [n for n in self.members if parse_member(n)[1] in models]
        if not names:
            raise ValueError(f"em: none of the members {list(self.members)} can be fitted: "
                             + "; ".join(f"{d['member']}: {d['reason']}" for d in left_out))
        bases = sorted({*names, *(parse_member(n)[0] for n in names)})
        seeds = {n: int(s) for n, s in zip(bases, rng.integers(0, 2 ** 31, size=len(bases)))}
        folds = self._folds(train, weight, rng)
        oof, seconds = self.out_of_fold(names, train, models, weight, folds, seeds, progress)
        self.folds_, self.oof_, self.seeds_, self.models_ = folds, oof, seeds, models
        y = train.measurements
        self.oof_rmse_ = np.array([np.sqrt(weighted_mse(y - p, weight)) for p in oof])
        combiner_seed = int(rng.integers(2 ** 31))

        def combine(t):   # the combiner's outcome over the first t members
            if self.combine == "select":
                best = int(np.argmin(self.oof_rmse_[:t]))
                return {"weights": np.eye(t)[best], "choice": best, "shrinkage": 1.0}
            return choose(oof[:t], y, weight, np.random.default_rng(combiner_seed), float(self.select_margin),
                          alike_groups=self.stack_prior == "groups",
                          screen=None if self.stack_screen is None else float(self.stack_screen))

        outcome = combine(len(names))
        self.weights_, self.shrinkage_ = outcome["weights"], outcome["shrinkage"]
        self.choice_ = "stack" if outcome["choice"] == "stack" else names[outcome["choice"]]
        self.staged_weights_ = [np.pad(self.weights_ if t == len(names) else combine(t)["weights"],
                                       (0, len(names) - t)) for t in range(1, len(names) + 1)]
        self.fitted_, self.bases_ = self._fit_members(names, train, models, weight, seeds, progress=share(
            progress, len(folds) / (len(folds) + 1), 1.0, "em: refitting on the training set, "))
        for m, name in enumerate(names):
            seconds[m] += self.fitted_[name].seconds_
        self.members_ = [self.fitted_[n] for n in names]
        self.round_methods_ = names
        self._result(names, model, y, weight, oof, seconds, outcome, left_out, len(folds))

    def _result(self, names, model, y, weight, oof, seconds, outcome, left_out, n_folds):
        """``result_`` and ``model_``: parameters of the heaviest member on the run's own
        parameterisation; success only when every member of positive weight converged."""
        own = [m for m, n in enumerate(names) if not parse_member(n)[1]]
        order = sorted(own, key=lambda m: (-self.weights_[m], self.oof_rmse_[m]))
        lead_name = names[order[0]] if order else None
        lead = self.fitted_[lead_name] if order else None
        self.model_ = lead.model_ if lead is not None else model
        values = (lead.result_.values if lead is not None else model.values).copy()
        std = (lead.result_.std if lead is not None else np.full(len(values), np.nan)).copy()
        stacked = np.tensordot(self.weights_, oof, axes=1)
        table = [{"member": n, "weight": float(a), "oof_rmse": float(e), "fit_seconds": float(s),
                  "success": bool(self.fitted_[n].result_.success)}
                 for n, a, e, s in zip(names, self.weights_, self.oof_rmse_, seconds)]
        failed = [r["member"] for r in table if r["weight"] > 0 and not r["success"]]
        labels = outcome.get("groups", range(len(names)))
        groups = [[n for n, g in zip(names, labels) if g == k] for k in sorted(set(labels))]
        screened_out = ([n for n, kept in zip(names, outcome.get("screened", [True] * len(names))) if not kept]
                        if self.choice_ == "stack" else [])
        chosen = (f"the stack (fitted weights kept at {self.shrinkage_:.2f}, rest shared by "
                  + " | ".join(", ".join(g) for g in groups) + ")"
                  + (f"; no fitted weight for {', '.join(screened_out)} (out-of-fold error beyond "
                     f"{self.stack_screen:g} paired standard errors of the best member's)" if screened_out else "")
                  if self.choice_ == "stack" else f"{self.choice_} alone")
        message = (f"{self.combine} of {len(names)} members over {n_folds} {self.cv} folds: "
                   + (chosen if self.combine == "stack" else f"{self.choice_} selected") + "; "
                   + ", ".join(f"{n} {a:.2f}" for n, a in zip(names, self.weights_))
                   + (f"; did not converge: {', '.join(failed)}" if failed else ""))
        self.result_ = CalibrationResult(
            algorithm=self.key, kind=self.kind, values=values, std=std,
            residuals=np.empty((0, model.dim)), n_iter=n_folds + 1, history=table, success=not failed,
            message=message,
            extra={"combine": self.combine, "cv": self.cv, "cv_folds": n_folds, "members": table,
                   "choice": self.choice_, "shrinkage": self.shrinkage_, "groups": groups,
                   "screened_out": screened_out, "stack_screen": self.stack_screen,
                   "oof_rmse": float(np.sqrt(weighted_mse(y - stacked, weight))),
                   "left_out_members": left_out, "parameters_from": lead_name})
        if "difference" in outcome:
            self.result_.extra["best_member_minus_stack_mm2"] = outcome["difference"]
        base = self.bases_.get(parse_member(lead_name)[0]) if lead_name else None
        if base is not None and "nongeometric" in base.result_.extra:
            # the joint-error coefficients of the base whose geometry is reported
            self.result_.extra["nongeometric"] = base.result_.extra["nongeometric"]

    # ---- AdaBoost.R2 ----------------------------------------------------------------------

    def _fit_adaboost(self, train, model, weight, rng, progress):
        if self.loss not in LOSSES:
            raise ValueError(f"em: loss must be one of {sorted(LOSSES)}, got {self.loss!r}")
        loss = LOSSES[self.loss]
        w_fit, w_val = inner_split(weight, float(self.validation_fraction), rng)
        w = w_fit / w_fit.sum()
        active = w > 0
        self.estimators_, self.members_, votes, rounds = [], [], [], []
        for t, key in enumerate(self.methods):
            seed = int(rng.integers(2 ** 31))
            sub = share(progress, t / len(self.methods), (t + 1) / len(self.methods), f"em round {t + 1}: ")
            cal = clone(self.round_method(key), random_state=seed)
            cal.fit(train, model, sample_weight=w * active.sum(), progress=sub)
            member = cal
            if self.member_compensator and cal.kind == "geometric":
                member = clone(self.round_method(self.member_compensator), random_state=seed)
                member.fit(train, cal.model_, sample_weight=w * active.sum(), progress=Silent(progress))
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
                   "consensus_train_rmse": metrics.summarize(metrics.pose_errors(metrics.target_errors(
                       train.measurements, self.model_.predict(None, train.joints), measurement=model.measurement,
                       n_targets=model.n_targets)))["rmse"]})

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

    def judged_parts(self) -> dict:
        """``{label: fitted calibrator}`` whose parameters and convergence the run judges: the
        distinct bases of the members of positive weight (boosting: the voting rounds)."""
        if self.combine == "adaboost":
            votes = self._votes()
            return {f"round {t + 1} ({k})": c for t, (k, c, v) in
                    enumerate(zip(self.round_methods_, self.estimators_, votes)) if v > 0}
        used = [parse_member(n)[0] for n, a in zip(self.round_methods_, self.weights_) if a > 0]
        return {f"member {b}": self.bases_[b] for b in dict.fromkeys(used)}

    def weighted_members(self) -> dict:
        """``{name: (weight or vote, fitted member)}`` of the members the prediction uses."""
        if self.combine == "adaboost":
            votes = self._votes()
            return {f"{t + 1}:{k}": (float(v), m) for t, (k, m, v) in
                    enumerate(zip(self.round_methods_, self.members_, votes)) if v > 0}
        return {n: (float(a), self.fitted_[n]) for n, a in zip(self.round_methods_, self.weights_) if a > 0}

    def predictor(self):
        """The fitted prediction: :class:`WeightedMedianBlock` of the rounds up to the early stop
        (boosting), or :class:`StackBlock` of each member of positive weight with its weight
        (stacking and selection; a member on another parameterisation as a :class:`RobotModelBlock`;
        members of weight 0 are named in ``left_out``)."""
        if self.combine == "adaboost":
            t = self.n_rounds_
            return WeightedMedianBlock([m.predictor() for m in self.members_[:t]], self._votes(),
                                       f"em boosting: rounds 1-{t} of {len(self.members_)}")
        names = self.round_methods_
        keep = np.flatnonzero(self.weights_ > 0)

        def block(m):   # a member on another parameterisation carries its own layout
            member = self.members_[m]
            if not parse_member(names[m])[1]:
                return member.predictor()
            return RobotModelBlock(member.predictor(), member.model_, f"{names[m]} on {member.model_.robot.key}")

        return StackBlock([block(m) for m in keep], self.weights_[keep], [names[m] for m in keep], self.combine,
                          f"em {self.combine} of {len(names)} members", self.oof_rmse_[keep],
                          [n for n, a in zip(names, self.weights_) if not a > 0])
