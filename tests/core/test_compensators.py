"""Residual-compensating methods: accuracy targets, reproducibility, weights, shapes."""
import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.methods.bp import joint_jacobian
from calib_core.methods.compensator import Compensated, compensate
from calib_core.calibrate import evaluate, prepare
from calib_core.models.robots import load_robot
from calib_core.simulate.session import simulate
from calib_core.runspec import RunSpec, Setup, Split

FAST = {"svm": {"max_iter": 60, "n_networks": 1}, "ann": {"max_iter": 60, "n_networks": 1},
        "rbf": {}, "bp": {"max_iter": 40}}


@pytest.fixture(scope="module")
def paper():
    out = []
    for seed in (0, 1):
        dataset, truth = simulate("paper", seed=seed)
        out.append(prepare(dataset, truth.robot, truth.run_spec))
    return out


@pytest.fixture(scope="module")
def real(real_position):
    return prepare(real_position, load_robot("irb120"), RunSpec(setup=Setup(tool=(0, 0, 118)), split=Split(seed=0)))


def _test_rmse(prepared, cal):
    m = evaluate(prepared, cal, "irb120").metrics
    return m["before"]["test"]["rmse"], m["after"]["test"]["rmse"]


@pytest.mark.parametrize("key", ["svm", "ann", "rbf", "bp", "sga"])
def test_paper_preset_halves_the_before_error(paper, key):
    before, after = zip(*(_test_rmse(p, make_calibrator(key, random_state=i).fit(p.train, p.model))
                          for i, p in enumerate(paper)))
    assert np.mean(after) <= np.mean(before) / 2


def test_real_data_svm_beats_lm_and_reaches_target(real):
    lm = make_calibrator("lm").fit(real.train, real.model)
    _, lm_rmse = _test_rmse(real, lm)
    svm = make_calibrator("svm").fit(real.train, real.model)
    _, svm_rmse = _test_rmse(real, svm)
    _, lm_svm_rmse = _test_rmse(real, compensate(lm, real.train, "svm", n_networks=2))
    assert svm_rmse < lm_rmse and lm_svm_rmse < lm_rmse
    assert min(svm_rmse, lm_svm_rmse) <= 0.48
    # 785 points: cross-validation keeps the paper's kernel products
    assert svm.result_.extra["features"] == "kernel_trig"
    assert set(svm.result_.extra["cv_rmse_mm"]) == {"kernel_trig", "trig"}


def test_svm_cross_validation_drops_the_kernel_products_where_they_extrapolate_badly():
    """Paper preset seed 2 (96 training poses): the q_i q_j products double the test error;
    'auto' sees that on the training set alone and takes the trig map."""
    dataset, truth = simulate("paper", seed=2)
    p = prepare(dataset, truth.robot, truth.run_spec)
    auto = make_calibrator("svm", random_state=2).fit(p.train, p.model)
    kernel = make_calibrator("svm", random_state=2, features="kernel_trig").fit(p.train, p.model)
    assert auto.result_.extra["features"] == "trig"
    assert _test_rmse(p, auto)[1] < 0.5 < 0.8 < _test_rmse(p, kernel)[1]


def test_real_data_sga_beats_lm(real):
    _, lm_rmse = _test_rmse(real, make_calibrator("lm").fit(real.train, real.model))
    sga = make_calibrator("sga", compensator_options={"n_networks": 2}).fit(real.train, real.model)
    assert _test_rmse(real, sga)[1] < lm_rmse
    assert np.array_equal(sga.result_.values, sga.geometric_.result_.values)


@pytest.mark.parametrize("key", ["svm", "ann", "rbf", "bp"])
def test_same_seed_same_result(paper, key):
    p = paper[0]
    a = make_calibrator(key, random_state=3, **FAST[key]).fit(p.train, p.model)
    b = make_calibrator(key, random_state=3, **FAST[key]).fit(p.train, p.model)
    assert np.array_equal(a.predict(p.test.joints), b.predict(p.test.joints))


@pytest.mark.parametrize("key", ["svm", "ann", "rbf", "bp"])
def test_zero_weight_is_a_removed_sample(paper, key):
    p = paper[0]
    rng = np.random.default_rng(0)
    weight = rng.uniform(0.5, 2.0, len(p.train))
    removed = rng.choice(len(p.train), 10, replace=False)
    weight[removed] = 0.0
    keep = np.flatnonzero(weight > 0)
    a = make_calibrator(key, **FAST[key]).fit(p.train, p.model, sample_weight=weight)
    b = make_calibrator(key, **FAST[key]).fit(p.train.subset(keep), p.model, sample_weight=weight[keep])
    np.testing.assert_allclose(a.predict(p.test.joints), b.predict(p.test.joints), atol=1e-6)


@pytest.mark.parametrize("key", ["svm", "ann", "rbf", "bp"])
def test_predict_shapes_cable_and_position(paper, key):
    dataset, truth = simulate("laser-tracker", seed=0)
    position = prepare(dataset, truth.robot, truth.run_spec)
    for p, dim in ((paper[0], 1), (position, 3)):
        cal = make_calibrator(key, **FAST[key]).fit(p.train, p.model)
        assert cal.predict(p.test.joints).shape == (len(p.test), dim)
        assert cal.result_.residuals.shape == (len(p.train), dim)
        assert cal.result_.values.shape == p.model.values.shape


def test_joint_jacobian_matches_finite_differences(paper):
    model = paper[0].model
    q = paper[0].train.joints[:5]
    _, J = joint_jacobian(model, q)
    h = 1e-6
    for j in range(q.shape[1]):
        dq = np.zeros_like(q)
        dq[:, j] = h
        fd = (model.predict(None, q + dq) - model.predict(None, q - dq)) / (2 * h)
        np.testing.assert_allclose(J[:, :, j], fd, atol=1e-5)


def test_compensated_reports_the_geometric_stage(paper):
    p = paper[0]
    cal = Compensated(geometric=make_calibrator("lm"), compensator=make_calibrator("rbf")).fit(p.train, p.model)
    assert cal.kind == "hybrid"
    assert np.array_equal(cal.result_.values, cal.geometric_.result_.values)
    assert _test_rmse(p, cal)[1] < _test_rmse(p, cal.geometric_)[1] * 1.5
    with pytest.raises(ValueError, match="not a residual method"):
        compensate(cal.geometric_, p.train, "lm")
