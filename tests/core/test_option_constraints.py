"""Every method declares a typed, bounded constraint for each public option (the contract);
the checks refuse what once ran forever or stored garbage, naming the option and the range."""
import pytest

from calib_core.methods import algorithm_keys, calibrator_class, make_calibrator
from calib_core.methods.base import check_options
from calib_core.methods.constraints import OptionError, check_value

KEYS = algorithm_keys()


@pytest.mark.parametrize("key", KEYS)
def test_every_option_has_a_declared_constraint(key):
    cls = calibrator_class(key)
    missing = [n for n in cls.option_names() if n not in cls.option_constraints()]
    assert not missing, (f"{key} ({cls.__name__}) declares no _parameter_constraints entry for "
                         f"{missing}: add one per option (see calib_core/methods/constraints.py)")
    extra = set(getattr(cls, "_parameter_constraints", {})) - set(cls.option_names())
    assert not extra, f"{key}: constraints for options it does not have: {sorted(extra)}"


@pytest.mark.parametrize("key", KEYS)
def test_defaults_satisfy_the_constraints(key):
    cls = calibrator_class(key)
    defaults = cls.option_defaults()
    assert check_options(key, defaults) == defaults


@pytest.mark.parametrize("key, stage_option, attribute, value", [
    ("epf", "ekf__n_passes", ("ekf", "n_passes"), 2),
    ("epf", "pf__n_particles", ("pf", "n_particles"), 300),
    ("lmga", "ga__generations", ("ga", "generations"), 30),
    ("lmga", "lm__max_iter", ("lm", "max_iter"), 20),
])
def test_stage_options_reach_the_stage(key, stage_option, attribute, value):
    cal = make_calibrator(key, **check_options(key, {stage_option: value}))
    stage, option = attribute
    assert getattr(getattr(cal, stage), option) == value


def test_ensemble_members_and_variant_options_pass():
    options = {"members": ["lm", "phys3+svm", "phys+bp"], "member_options": {"phys3": {"harmonics": [1, 2, 3]}},
               "cv_folds": 10, "combine": "select"}
    assert check_options("em", options) == options
    assert check_options("ga", {"restart_patience": 0, "surrogate": False}) == {"restart_patience": 0,
                                                                                 "surrogate": False}


def test_dict_stage_options_merge():
    cal = make_calibrator("sga", **check_options("sga", {"ga__generations": 40, "svm__n_networks": 2}))
    assert cal.ga.generations == 40 and cal.svm.n_networks == 2


