"""The boosting ensemble: weighted median, AdaBoost.R2 mechanics, and accuracy on the paper preset."""
import numpy as np
import pytest

from calib_core.algorithms import BASE_METHODS, make_calibrator
from calib_core.algorithms.em import weighted_median
from calib_core.calibrate import evaluate, prepare
from calib_core.simulate import simulate


def test_weighted_median():
    values = np.array([[1.0], [2.0], [10.0]])
    assert weighted_median(values, np.array([1.0, 1.0, 1.0]))[0] == 2.0
    assert weighted_median(values, np.array([3.0, 1.0, 1.0]))[0] == 1.0
    assert weighted_median(values, np.array([0.0, 1.0, 2.0]))[0] == 10.0
    per_point = weighted_median(np.array([[[1.0, 5.0]], [[3.0, 4.0]], [[2.0, 6.0]]]), np.ones(3))
    np.testing.assert_array_equal(per_point, [[2.0, 5.0]])


@pytest.fixture(scope="module")
def paper():
    data, truth = simulate("paper", seed=0)
    return prepare(data, truth.robot, truth.run_options)


def test_rounds_votes_and_staged_predictions(paper):
    cal = make_calibrator("em", methods=("lm", "ukf", "rbf"), member_compensator=None).fit(paper.train, paper.model)
    rounds = cal.result_.extra["rounds"]
    assert [r["method"] for r in rounds] == ["lm", "ukf", "rbf"]
    for r in rounds:   # Drucker: beta = Lbar / (1 - Lbar), vote = log(1 / beta)
        assert 0 < r["average_loss"] < 0.5
        assert r["vote"] == pytest.approx(np.log((1 - r["average_loss"]) / r["average_loss"]))
    staged = list(cal.staged_predict(paper.test.joints))
    assert len(staged) == 3
    np.testing.assert_array_equal(staged[0], cal.estimators_[0].predict(paper.test.joints))
    np.testing.assert_array_equal(staged[-1], cal.predict(paper.test.joints))
    run = evaluate(paper, cal, "irb120")
    assert [r["round"] for r in run.rounds] == [1, 2, 3]
    assert run.to_dict()["ensemble_rounds"][2]["test"]["rmse"] == run.metrics["after"]["test"]["rmse"]
    assert cal.result_.extra["consensus_members"] == ["lm", "ukf"]


def test_reweighting_focuses_the_next_round_on_hard_points(paper):
    cal = make_calibrator("em", methods=("lm", "lm"), member_compensator=None)
    cal.fit(paper.train, paper.model)
    first, second = cal.estimators_
    # the second LM saw non-uniform weights, so it lands elsewhere than the first
    assert not np.allclose(first.result_.values, second.result_.values)
    e = np.abs(paper.train.measurements - first.predict(paper.train.joints))[:, 0]
    r2 = second.predict(paper.train.joints)[:, 0] - paper.train.measurements[:, 0]
    worst = np.argsort(e)[-10:]
    assert np.mean(np.abs(r2[worst])) < np.mean(e[worst])


def test_consensus_parameters_are_the_vote_weighted_median(paper):
    cal = make_calibrator("em", methods=("lm", "ekf", "ukf"), member_compensator=None).fit(paper.train, paper.model)
    stack = np.stack([c.result_.values for c in cal.estimators_])
    np.testing.assert_array_equal(cal.result_.values, weighted_median(stack, cal.votes_))
    np.testing.assert_array_equal(cal.model_.values, cal.result_.values)


def test_em_is_at_least_as_good_as_its_best_base_method():
    """Paper preset, seeds 0-2, mean test RMSE (the benchmark shows seeds 0-4)."""
    base = {m: [] for m in BASE_METHODS}
    ensemble = []
    for seed in range(3):
        data, truth = simulate("paper", seed=seed)
        p = prepare(data, truth.robot, truth.run_options)
        for m in BASE_METHODS:
            cal = make_calibrator(m, random_state=seed).fit(p.train, p.model)
            base[m].append(evaluate(p, cal, "irb120").metrics["after"]["test"]["rmse"])
        em = make_calibrator("em", random_state=seed).fit(p.train, p.model)
        ensemble.append(evaluate(p, em, "irb120").metrics["after"]["test"]["rmse"])
    best = min(np.mean(v) for v in base.values())
    assert np.mean(ensemble) <= best, (np.mean(ensemble), {m: np.mean(v) for m, v in base.items()})
