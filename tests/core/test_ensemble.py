"""The ensemble: stacking mechanics (out-of-fold weights, refit, staged curve) and AdaBoost.R2.

Small members and folds keep this quick; the accuracy of the defaults is measured by
benchmarks/bench_accuracy.py (paper preset seeds 5-14, real data in repeated CV).
"""
import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.methods.combiner import (ALIKE, SCREEN, SHRINKAGES, choose, convex_weights, joint_blocks,
    member_groups, member_prior, one_standard_error, screened, stack_losses)
from calib_core.methods.inner_validation import cv_folds
from calib_core.methods.em import weighted_median
from calib_core.calibrate import evaluate, prepare
from calib_core.use.model_file import CalibratedModel, model_document
from calib_core.simulate.session import simulate

LIGHT = {"member_options": {"rbf": {"n_centers": 16}, "svm": {"max_iter": 40}, "bp": {"max_iter": 30}},
         "cv_folds": 3}


def test_weighted_median():
    values = np.array([[1.0], [2.0], [10.0]])
    assert weighted_median(values, np.array([1.0, 1.0, 1.0]))[0] == 2.0
    assert weighted_median(values, np.array([3.0, 1.0, 1.0]))[0] == 1.0
    assert weighted_median(values, np.array([0.0, 1.0, 2.0]))[0] == 10.0
    per_point = weighted_median(np.array([[[1.0, 5.0]], [[3.0, 4.0]], [[2.0, 6.0]]]), np.ones(3))
    np.testing.assert_array_equal(per_point, [[2.0, 5.0]])


def test_convex_weights_recover_a_known_mix():
    rng = np.random.default_rng(0)
    target = rng.normal(0, 1, (200, 3))
    good, bad = target + rng.normal(0, 0.1, target.shape), target + rng.normal(0, 1.0, target.shape)
    useless = rng.normal(0, 1, target.shape)
    a = convex_weights(np.stack([good, bad, useless]), target, np.ones(200))
    assert a.sum() == pytest.approx(1.0) and np.all(a >= 0)
    assert a[0] > 0.9 and a[2] < 0.02
    exact = convex_weights(np.stack([0.3 * target, target, 2 * target]), target, np.ones(200))
    np.testing.assert_allclose(np.tensordot(exact, np.stack([0.3 * target, target, 2 * target]), 1), target,
                               atol=1e-6)


def _prior_by_hand(predictions, target):
    """member_prior(member_groups(...)) recomputed with loops: members within ALIKE x the mean's RMS
    error of each other (transitively) share one equal share."""
    m = len(predictions)
    scale = np.sqrt(sum(np.sum((target[i] - predictions[:, i].mean(axis=0)) ** 2) for i in range(len(target))))
    near = [[np.sqrt(np.sum((predictions[a] - predictions[b]) ** 2)) <= ALIKE * scale for b in range(m)]
            for a in range(m)]
    group = list(range(m))
    for _ in range(m):
        for a in range(m):
            for b in range(m):
                if near[a][b]:
                    group[a] = group[b] = min(group[a], group[b])
    n_groups = len(set(group))
    return np.array([1.0 / (n_groups * group.count(group[a])) for a in range(m)])


def test_alike_members_share_one_share_of_the_prior():
    rng = np.random.default_rng(3)
    target = rng.normal(0, 1, (60, 3))
    base = target + rng.normal(0, 0.5, target.shape)
    preds = np.stack([base, base + rng.normal(0, 0.02, base.shape), target + rng.normal(0, 0.5, target.shape),
                      base + rng.normal(0, 0.03, base.shape)])
    groups = member_groups(preds, target, np.ones(60))
    assert list(groups) == [0, 0, 1, 0]
    np.testing.assert_allclose(member_prior(groups), [1 / 6, 1 / 6, 1 / 2, 1 / 6])
    np.testing.assert_allclose(member_prior(groups), _prior_by_hand(preds, target))
    # a chain of near neighbours is one group; distinct members keep equal shares
    chain = np.stack([base + k * 0.2 * ALIKE * (target - base) for k in range(4)])
    assert len(set(member_groups(chain, target, np.ones(60)))) == 1
    distinct = np.stack([target + rng.normal(0, 0.5, target.shape) for _ in range(3)])
    np.testing.assert_allclose(member_prior(member_groups(distinct, target, np.ones(60))), 1 / 3)