@pytest.mark.parametrize("key, options, message", [
    ("lm", {"damping": -1}, "options.damping: expected a number in (0, 1e+10], got -1"),
    ("lm", {"max_iter": "many"}, "options.max_iter: expected an int in [1, 100000], got 'many'"),
    ("lm", {"max_iter": 0}, "options.max_iter: expected an int in [1, 100000], got 0"),
    ("lm", {"max_iter": 2.5}, "options.max_iter: expected an int"),
    ("lm", {"max_iter": True}, "options.max_iter: expected an int"),
    ("lm", {"xtol": float("nan")}, "options.xtol: expected a number"),
    ("lm", {"random_state": 1}, "options.random_state: the run's 'seed' sets it"),
    ("lm", {"bogus": 1}, "options: unknown option(s) ['bogus'] for lm"),
    ("ekf", {"n_passes": -1}, "options.n_passes: expected an int in [1, 1000], got -1"),
    ("ga", {"population_size": 0}, "options.population_size: expected None or an int in [4, 5000], got 0"),
    ("svm", {"n_networks": 1000000}, "options.n_networks: expected an int in [1, 50], got 1000000"),
    ("svm", {"features": "magic"}, "options.features: expected one of 'auto'"),
    ("pf", {"noise_sd": 0}, "options.noise_sd: expected a number in [0.0001, 1000], got 0"),
    ("pf", {"n_particles": 10**9}, "options.n_particles: expected an int in [10, 20000]"),
    ("epf", {"inflation": 1e300}, "options.inflation: expected a number in (0, 10000], got 1e+300"),
    ("epf", {"ekf_n_passes": 2}, "options: unknown option(s) ['ekf_n_passes'] for epf"),
    ("epf", {"ekf__n_passes": 0}, "options.ekf__n_passes: expected an int in [1, 1000], got 0"),
    ("lmga", {"ga__population_size": 0}, "options.ga__population_size: expected None or an int"),
    ("sga", {"svm__n_networks": 10**6}, "options.svm__n_networks: expected an int in [1, 50]"),
    ("ann", {"hidden": []}, "options.hidden: expected a list of 1 to 5 items"),
    ("ann", {"hidden": [10**6]}, "options.hidden: expected a list of 1 to 5 items"),
    ("rbf", {"lambdas": [-1]}, "options.lambdas: expected a list of 1 to 20 items"),
    ("em", {"methods": ["em"]}, "options.methods: expected a list of 1 to 32 method keys"),
    ("em", {"methods": []}, "options.methods: expected a list of 1 to 32 method keys"),
    ("em", {"base_options": {"lm": {"damping": -1}}}, "options.base_options.lm.damping: expected a number"),
    ("em", {"base_options": {"nope": {}}}, "options.base_options: unknown method 'nope'"),
    ("em", {"loss": "cubic"}, "options.loss: expected one of 'linear', 'square', 'exponential'"),
    ("lm", {"damping": "x" * 10**6}, "options.damping: expected a number in (0, 1e+10], got 'xxxx"),
    ("em", {"combine": "vote"}, "options.combine: expected one of 'stack', 'select', 'adaboost'"),
    ("em", {"members": ["lm", "lm"]}, "options.members: expected a list of 1 to 16 distinct members"),
    ("em", {"members": ["phys+lm"]}, "options.members: expected a list of 1 to 16 distinct members"),
    ("em", {"members": ["em"]}, "options.members: expected a list of 1 to 16 distinct members"),
    ("em", {"member_options": {"phys3": {"harmonics": [99]}}},
     "options.member_options.phys3.harmonics: expected a list of 0 to 12 items"),
    ("em", {"member_options": {"em": {}}}, "options.member_options: unknown method 'em'"),
    ("em", {"cv_folds": 1000}, "options.cv_folds: expected an int in [2, 50], got 1000"),
    ("em", {"validation_fraction": 1}, "options.validation_fraction: expected a number in [0, 1), got 1"),
    ("phys", {"harmonics": [0]}, "options.harmonics: expected a list of 0 to 12 items, each an int in [1, 12]"),
    ("phys", {"prior_sd": 0}, "options.prior_sd: expected None or a number in (0, 180], got 0"),
    ("phys", {"max_iter": 10**9}, "options.max_iter: expected an int in [1, 100000]"),
    ("ga", {"refresh": 0}, "options.refresh: expected an int in [1, 20000], got 0"),
    ("ga", {"surrogate": "yes"}, "options.surrogate: expected true or false"),
    ("sga", {"ga__refresh": 10**9}, "options.ga__refresh: expected an int in [1, 20000]"),
])
def test_bad_options_refused_naming_option_and_range(key, options, message):
    with pytest.raises(OptionError) as info:
        check_options(key, options)
    assert str(info.value).startswith(message)
    assert len(str(info.value)) < 400           # a 1 MB value is not echoed back


def test_a_method_without_constraints_is_refused_clearly():
    class Undeclared(calibrator_class("lm")):
        key = "undeclared"
        _parameter_constraints = {}
    with pytest.raises(OptionError, match="undeclared declares no constraint for this option"):
        check_options(Undeclared, {"max_iter": 5})


def test_check_value_accepts_int_for_float():
    from calib_core.methods.constraints import Interval
    assert check_value("options.x", 1, [Interval(float, 0, 2)]) == 1


@pytest.fixture(scope="module")
def small():
    from calib_core.calibrate import prepare
    from calib_core.simulate.session import simulate
    data, truth = simulate("paper", seed=0)
    return prepare(data, truth.robot, truth.run_spec)


@pytest.mark.parametrize("key, options, message", [
    ("ekf", {"n_passes": 0}, "options.n_passes: expected an int in [1, 1000], got 0"),
    ("lm", {"max_iter": "many"}, "options.max_iter: expected an int in [1, 100000], got 'many'"),
    ("epf", {"ekf_n_passes": 0}, "options.ekf__n_passes: expected an int in [1, 1000], got 0"),
    ("sga", {"geometric_options": {"generations": 0}}, "options.ga__generations: expected an int in [1, 20000]"),
    ("em", {"cv_folds": 1}, "options.cv_folds: expected an int in [2, 50], got 1"),
])
def test_fit_checks_the_options_before_any_work(small, key, options, message):
    """A calibrator built in Python gets the same check as the CLI and POST /jobs, inside fit."""
    cal = make_calibrator(key, **options)
    with pytest.raises(OptionError) as info:
        cal.fit(small.train, small.model)
    assert str(info.value).startswith(message)
    assert "result_" not in vars(cal)


@pytest.mark.parametrize("key", KEYS)
def test_predict_before_fit_raises_not_fitted(key, small):
    from calib_core.methods.base import NotFittedError
    cal = make_calibrator(key)
    with pytest.raises(NotFittedError, match=f"{key}: not fitted yet"):
        cal.predict(small.test.joints)
    assert not hasattr(cal, "result_")        # still an AttributeError for hasattr
