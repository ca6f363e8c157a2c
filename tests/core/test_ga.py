"""The genetic algorithm (ga) and GA + LM (lmga): accuracy on the paper preset and properties."""
import re

import numpy as np
import pytest

from calib_core.analysis import metrics
from calib_core.methods import make_calibrator
from calib_core.methods.ga import GeneticAlgorithm
from calib_core.methods.lmga import LMGA
from calib_core.calibrate import prepare
from calib_core.simulate.session import simulate

SEEDS = (0, 1)


@pytest.fixture(scope="module")
def problems():
    """Prepared paper-preset problems (96 train / 24 test cable poses) for SEEDS."""
    out = {}
    for seed in SEEDS:
        dataset, truth = simulate("paper", seed=seed)
        out[seed] = prepare(dataset, truth.robot, truth.run_spec)
    return out


def _rmse(prepared, predict):
    """Test-split RMSE (mm) of a predictor ``joints -> (N, 1)``."""
    e = metrics.point_errors(prepared.test.measurements, predict(prepared.test.joints))
    return float(np.sqrt(np.mean(e ** 2)))


class CountingModel:
    """Wraps a CalibrationModel and records the shape of every ``predict`` argument."""

    def __init__(self, model):
        self._model = model
        self.calls = []

    def predict(self, x, joints):
        self.calls.append(None if x is None else np.shape(x))
        return self._model.predict(x, joints)

    def __getattr__(self, name):
        return getattr(self._model, name)


def test_registry_names_the_classes():
    assert isinstance(make_calibrator("ga"), GeneticAlgorithm)
    assert isinstance(make_calibrator("lmga", ga_generations=5), LMGA)
    assert GeneticAlgorithm.kind == LMGA.kind == "geometric"


def test_ga_reaches_half_the_before_error_and_nears_lm(problems):
    before, after, lm = [], [], []
    for seed, p in problems.items():
        ga = GeneticAlgorithm(random_state=seed).fit(p.train, p.model)
        before.append(_rmse(p, lambda q: p.model.predict(None, q)))
        after.append(_rmse(p, ga.predict))
        lm.append(_rmse(p, make_calibrator("lm").fit(p.train, p.model).predict))
        assert np.all(np.isnan(ga.result_.std))
        assert ga.result_.nfev > ga.generations * 10
    assert np.mean(after) <= np.mean(before) / 2, (before, after)
    assert np.mean(after) <= 1.3 * np.mean(lm), (after, lm)


def test_lmga_matches_lm(problems):
    for seed, p in problems.items():
        lm = make_calibrator("lm").fit(p.train, p.model)
        lmga = LMGA(random_state=seed).fit(p.train, p.model)
        assert _rmse(p, lmga.predict) <= 1.5 * _rmse(p, lm.predict)
        std = lmga.result_.std[p.model.mask]
        assert np.all(np.isfinite(std)) and np.all(std > 0)
        stages = {h["stage"] for h in lmga.result_.history}
        assert stages == {"ga", "lm"}


@pytest.mark.parametrize("cls, options", [(GeneticAlgorithm, {"generations": 30}),
                                          (LMGA, {"ga_generations": 30})])
def test_same_seed_same_result_and_other_seed_differs(problems, cls, options):
    p = problems[0]
    a = cls(random_state=3).set_params(**options).fit(p.train, p.model).result_.values
    b = cls(random_state=3).set_params(**options).fit(p.train, p.model).result_.values
    np.testing.assert_array_equal(a, b)
    if cls is GeneticAlgorithm:  # LM converges both to the same optimum
        c = cls(random_state=4).set_params(**options).fit(p.train, p.model).result_.values
        assert not np.array_equal(a, c)


@pytest.mark.parametrize("cls, options", [(GeneticAlgorithm, {"generations": 40}),
                                          (LMGA, {"ga_generations": 40})])
def test_zero_weight_equals_removed_sample(problems, cls, options):
    p = problems[0]
    n = len(p.train)
    weight = np.ones(n)
    weight[[3, 17]] = 0.0
    keep = weight > 0
    zero = cls().set_params(**options).fit(p.train, p.model, sample_weight=weight).result_.values
    removed = cls().set_params(**options).fit(p.train.subset(keep), p.model).result_.values
    np.testing.assert_array_equal(zero, removed)
    weight[[3, 17]] = 5.0
    heavier = cls().set_params(**options).fit(p.train, p.model, sample_weight=weight).result_.values
    assert not np.array_equal(heavier, removed)


def test_population_is_evaluated_in_one_batched_call_per_generation(problems):
    p = problems[0]
    counting = CountingModel(p.model)
    ga = GeneticAlgorithm(generations=20, population_size=30, initial_factor=4, elite=2, surrogate=False)
    ga.fit(p.train, counting)
    # one call for the initial population, then one per generation for the 28 children
    assert counting.calls == [(120, p.model.n)] + [(28, p.model.n)] * 20


def test_elitism_keeps_the_best_and_restarts_fire(problems):
    p = problems[0]
    ga = GeneticAlgorithm(generations=60, restart_patience=1, surrogate=False).fit(p.train, p.model)
    rmse = [h["rmse"] for h in ga.result_.history]
    assert np.all(np.diff(rmse) <= 0)
    restarts = int(re.search(r"(\d+) restart\(s\)", ga.result_.message).group(1))
    assert restarts > 0, ga.result_.message
    x = ga.model_.values[p.model.mask]
    assert np.all(np.abs(x - p.model.x0) <= ga.bound_scale * p.model.scale + 1e-12)


def test_progress_is_reported(problems):
    p = problems[0]
    seen = []
    LMGA().set_params(ga_generations=20).fit(p.train, p.model, progress=lambda f, m: seen.append((f, m)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[0] == 0.0 and fractions[-1] == 1.0
    assert any(m.startswith("ga: generation") for _, m in seen)
    assert any(m.startswith("lm: iteration") for _, m in seen)


def test_surrogate_fitness_is_the_first_order_model_and_ends_on_the_true_one(problems):
    p = problems[0]
    counting = CountingModel(p.model)
    ga = GeneticAlgorithm(generations=50, refresh=10).fit(p.train, counting)
    # the true model is called only to re-score the final elite; the rest are Jacobians
    assert counting.calls[-1] == (ga.elite + 3, p.model.n) and len(counting.calls) <= 2
    assert "surrogate refreshed 6 times" in ga.result_.message
    final = _rmse(p, ga.predict)
    true = _rmse(p, GeneticAlgorithm(generations=50, surrogate=False).fit(p.train, p.model).predict)
    assert final <= 1.2 * true
    with pytest.raises(ValueError, match="refresh"):
        GeneticAlgorithm(refresh=0).fit(p.train, p.model)