def test_a_copy_of_a_member_changes_nothing():
    """The stack's prediction is the same with a member entered twice: the copy joins its group."""
    rng = np.random.default_rng(5)
    target = rng.normal(0, 1, (50, 2))
    preds = np.stack([target + rng.normal(0, s, target.shape) for s in (0.3, 0.35, 0.6)])
    once = choose(preds, target, np.ones(50), np.random.default_rng(2))
    twice = choose(np.concatenate([preds, preds[:1]]), target, np.ones(50), np.random.default_rng(2))
    assert once["choice"] == "stack" and twice["choice"] == "stack"
    np.testing.assert_allclose(np.tensordot(twice["weights"], np.concatenate([preds, preds[:1]]), 1),
                               np.tensordot(once["weights"], preds, 1), atol=1e-9)


def _screened_by_hand(predictions, target, screen):
    """Indices of the members kept for the stack, with loops: mean squared error within ``screen``
    paired standard errors of the best member's."""
    m, n = len(predictions), len(target)
    loss = [[float(np.sum((target[i] - predictions[j, i]) ** 2)) for i in range(n)] for j in range(m)]
    best = min(range(m), key=lambda j: sum(loss[j]))
    kept = []
    for j in range(m):
        d = np.array([loss[j][i] - loss[best][i] for i in range(n)])
        if j == best or d.mean() <= screen * d.std(ddof=1) / np.sqrt(n):
            kept.append(j)
    return kept


def _one_se_lambda(predictions, target, folds, kept):
    """The combiner's choice recomputed point by point (loops, no shared code but convex_weights):
    convex weights of the ``kept`` members, shrunk towards the prior of all members."""
    m, n = len(predictions), len(target)
    prior = _prior_by_hand(predictions, target)
    losses = []
    for lam in SHRINKAGES:
        per_point = np.zeros(n)
        for fold in folds:
            fit = np.setdiff1d(np.arange(n), fold)
            a = np.zeros(m)
            a[kept] = convex_weights(predictions[kept][:, fit], target[fit], np.ones(len(fit)))
            a = lam * a + (1 - lam) * prior
            for i in fold:
                per_point[i] = np.sum((target[i] - sum(a[j] * predictions[j, i] for j in range(m))) ** 2)
        losses.append(per_point)
    losses = np.array(losses)
    best = np.argmin(losses.sum(axis=1))
    for j in range(len(SHRINKAGES)):
        d = losses[j] - losses[best]
        if d.mean() <= d.std(ddof=1) / np.sqrt(n):
            return SHRINKAGES[j]


@pytest.mark.parametrize("screen", [SCREEN, None])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_stack_keeps_the_one_standard_error_share_and_shrinks_towards_the_prior(seed, screen):
    """The one-standard-error share of the screened members' convex weights (all members' with
    screen None) plus the rest as every member's group prior."""
    rng = np.random.default_rng(seed)
    n = 70
    target = rng.normal(0, 1, (n, 2))
    first = target + rng.normal(0, 0.4, target.shape)
    preds = np.stack([first, first + rng.normal(0, 0.02, first.shape), target + rng.normal(0, 0.45, target.shape),
                      0.8 * target + rng.normal(0, 0.5, target.shape)])
    out = choose(preds, target, np.ones(n), np.random.default_rng(seed), margin=100.0, screen=screen)
    kept = list(range(len(preds))) if screen is None else _screened_by_hand(preds, target, screen)
    assert list(np.flatnonzero(out["screened"])) == kept
    folds = np.array_split(np.random.default_rng(seed).permutation(n), 10)
    lam = _one_se_lambda(preds, target, folds, kept)
    assert out["choice"] == "stack" and out["shrinkage"] == lam
    fitted = np.zeros(len(preds))
    fitted[kept] = convex_weights(preds[kept], target, np.ones(n))
    np.testing.assert_allclose(out["weights"], lam * fitted + (1 - lam) * _prior_by_hand(preds, target), atol=1e-12)


