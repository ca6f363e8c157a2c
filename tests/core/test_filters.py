"""Recovery, reproducibility and sample-weight tests of the filter methods (ekf, ukf, pf, epf)."""

import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.calibrate import evaluate, prepare
from calib_core.simulate.session import simulate

FILTERS = ("ekf", "ukf", "pf", "epf")
NEAR_LM = ("ekf", "ukf", "epf")


def _test_rmse(prepared, calibrator):
    return evaluate(prepared, calibrator, "irb120").metrics["after"]["test"]["rmse"]


@pytest.fixture(scope="module")
def paper():
    """Prepared paper-preset problems and LM's test RMSE for seeds 0 and 1."""
    out = {}
    for seed in (0, 1):
        dataset, truth = simulate("paper", seed=seed)
        prepared = prepare(dataset, truth.robot, truth.run_spec)
        lm = make_calibrator("lm").fit(prepared.train, prepared.model)
        before = evaluate(prepared, lm, "irb120").metrics["before"]["test"]["rmse"]
        out[seed] = (prepared, before, _test_rmse(prepared, lm))
    return out


@pytest.mark.parametrize("key", FILTERS)
def test_recovers_paper_preset(paper, key):
    for seed, (prepared, before, lm) in paper.items():
        cal = make_calibrator(key, random_state=seed).fit(prepared.train, prepared.model)
        rmse = _test_rmse(prepared, cal)
        assert rmse <= before / 2, (key, seed, rmse, before)
        if key in NEAR_LM:
            assert rmse <= 1.5 * lm, (key, seed, rmse, lm)
        std = cal.result_.std[prepared.model.mask]
        assert np.all(np.isfinite(std)) and np.all(std > 0)
        assert cal.result_.success


@pytest.mark.parametrize("key", FILTERS)
def test_same_seed_same_result(paper, key):
    prepared = paper[0][0]
    a = make_calibrator(key, random_state=3).fit(prepared.train, prepared.model)
    b = make_calibrator(key, random_state=3).fit(prepared.train, prepared.model)
    np.testing.assert_array_equal(a.result_.values, b.result_.values)
    np.testing.assert_array_equal(a.result_.std, b.result_.std)


def test_pf_different_seed_different_result(paper):
    prepared = paper[0][0]
    a = make_calibrator("pf", random_state=0).fit(prepared.train, prepared.model)
    b = make_calibrator("pf", random_state=1).fit(prepared.train, prepared.model)
    assert not np.allclose(a.result_.values, b.result_.values, rtol=0, atol=1e-9)


@pytest.mark.parametrize("key", FILTERS)
def test_zero_weight_equals_removed_sample(paper, key):
    prepared = paper[0][0]
    train, model = prepared.train, prepared.model
    rng = np.random.default_rng(0)
    weight = rng.uniform(0.5, 2.0, len(train))
    weight[[3, 17, 40, 41, 90]] = 0.0
    keep = np.flatnonzero(weight > 0)
    options = {"n_passes": 2} if key in ("ekf", "ukf") else {"n_passes": 2, "n_particles": 200}
    zeroed = make_calibrator(key, random_state=5, **options).fit(train, model, sample_weight=weight)
    removed = make_calibrator(key, random_state=5, **options).fit(train.subset(keep), model,
                                                                   sample_weight=weight[keep])
    np.testing.assert_allclose(zeroed.result_.values, removed.result_.values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(zeroed.result_.std, removed.result_.std, rtol=1e-10, atol=0)


@pytest.mark.parametrize("key", ("ekf", "pf"))
def test_weights_change_the_estimate(paper, key):
    prepared = paper[0][0]
    weight = np.ones(len(prepared.train))
    weight[:48] = 5.0
    options = {"n_passes": 2} if key == "ekf" else {"n_passes": 2, "n_particles": 200}
    a = make_calibrator(key, **options).fit(prepared.train, prepared.model)
    b = make_calibrator(key, **options).fit(prepared.train, prepared.model, sample_weight=weight)
    assert not np.allclose(a.result_.values, b.result_.values, rtol=0, atol=1e-9)


def test_epf_keeps_the_ekf_stage(paper):
    prepared = paper[0][0]
    cal = make_calibrator("epf").fit(prepared.train, prepared.model)
    extra = cal.result_.extra
    assert extra["ekf_x"].shape == (prepared.model.n,)
    assert {h["stage"] for h in cal.result_.history} == {"ekf", "pf"}


def test_progress_reported(paper):
    prepared = paper[0][0]
    calls = []
    make_calibrator("ukf").fit(prepared.train, prepared.model, progress=lambda f, m: calls.append((f, m)))
    fractions = [f for f, _ in calls]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0
    assert any("pass" in m for _, m in calls)
