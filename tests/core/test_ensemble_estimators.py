"""The ensemble's members are named estimators: ``name__option`` for a member or a member's base
(names with "+" and "@"), ``base__key__option`` for a boosting round's method; ``member_options``
and ``base_options`` (model files, stored rows and scripts from before, and the form's fields)
translate to them."""
from dataclasses import replace

import numpy as np
import pytest

from calib_core.calibrate import prepare
from calib_core.methods import calibrator_class, make_calibrator
from calib_core.methods.base import clone
from calib_core.methods.constraints import OptionError, check_options
from calib_core.runspec import Method
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate

MEMBERS = ("lm", "svm", "ekf+svm", "phys3", "phys3@mdh+rbf")


@pytest.fixture(scope="module")
def small():
    data, truth = simulate(replace(PRESETS["paper"], n_poses=60), seed=7)
    return prepare(data, truth.robot, truth.run_spec)


def test_member_options_reach_every_estimator_that_runs_the_part():
    old = make_calibrator("em", members=MEMBERS, member_options={
        "svm": {"max_iter": 20}, "phys3": {"max_iter": 7}, "rbf": {"n_centers": 16}, "phys": {"max_iter": 3}})
    new = make_calibrator("em", members=MEMBERS, **{
        "svm__max_iter": 20, "ekf+svm__max_iter": 20, "phys3__max_iter": 7, "phys3@mdh__max_iter": 7,
        "phys3@mdh+rbf__n_centers": 16})
    assert old.get_params() == new.get_params()
    assert old.get_params() != make_calibrator("em", members=MEMBERS).get_params()
    params = new.get_params()
    # each role keeps its own settings: a member alone, the b of "a+b", a variant's options
    assert (params["svm__n_networks"], params["ekf+svm__n_networks"]) == (3, 1)
    assert params["phys3@mdh__harmonics"] == (1, 2, 3)
    assert make_calibrator("em", member_options=None, base_options=None).get_params() == \
        make_calibrator("em").get_params()
    # a part that no member runs: its method's options were accepted and unused, and still are
    assert make_calibrator("em", members=MEMBERS, member_options={"ann": {"max_iter": 5}}).get_params() == \
        make_calibrator("em", members=MEMBERS).get_params()


def test_base_options_are_the_base_stage():
    old = make_calibrator("em", combine="adaboost", methods=("lm", "ga"),
                          base_options={"ga": {"generations": 5}, "bp": {"max_iter": 9}})
    new = make_calibrator("em", combine="adaboost", methods=("lm", "ga"), base__ga__generations=5,
                          base__bp__max_iter=9)
    assert old.get_params() == new.get_params()
    assert (new.base["ga"].generations, new.round_method("bp").max_iter) == (5, 9)
    assert new.get_params()["base__lm__max_iter"] == make_calibrator("lm").max_iter


@pytest.mark.parametrize("options, named", [
    ({"member_options": {"phys3": {"bogus": 1}}}, "['member_options.phys3.bogus']"),   # phys3 and phys3@mdh
    ({"member_options": {"ann": {"bogus": 1}}}, "['member_options.ann.bogus']"),       # no member runs ann
    ({"base_options": {"ga": {"bogus": 1}}}, "['base_options.ga.bogus']"),
    ({"phys3+rbf__bogus": 1}, "['phys3+rbf__bogus']"),
    ({"rbf__n_centers": 16}, "['rbf__n_centers']"),             # rbf runs only as the b of phys3+rbf
    ({"lm__random_state": 1}, "['lm__random_state']"),          # the ensemble seeds its members
    ({"base__em__combine": "stack"}, "['base__em__combine']"),
])
def test_unknown_options_are_named_as_given_and_nothing_is_set(options, named):
    cal = make_calibrator("em")
    before = cal.get_params()
    with pytest.raises(ValueError, match="unknown option") as info:
        cal.set_params(**options, members=MEMBERS)
    assert named in str(info.value)
    assert cal.get_params() == before


def test_the_edge_takes_the_names_of_the_members_it_is_given():
    options = {"members": list(MEMBERS), "phys3@mdh+rbf__n_centers": 16, "phys3@mdh__max_iter": 5,
               "base__ga__generations": 30}
    assert check_options("em", options) == options
    assert Method.parse({"key": "em", "options": options}).options == options      # the CLI's --options
    cal = make_calibrator("em", **options)
    assert (cal.member("phys3@mdh+rbf").n_centers, cal.member("phys3@mdh").max_iter) == (16, 5)
    with pytest.raises(OptionError, match=r"options\.phys3@mdh\+rbf__n_centers: expected an int"):
        check_options("em", {**options, "phys3@mdh+rbf__n_centers": 0})
    with pytest.raises(OptionError, match=r"unknown option\(s\) \['phys3@mdh\+rbf__n_centers'\]"):
        check_options("em", {"phys3@mdh+rbf__n_centers": 16})              # not a default member
    # the form keeps the dicts, whose names do not depend on the member list
    cls = calibrator_class("em")
    assert {"member_options", "base_options"} <= set(cls.option_names())
    assert not any("__" in n for n in cls.option_names())
    assert cls.option_defaults()["member_options"] is None


def test_clone_copies_the_named_estimators():
    cal = make_calibrator("em", members=MEMBERS, phys3__max_iter=7, base__ga__generations=5)
    copy = clone(cal, **{"svm__max_iter": 30})
    assert copy.estimators["phys3"] is not cal.estimators["phys3"] and copy.base["ga"] is not cal.base["ga"]
    assert copy.get_params() == {**cal.get_params(), "svm__max_iter": 30}
    assert cal.member("svm").max_iter != 30


@pytest.mark.parametrize("old, new", [
    ({"members": ("lm", "phys+rbf", "phys+bp"), "member_options": {"rbf": {"n_centers": 12}, "phys": {"max_iter": 4},
                                                                   "bp": {"max_iter": 15}}},
     {"members": ("lm", "phys+rbf", "phys+bp"), "phys+rbf__n_centers": 12, "phys__max_iter": 4,
      "phys+bp__max_iter": 15}),
    ({"combine": "adaboost", "methods": ("lm", "phys"),
      "base_options": {"lm": {"max_iter": 1}, "bp": {"max_iter": 15}}},
     {"combine": "adaboost", "methods": ("lm", "phys"), "base__lm__max_iter": 1, "base__bp__max_iter": 15}),
])
def test_a_fit_by_the_old_names_is_the_fit_by_the_new(small, old, new):
    q = small.train.joints[:20]
    by_old = make_calibrator("em", cv_folds=2, random_state=3, **old).fit(small.train, small.model)
    by_new = make_calibrator("em", cv_folds=2, random_state=3, **new).fit(small.train, small.model)
    np.testing.assert_array_equal(by_old.predict(q), by_new.predict(q))
    assert by_old.result_.options == by_new.result_.options
    plain = {k: v for k, v in new.items() if k in ("members", "combine", "methods")}
    default = make_calibrator("em", cv_folds=2, random_state=3, **plain).fit(small.train, small.model)
    assert not np.allclose(default.predict(q), by_new.predict(q))      # the options reached the fit