def test_a_clearly_worse_member_gets_no_fitted_weight_but_keeps_its_prior_share():
    """The last member is worse by far more than SCREEN paired standard errors, yet the convex fit
    would give it weight (it corrects the others' overshoot): screened, it gets only its prior share."""
    rng = np.random.default_rng(8)
    target = rng.normal(0, 1, (80, 2))
    preds = np.stack([1.2 * target + rng.normal(0, 0.3, target.shape), 1.2 * target + rng.normal(0, 0.32, target.shape),
                      0.5 * target + rng.normal(0, 0.3, target.shape)])
    losses = np.sum((target - preds) ** 2, axis=-1)
    assert list(screened(losses)) == [True, True, False]
    assert list(screened(losses, None)) == [True, True, True]
    # the threshold is the paired standard error: a screen just above the worse member's distance keeps it
    d = losses[2] - losses[int(np.argmin(losses.mean(axis=1)))]
    assert not screened(losses, 0.99 * d.mean() / (d.std(ddof=1) / np.sqrt(80)))[2]
    assert screened(losses, 1.01 * d.mean() / (d.std(ddof=1) / np.sqrt(80)))[2]
    assert convex_weights(preds, target, np.ones(80))[2] > 0.1
    out = choose(preds, target, np.ones(80), np.random.default_rng(0), margin=100.0)
    prior = member_prior(out["groups"])
    assert out["weights"][2] == pytest.approx((1 - out["shrinkage"]) * prior[2], abs=1e-12)
    assert out["weights"].sum() == pytest.approx(1.0)
    unscreened = choose(preds, target, np.ones(80), np.random.default_rng(0), margin=100.0, screen=None)
    assert unscreened["weights"][2] > 0.1


def test_a_clearly_better_member_replaces_the_stack_and_alike_members_are_averaged():
    rng = np.random.default_rng(1)
    target = rng.normal(0, 1, (300, 1))
    clear = np.stack([target + rng.normal(0, 0.1, target.shape), target + rng.normal(0, 0.5, target.shape)])
    out = choose(clear, target, np.ones(300), np.random.default_rng(0))
    assert out["weights"][0] > 0.9                      # the stack or the member: the better one leads
    taken = choose(clear, target, np.ones(300), np.random.default_rng(0), margin=0.0)
    if taken["choice"] == 0:
        assert list(taken["weights"]) == [1.0, 0.0] and taken["difference"]["mean"] < 0
    # three members of the same quality on 40 points: fitted weights are noise, equal ones win
    target = rng.normal(0, 1, (40, 1))
    alike = np.stack([target + rng.normal(0, 0.3, target.shape) for _ in range(3)])
    out = choose(alike, target, np.ones(40), np.random.default_rng(0))
    assert out["choice"] == "stack" and out["shrinkage"] <= 0.2
    assert np.all(np.abs(out["weights"] - 1 / 3) < 0.1) and out["weights"].sum() == pytest.approx(1.0)
    # an impossible margin always keeps the stack
    assert choose(clear, clear[0], np.ones(300), np.random.default_rng(0), margin=100.0)["choice"] == "stack"


def test_the_margin_is_a_paired_rule_on_the_cross_validated_losses():
    """choose() against the same losses recomputed: a member wins exactly when its mean paired
    difference to the stack is below -margin standard errors."""
    rng = np.random.default_rng(4)
    target = rng.normal(0, 1, (80, 2))
    predictions = np.stack([target + rng.normal(0, s, target.shape) for s in (0.25, 0.3, 0.6)])
    for margin in (0.0, 0.5, 1.0, 2.0, 4.0):
        out = choose(predictions, target, np.ones(80), np.random.default_rng(9), margin)
        member_losses = np.sum((target - predictions) ** 2, axis=-1)
        prior = member_prior(member_groups(predictions, target, np.ones(80)))
        losses = stack_losses(predictions, target, np.ones(80), np.random.default_rng(9), prior=prior,
                              fit=screened(member_losses))
        stack = losses[one_standard_error(losses)]
        assert out["stack_loss"] == pytest.approx(stack.mean(), rel=1e-12)
        member = np.sum((target - predictions[0]) ** 2, axis=-1)
        d = member - stack
        wins = d.mean() < -margin * d.std(ddof=1) / np.sqrt(len(d))
        assert (out["choice"] == 0) == wins, margin


