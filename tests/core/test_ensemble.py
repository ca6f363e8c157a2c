"""The ensemble: stacking mechanics (out-of-fold weights, refit, staged curve) and AdaBoost.R2.

Small members and folds keep this quick; the accuracy of the defaults is measured by
benchmarks/bench_accuracy.py (paper preset seeds 5-14, real data in repeated CV).
"""
import numpy as np
import pytest

from calib_core.algorithms import make_calibrator
from calib_core.algorithms.em import SHRINKAGES, convex_weights, shrunk_weights, weighted_median
from calib_core.calibrate import evaluate, prepare
from calib_core.simulate import simulate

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


def _one_se_lambda(predictions, target, folds):
    """The combiner's choice recomputed point by point (loops, no shared code but convex_weights)."""
    m, n = len(predictions), len(target)
    losses = []
    for lam in SHRINKAGES:
        per_point = np.zeros(n)
        for fold in folds:
            fit = np.setdiff1d(np.arange(n), fold)
            a = lam * convex_weights(predictions[:, fit], target[fit], np.ones(len(fit))) + (1 - lam) / m
            for i in fold:
                per_point[i] = np.sum((target[i] - sum(a[j] * predictions[j, i] for j in range(m))) ** 2)
        losses.append(per_point)
    losses = np.array(losses)
    best = np.argmin(losses.sum(axis=1))
    for j in range(len(SHRINKAGES)):
        d = losses[j] - losses[best]
        if d.mean() <= d.std(ddof=1) / np.sqrt(n):
            return SHRINKAGES[j]


def test_shrunk_weights_keep_a_clear_winner_and_average_exchangeable_members():
    rng = np.random.default_rng(1)
    target = rng.normal(0, 1, (300, 1))
    clear = np.stack([target + rng.normal(0, 0.1, target.shape), target + rng.normal(0, 0.5, target.shape)])
    a, lam = shrunk_weights(clear, target, np.ones(300), np.random.default_rng(0))
    assert lam == 1.0
    np.testing.assert_allclose(a, convex_weights(clear, target, np.ones(300)))
    # three members of the same quality on 40 points: fitted weights are noise, equal ones win
    target = rng.normal(0, 1, (40, 1))
    alike = np.stack([target + rng.normal(0, 0.3, target.shape) for _ in range(3)])
    a, lam = shrunk_weights(alike, target, np.ones(40), np.random.default_rng(0))
    assert lam <= 0.2 and np.all(np.abs(a - 1 / 3) < 0.1) and a.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_shrinkage_is_the_one_standard_error_rule(seed):
    rng = np.random.default_rng(seed)
    target = rng.normal(0, 1, (60, 2))
    predictions = np.stack([target + rng.normal(0, s, target.shape) for s in (0.2, 0.3, 0.6)])
    a, lam = shrunk_weights(predictions, target, np.ones(60), np.random.default_rng(5), folds=6)
    folds = np.array_split(np.random.default_rng(5).permutation(60), 6)
    assert lam == _one_se_lambda(predictions, target, folds)
    np.testing.assert_allclose(a, lam * convex_weights(predictions, target, np.ones(60)) + (1 - lam) / 3)


@pytest.fixture(scope="module")
def paper():
    data, truth = simulate("paper", seed=0)
    return prepare(data, truth.robot, truth.run_options)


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
    # the combiner keeps a share of the out-of-fold-optimal weights, the rest equal
    assert extra["shrinkage"] in SHRINKAGES
    if extra["shrinkage"] == 1.0:
        assert extra["oof_rmse"] <= min(m["oof_rmse"] for m in table.values()) + 1e-9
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
        assert extra["nongeometric"] == stack.fitted_["phys"].result_.extra["nongeometric"]


def test_members_share_their_base_fit(stack):
    assert stack.fitted_["phys+rbf"].base_ is stack.fitted_["phys"]
    assert stack.fitted_["phys+bp"].base is stack.fitted_["phys"]


def test_stack_no_worse_than_its_best_member_on_test(stack, paper):
    test = {n: np.sqrt(np.mean((m.predict(paper.test.joints) - paper.test.measurements) ** 2))
            for n, m in stack.fitted_.items()}
    own = np.sqrt(np.mean((stack.predict(paper.test.joints) - paper.test.measurements) ** 2))
    assert own <= 1.05 * min(test.values()), (own, test)


def test_a_network_alone_and_a_network_on_a_member_get_their_own_settings(paper):
    """svm alone keeps its 5 networks (sine-cosine features); svm on lm's residual runs light;
    a user's member_options for "svm" reach both."""
    cal = make_calibrator("em", members=("lm", "lm+svm", "svm"), cv_folds=2,
                          member_options={"svm": {"max_iter": 20}}).fit(paper.train, paper.model)
    alone, on_lm = cal.fitted_["svm"], cal.fitted_["lm+svm"]
    assert (alone.n_networks, alone.features, alone.max_iter) == (5, "trig", 20)
    assert (on_lm.n_networks, on_lm.features, on_lm.max_iter) == (1, "trig", 20)
    assert len(alone.residual_model_.thetas_) == 5 and len(on_lm.residual_model_.thetas_) == 1
    assert on_lm.base_ is cal.fitted_["lm"]


def test_select_keeps_the_lowest_out_of_fold_member(paper):
    cal = make_calibrator("em", combine="select", members=("lm", "phys"), cv_folds=3).fit(paper.train, paper.model)
    table = cal.result_.extra["members"]
    best = min(table, key=lambda m: m["oof_rmse"])
    assert [m["weight"] for m in table] == [1.0 if m is best else 0.0 for m in table]


def test_bad_options_name_themselves(paper):
    with pytest.raises(ValueError, match="combine"):
        make_calibrator("em", combine="vote").fit(paper.train, paper.model)
    with pytest.raises(ValueError, match="unknown"):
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
