"""One contract suite over every method (scikit-learn's parametrize_with_checks, for calibrators).

Each check runs every registered method on a small simulated session (cable and position):
fit returns self, the same seed gives the same result, a zero sample weight equals removing the
sample, predictions have the measurement's shape and units, options round-trip through
get_params, and the test split never enters fitting.
"""
from dataclasses import replace

import numpy as np
import pytest

from calib_core.methods import algorithm_keys, make_calibrator
from calib_core.calibrate import prepare, run_calibration
from calib_core.io.dataset import Dataset
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

# Lighter settings so the suite stays quick; accuracy is checked elsewhere with the defaults.
FAST_NET = {"n_networks": 1, "max_iter": 60}
FAST = {
    "pf": {"n_particles": 200, "n_passes": 3},
    "epf": {"n_particles": 200, "n_passes": 2},
    "ga": {"generations": 60},
    "lmga": {"ga_generations": 30},
    "svm": FAST_NET,
    "ann": FAST_NET,
    "bp": {"max_iter": 60},
    "sga": {"geometric_options": {"generations": 40}, "compensator_options": FAST_NET},
    "em": {"members": ("lm", "phys", "phys+rbf"), "cv_folds": 3},
}
KEYS = algorithm_keys()


@pytest.fixture(scope="module", params=["cable", "position"])
def problem(request):
    preset = "paper" if request.param == "cable" else "laser-tracker"
    data, truth = simulate(replace(PRESETS[preset], n_poses=60), seed=7)
    return data, truth, prepare(data, truth.robot, truth.run_spec)


def fit(key, p, seed=0, **kw):
    return make_calibrator(key, random_state=seed, **FAST.get(key, {})).fit(p.train, p.model, **kw)


@pytest.mark.parametrize("key", KEYS)
def test_fit_returns_self_and_predicts_in_mm(key, problem):
    data, truth, p = problem
    cal = make_calibrator(key, **FAST.get(key, {}))
    assert cal.fit(p.train, p.model) is cal
    pred = cal.predict(p.test.joints)
    assert pred.shape == (len(p.test), p.model.dim) and np.all(np.isfinite(pred))
    # units: within a few mm of what the sensor read (not metres, not radians)
    assert np.sqrt(np.mean((pred - p.test.measurements) ** 2)) < 5.0
    r = cal.result_
    assert r.values.shape == p.model.values.shape and r.std.shape == p.model.values.shape
    assert r.residuals.shape == (len(p.train), p.model.dim) and r.fit_seconds > 0
    assert r.algorithm == key and r.options == cal.get_params()


@pytest.mark.parametrize("key", KEYS)
def test_same_seed_same_result(key, problem):
    _, _, p = problem
    a, b = fit(key, p, seed=3), fit(key, p, seed=3)
    np.testing.assert_array_equal(a.predict(p.test.joints), b.predict(p.test.joints))
    np.testing.assert_array_equal(a.result_.values, b.result_.values)


@pytest.mark.parametrize("key", KEYS)
def test_zero_weight_equals_removing_the_sample(key, problem):
    _, _, p = problem
    w = np.ones(len(p.train))
    drop = [1, 5, 11]
    w[drop] = 0.0
    weighted = fit(key, p, sample_weight=w)
    keep = np.flatnonzero(w)
    train = p.train.subset(keep)
    removed = make_calibrator(key, random_state=0, **FAST.get(key, {})).fit(train, p.model)
    # equal to 0.1 um: iterative optimisers may round differently over a shorter sum (L-BFGS on
    # svm's trig network drifts by 16 nm over 60 iterations); a mishandled weight moves um to mm
    np.testing.assert_allclose(weighted.predict(p.test.joints), removed.predict(p.test.joints),
                               rtol=0, atol=1e-4)


@pytest.mark.parametrize("key", KEYS)
def test_options_round_trip(key):
    cal = make_calibrator(key, **FAST.get(key, {}))
    again = make_calibrator(key, **cal.get_params())
    assert again.get_params() == cal.get_params()
    with pytest.raises(ValueError, match="unknown option"):
        make_calibrator(key, no_such_option=1)


@pytest.mark.parametrize("key", KEYS)
def test_test_split_never_enters_fitting(key, problem):
    data, truth, _ = problem
    corrupted = data.measurements.copy()
    corrupted[data.split == "test"] += 50.0
    spoiled = Dataset(joints=data.joints, measurements=corrupted, measurement=data.measurement,
                      split=data.split)
    a = run_calibration(data, truth.robot, truth.run_spec.with_method(key, FAST.get(key)))
    b = run_calibration(spoiled, truth.robot, truth.run_spec.with_method(key, FAST.get(key)))
    test = a.prepared.test
    np.testing.assert_array_equal(a.calibrator.predict(test.joints), b.calibrator.predict(test.joints))
    assert a.metrics["after"]["train"] == b.metrics["after"]["train"]