@pytest.fixture(scope="module")
def paper():
    data, truth = simulate("paper", seed=0)
    return prepare(data, truth.robot, truth.run_spec)


@pytest.fixture(scope="module")
def stack(paper):
    return make_calibrator("em", members=("lm", "phys", "phys+rbf", "phys+bp"), **LIGHT).fit(paper.train, paper.model)


def test_stack_weights_members_and_staged_curve(stack, paper):
    extra = stack.result_.extra
    table = {m["member"]: m for m in extra["members"]}
    assert list(table) == ["lm", "phys", "phys+rbf", "phys+bp"] and extra["cv_folds"] == 3
    weights = np.array([m["weight"] for m in table.values()])
    assert weights.sum() == pytest.approx(1.0) and np.all(weights >= 0)
    # out-of-fold errors: the physical model beats plain geometry on this preset, and gets the weight
    assert table["phys"]["oof_rmse"] < table["lm"]["oof_rmse"] and table["lm"]["weight"] < 0.2
    # the stack keeps a share of the out-of-fold-optimal weights, the rest equal; or one member stands
    assert extra["shrinkage"] in SHRINKAGES and extra["choice"] in ("stack", *table)
    if extra["choice"] != "stack":
        assert table[extra["choice"]]["weight"] == 1.0 and extra["screened_out"] == []
        assert extra["oof_rmse"] == pytest.approx(table[extra["choice"]]["oof_rmse"])
    for name in extra["screened_out"]:     # no fitted weight: exactly its group's share of the prior
        group = next(g for g in extra["groups"] if name in g)
        share = (1 - extra["shrinkage"]) / (len(extra["groups"]) * len(group))
        assert table[name]["weight"] == pytest.approx(share, abs=1e-12)
    preds = np.stack([stack.fitted_[n].predict(paper.test.joints) for n in table])
    np.testing.assert_allclose(stack.predict(paper.test.joints), np.tensordot(weights, preds, 1))
    staged = list(stack.staged_predict(paper.test.joints))
    np.testing.assert_array_equal(staged[0], stack.fitted_["lm"].predict(paper.test.joints))
    np.testing.assert_allclose(staged[-1], stack.predict(paper.test.joints))
    run = evaluate(paper, stack, "irb120")
    assert [r["method"] for r in run.rounds] == list(table)
    lead = max(table, key=lambda n: table[n]["weight"])
    assert extra["parameters_from"] == lead
    np.testing.assert_array_equal(stack.result_.values, stack.fitted_[lead].result_.values)
    if lead.startswith("phys"):
        assert extra["nongeometric"] == stack.bases_["phys"].result_.extra["nongeometric"]


def test_members_share_their_base_fit(stack):
    assert stack.fitted_["phys+rbf"].base_ is stack.fitted_["phys"]
    assert stack.fitted_["phys+bp"].base is stack.fitted_["phys"]


def test_stack_no_worse_than_its_best_member_on_test(stack, paper):
    test = {n: np.sqrt(np.mean((m.predict(paper.test.joints) - paper.test.measurements) ** 2))
            for n, m in stack.fitted_.items()}
    own = np.sqrt(np.mean((stack.predict(paper.test.joints) - paper.test.measurements) ** 2))
    assert own <= 1.05 * min(test.values()), (own, test)


def test_a_network_alone_and_a_network_on_a_member_get_their_own_settings(paper):
    """svm alone runs 3 networks (sine-cosine features); svm on lm's residual runs light;
    a user's member_options for "svm" reach both."""
    cal = make_calibrator("em", members=("lm", "lm+svm", "svm"), cv_folds=2,
                          member_options={"svm": {"max_iter": 20}}).fit(paper.train, paper.model)
    alone, on_lm = cal.fitted_["svm"], cal.fitted_["lm+svm"]
    assert (alone.n_networks, alone.features, alone.max_iter) == (3, "trig", 20)
    assert (on_lm.n_networks, on_lm.features, on_lm.max_iter) == (1, "trig", 20)
    assert len(alone.residual_model_.thetas_) == 3 and len(on_lm.residual_model_.thetas_) == 1
    assert on_lm.base_ is cal.fitted_["lm"]


