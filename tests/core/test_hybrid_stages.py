"""Hybrids are nested estimators: a stage is an estimator, its options are ``stage__option``
through deep get_params / set_params, and each hybrid's ``legacy_names`` table parses the names
it took before (model files, rows stored before run specifications, scripts)."""
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from calib_core.methods import calibrator_class, make_calibrator
from calib_core.methods.base import clone
from calib_core.methods.constraints import OptionError
from calib_core.calibrate import prepare, run_calibration
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

HYBRIDS = ("epf", "lmga", "sga")
FIXTURES = Path(__file__).parent / "fixtures" / "model_files_2026-12-18"
# A valid value other than the default, per stage option (by the option's name in its method).
OTHER = {"population_size": 40, "mutation_rate": 0.1, "features": "trig", "surrogate": False, "refit": False,
         "geometric_basis": False}


def _other(option, default):
    if option in OTHER:
        return OTHER[option]
    return default + 1 if isinstance(default, int) else default / 2


@pytest.fixture(scope="module")
def small():
    data, truth = simulate(replace(PRESETS["paper"], n_poses=60), seed=7)
    return prepare(data, truth.robot, truth.run_spec)


@pytest.mark.parametrize("key", HYBRIDS)
def test_every_legacy_name_reaches_its_stage_option(key):
    """The table names public options only, and an old name sets what its new name sets."""
    cls = calibrator_class(key)
    defaults = cls.option_defaults()
    assert cls.legacy_names
    for old, new in cls.legacy_names.items():
        if new in cls.stages:                      # a dict of that stage's options (sga)
            options = [n for n in cls.option_names() if n.startswith(f"{new}__")]
            given = {n.split("__", 1)[1]: _other(n.split("__", 1)[1], defaults[n]) for n in options}
            expected = {n: given[n.split("__", 1)[1]] for n in options}
            assert make_calibrator(key, **{old: given}).get_params() == make_calibrator(key, **expected).get_params()
            assert make_calibrator(key, **{old: None}).get_params() == make_calibrator(key).get_params()
            continue
        assert new in cls.option_names(), (old, new)
        stage, option = new.split("__", 1)
        assert old in (f"{stage}_{option}", option), (old, new)     # the old names were the flat ones
        value = _other(new.split("__", 1)[1], defaults[new])
        cal = make_calibrator(key, **{old: value})
        assert getattr(getattr(cal, stage), option) == value
        assert cal.get_params() == make_calibrator(key, **{new: value}).get_params()


# Defaults changed after the fixtures were written, given here at their value of then (an old
# file's options name only what was set, so a refit takes today's defaults).
DEFAULTS_CHANGED_SINCE = {"em": {"stack_prior": "equal", "stack_screen": None}}


@pytest.mark.parametrize("measurement", ["cable", "position"])
@pytest.mark.parametrize("key", HYBRIDS + ("em",))
def test_options_of_a_model_file_written_before_rebuild_its_estimator(key, measurement):
    """A model file written before keeps its options in the old names; refitted with them on the
    fixture's data (benchmarks/write_model_fixtures.py), the method predicts what it did then."""
    doc = json.loads((FIXTURES / f"{key}-{measurement}.json").read_text())
    check = json.loads((FIXTURES / f"{key}-{measurement}.check.json").read_text())
    preset = "paper" if measurement == "cable" else "laser-tracker"
    data, truth = simulate(replace(PRESETS[preset], n_poses=60), seed=7)
    options = {**doc["options"], **DEFAULTS_CHANGED_SINCE.get(key, {})}
    run = run_calibration(data, truth.robot, truth.run_spec.with_method(key, options))
    np.testing.assert_allclose(run.calibrator.predict(np.array(check["joints_rad"])), np.array(check["predict"]),
                               atol=1e-9, rtol=0)


@pytest.mark.parametrize("key, options, named", [
    ("epf", {"ekf_bogus": 1}, "['ekf_bogus']"),
    ("sga", {"geometric_options": {"bogus": 1}}, "['geometric_options.bogus']"),
    ("lmga", {"ga__surrogate": False}, "['ga__surrogate']"),          # not a public stage option of lmga
    ("epf", {"pf__prior_scale": 2.0}, "['pf__prior_scale']"),         # epf's cloud comes from the EKF
])
def test_unknown_options_are_named_as_given_and_nothing_is_set(key, options, named):
    cal = make_calibrator(key)
    before = cal.get_params()
    with pytest.raises(ValueError, match="unknown option") as info:
        cal.set_params(**options, random_state=3)
    assert named in str(info.value)
    assert cal.get_params() == before


def test_a_stage_given_as_an_estimator_is_the_stage(small):
    ga = make_calibrator("ga", generations=30)
    by_object = make_calibrator("lmga", ga=ga, random_state=2).fit(small.train, small.model)
    by_name = make_calibrator("lmga", ga__generations=30, random_state=2).fit(small.train, small.model)
    np.testing.assert_array_equal(by_object.result_.values, by_name.result_.values)
    assert by_object.result_.options == by_name.result_.options
    with pytest.raises(OptionError, match="options.ga: expected GeneticAlgorithm"):
        make_calibrator("lmga", ga=make_calibrator("lm")).fit(small.train, small.model)


def test_clone_copies_the_stages():
    cal = make_calibrator("epf", ekf__n_passes=2)
    copy = clone(cal, pf__n_particles=100)
    assert copy.ekf is not cal.ekf and copy.pf is not cal.pf
    assert copy.get_params() == {**cal.get_params(), "pf__n_particles": 100}
    assert cal.pf.n_particles == 500


def test_sga_fits_clones_of_its_stages(small):
    sga = make_calibrator("sga", ga__generations=20, svm__n_networks=1, svm__max_iter=20).fit(small.train, small.model)
    assert sga.geometric_ is not sga.ga and sga.compensator_ is not sga.svm
    assert not hasattr(sga.ga, "result_") and not hasattr(sga.svm, "result_")   # the stages stay options
    assert sga.geometric_.generations == 20 and sga.compensator_.n_networks == 1
