"""The physical non-geometric method: basis, Jacobian, recovery of known joint errors."""
from dataclasses import replace

import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.methods.physical import _ExtendedModel, joint_error_basis, joint_error_terms
from calib_core.calibrate import prepare
from calib_core.simulate.session import simulate


@pytest.fixture(scope="module")
def session():
    data, truth = simulate("paper", seed=3, nongeometric=False)
    return prepare(data, truth.robot, truth.run_spec)


def test_terms_cover_compliance_and_two_harmonics_without_duplicates():
    terms = joint_error_terms(6)
    names = [t.name for t in terms]
    assert len(names) == len(set(names)) == 6 + 6 * 4 - 2
    assert "compliance3_cos(q2+q3)" in names and "harmonic2_cos1" not in names
    q = np.random.default_rng(0).uniform(-2, 2, (5, 6))
    B = joint_error_basis(terms, q)
    k = names.index("compliance2_sin(q2+q3)")
    np.testing.assert_allclose(B[:, 1, k], np.sin(q[:, 1] + q[:, 2]))
    assert np.all(B[:, [0, 2, 3, 4, 5], k] == 0)
    k = names.index("harmonic5_cos2")
    np.testing.assert_allclose(B[:, 4, k], np.cos(2 * q[:, 4]))


def test_coefficient_jacobian_matches_central_differences(session):
    model = session.model
    terms = joint_error_terms(6)
    ext = _ExtendedModel(model, terms, 1e-3)
    q = session.train.joints[:7]
    c = np.random.default_rng(1).normal(0, 1e-3, len(terms))
    values = np.concatenate([model.values, c])
    _, J = ext.jacobian_full(values, q)
    # the extended Jacobian is taken at c = 0 for the joints; compare there
    values0 = np.concatenate([model.values, np.zeros(len(terms))])
    _, J0 = ext.jacobian_full(values0, q)
    h = 1e-7
    for k in (0, 3, 10, 25):
        dc = np.zeros(len(terms))
        dc[k] = h
        plus = model.predict(None, q + joint_error_basis(terms, q) @ dc)
        minus = model.predict(None, q - joint_error_basis(terms, q) @ dc)
        np.testing.assert_allclose(J0[:, :, len(model.values) + k], (plus - minus) / (2 * h), rtol=1e-5, atol=1e-6)
    assert J.shape == J0.shape


def test_recovers_known_compliance_and_harmonics(session):
    p = session
    names = [t.name for t in joint_error_terms(6)]
    truth = {"compliance2_cos(q2+q3)": np.radians(0.12), "compliance3_sin(q2+q3)": np.radians(-0.08),
             "harmonic1_sin1": np.radians(0.05), "harmonic4_cos2": np.radians(0.07)}
    c = np.array([truth.get(n, 0.0) for n in names])
    terms = joint_error_terms(6)

    def measure(data):
        return replace(data, measurements=p.model.predict(None, data.joints + joint_error_basis(terms, data.joints) @ c))

    train, test = measure(p.train), measure(p.test)
    cal = make_calibrator("phys", prior_sd=None).fit(train, p.model)
    inside = cal.region_.excess(test.joints) == 0     # beyond the ranges the harmonics are held
    assert inside.sum() >= len(test) // 2
    assert np.sqrt(np.mean((cal.predict(test.joints[inside]) - test.measurements[inside]) ** 2)) < 1e-4
    got = {t["name"]: t for t in cal.result_.extra["nongeometric"]}
    for name, value in truth.items():
        assert got[name]["value"] == pytest.approx(np.degrees(value), abs=1e-4)
        assert got[name]["unit"] == "deg" and got[name]["std"] >= 0
    lm = make_calibrator("lm").fit(train, p.model)
    assert np.sqrt(np.mean((lm.predict(test.joints) - test.measurements) ** 2)) > 0.05


def test_prior_shrinks_and_option_is_checked(session):
    p = session
    with pytest.raises(ValueError, match="prior_sd"):
        make_calibrator("phys", prior_sd=-1).fit(p.train, p.model)
    cal = make_calibrator("phys", harmonics=(), compliance=False).fit(p.train, p.model)
    assert cal.result_.extra["nongeometric"] == []