def test_select_keeps_the_lowest_out_of_fold_member(paper):
    cal = make_calibrator("em", combine="select", members=("lm", "phys"), cv_folds=3).fit(paper.train, paper.model)
    table = cal.result_.extra["members"]
    best = min(table, key=lambda m: m["oof_rmse"])
    assert [m["weight"] for m in table] == [1.0 if m is best else 0.0 for m in table]


def test_bad_options_name_themselves(paper):
    with pytest.raises(ValueError, match="combine"):
        make_calibrator("em", combine="vote").fit(paper.train, paper.model)
    with pytest.raises(ValueError, match="options.members: expected a list"):
        make_calibrator("em", members=("lm", "phys+nope")).fit(paper.train, paper.model)


def test_adaboost_rounds_votes_and_early_stop(paper):
    cal = make_calibrator("em", combine="adaboost", methods=("lm", "ukf", "rbf"), member_compensator=None)
    cal.fit(paper.train, paper.model)
    rounds = cal.result_.extra["rounds"]
    assert [r["method"] for r in rounds] == ["lm", "ukf", "rbf"]
    for r in rounds:   # Drucker: beta = Lbar / (1 - Lbar), vote = log(1 / beta)
        assert 0 < r["average_loss"] < 0.5
        assert r["vote"] == pytest.approx(np.log((1 - r["average_loss"]) / r["average_loss"]))
    stop = cal.result_.extra["stopped_at_round"]
    assert stop == 1 + int(np.argmin([r["validation_rmse"] for r in rounds]))
    staged = list(cal.staged_predict(paper.test.joints))
    assert len(staged) == 3
    np.testing.assert_array_equal(staged[0], cal.estimators_[0].predict(paper.test.joints))
    np.testing.assert_array_equal(staged[stop - 1], cal.predict(paper.test.joints))
    run = evaluate(paper, cal, "irb120")
    assert [r["round"] for r in run.rounds] == [1, 2, 3]


def test_adaboost_reweighting_focuses_the_next_round_on_hard_points(paper):
    cal = make_calibrator("em", combine="adaboost", methods=("lm", "lm"), member_compensator=None,
                          validation_fraction=0.0)
    cal.fit(paper.train, paper.model)
    first, second = cal.estimators_
    assert not np.allclose(first.result_.values, second.result_.values)
    e = np.abs(paper.train.measurements - first.predict(paper.train.joints))[:, 0]
    r2 = second.predict(paper.train.joints)[:, 0] - paper.train.measurements[:, 0]
    worst = np.argsort(e)[-10:]
    assert np.mean(np.abs(r2[worst])) < np.mean(e[worst])
    stack = np.stack([c.result_.values for c in cal.estimators_])
    np.testing.assert_array_equal(cal.result_.values, weighted_median(stack, cal.votes_))


def test_out_of_fold_predictions_come_from_fits_that_never_saw_the_fold(paper):
    """em stores its folds and out-of-fold predictions; refitting one member on the other folds
    reproduces them. A member fitted on all training rows (a leak) predicts its own points
    better and fails this."""
    cal = make_calibrator("em", members=("lm", "phys", "phys+rbf"), cv_folds=3, random_state=4)
    cal.fit(paper.train, paper.model)
    assert len(cal.folds_) == 3 and cal.oof_.shape == (3,) + paper.train.measurements.shape
    every = np.sort(np.concatenate(cal.folds_))
    np.testing.assert_array_equal(every, np.arange(len(paper.train)))       # each point held out once
    fold = cal.folds_[1]
    weight = np.ones(len(paper.train))
    weight[fold] = 0.0
    for m, name in enumerate(("lm", "phys")):
        again = make_calibrator(name).fit(paper.train, paper.model, sample_weight=weight)
        np.testing.assert_allclose(cal.oof_[m, fold], again.predict(paper.train.joints[fold]), rtol=0, atol=1e-9)
    # the stored out-of-fold RMSE is that of these predictions
    oof_rmse = np.sqrt(np.mean(np.sum((paper.train.measurements - cal.oof_[1]) ** 2, axis=1)))
    assert cal.result_.extra["members"][1]["oof_rmse"] == pytest.approx(oof_rmse)


def test_joint_error_coefficients_are_those_of_the_reported_base(paper):
    """With members lm and phys3+rbf the geometry comes from phys3 (the base of the heavier member):
    its joint-error coefficients are reported, looked up by base, not by member name."""
    cal = make_calibrator("em", members=("lm", "phys3+rbf"), cv_folds=2,
                          member_options={"rbf": {"n_centers": 16}}).fit(paper.train, paper.model)
    assert cal.result_.extra["parameters_from"] == "phys3+rbf"
    assert cal.result_.extra["nongeometric"] == cal.bases_["phys3"].result_.extra["nongeometric"]
    assert len(cal.result_.extra["nongeometric"]) > 10
    np.testing.assert_array_equal(cal.result_.values, cal.bases_["phys3"].result_.values)


def test_blocked_folds_hold_out_parts_of_the_workspace():
    """Blocked folds are compact in joint space: a held-out pose is farther from the other folds'
    poses than under random folds, and every weighted pose is in exactly one fold."""
    rng = np.random.default_rng(0)
    joints = rng.uniform(-2, 2, (300, 6))
    weight = np.ones(300)
    weight[:10] = 0.0
    gaps = {}
    for kind, folds in (("random", cv_folds(weight, 3, np.random.default_rng(1))),
                        ("blocked", joint_blocks(joints, weight, 3, np.random.default_rng(1)))):
        assert np.array_equal(np.sort(np.concatenate(folds)), np.arange(10, 300))
        gap = []
        for fold in folds:
            rest = np.setdiff1d(np.arange(10, 300), fold)
            gap.append(np.min(np.linalg.norm(joints[fold][:, None] - joints[rest][None], axis=-1), axis=1).mean())
        gaps[kind] = np.mean(gap)
    assert gaps["blocked"] > 1.2 * gaps["random"], gaps


def test_members_on_the_modified_dh_file(paper):
    """A member 'phys@mdh' is fitted on the robot file's MDH alternative with the run's set-up; a
    robot file without one leaves the member out, with the reason."""
    from dataclasses import replace
    cal = make_calibrator("em", members=("lm", "phys@mdh"), cv_folds=2).fit(paper.train, paper.model)
    mdh = cal.fitted_["phys@mdh"]
    assert mdh.model_.robot.key == "irb120_mdh" and "beta3" in mdh.model_.params.names
    n = paper.model.n_kin
    np.testing.assert_array_equal(mdh.model_.params.nominal[mdh.model_.n_kin:], paper.model.params.nominal[n:])
    test = {k: np.sqrt(np.mean((m.predict(paper.test.joints) - paper.test.measurements) ** 2))
            for k, m in cal.fitted_.items()}
    assert test["phys@mdh"] < test["lm"]
    # the reported parameters stay in the run's own layout (the DH file)
    assert cal.result_.extra["parameters_from"] == "lm" and cal.result_.values.shape == paper.model.values.shape
    # the model file carries the member with its own robot file and parameters
    run = evaluate(paper, cal, "irb120")
    doc = model_document(run)
    block = next(m["block"] for m in doc["predictor"]["members"] if m["name"] == "phys@mdh")
    assert block["type"] == "robot_model" and block["robot"]["key"] == "irb120_mdh"
    assert "beta3" in block["parameters"]["names"]
    loaded = CalibratedModel(doc)
    np.testing.assert_allclose(loaded.predict(paper.test.joints), cal.predict(paper.test.joints), rtol=0, atol=1e-9)
    plain = replace(paper.model, robot=replace(paper.model.robot, alternatives={}))
    cal = make_calibrator("em", members=("lm", "phys@mdh"), cv_folds=2).fit(paper.train, plain)
    assert cal.round_methods_ == ["lm"]
    assert cal.result_.extra["left_out_members"] == [{"member": "phys@mdh", "reason": "irb120 names no mdh alternative"}]


def test_em_inherits_its_members_convergence(paper):
    """A member of positive weight that stops at its iteration limit makes em not converged."""
    cal = make_calibrator("em", members=("phys",), cv_folds=2, member_options={"phys": {"max_iter": 1}})
    cal.fit(paper.train, paper.model)
    assert not cal.result_.success and "did not converge: phys" in cal.result_.message
    assert list(cal.judged_parts()) == ["member phys"]
