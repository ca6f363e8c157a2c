"""The stop check travels with the progress callback passed to ``fit`` (no module-level hook):
loops that report nothing call ``progress.check()``, through every share of the work."""
from dataclasses import replace

import pytest

from calib_core.methods import make_calibrator
from calib_core.methods.base import Share, Silent, check_stop, share
from calib_core.calibrate import prepare
from calib_core.simulate.presets import PRESETS
from calib_core.simulate.session import simulate


class Stop(Exception):
    pass


class Watch:
    """A progress callback that records reports and checks; ``check`` raises from call ``stop_at``."""

    def __init__(self, stop_at=None):
        self.reports, self.checks, self.stop_at = [], 0, stop_at

    def __call__(self, fraction, message):
        self.reports.append((fraction, message))

    def check(self):
        self.checks += 1
        if self.stop_at is not None and self.checks >= self.stop_at:
            raise Stop


@pytest.fixture(scope="module")
def small():
    data, truth = simulate(replace(PRESETS["paper"], n_poses=60), seed=7)
    return prepare(data, truth.robot, truth.run_spec)


def test_shares_keep_the_check_and_report_their_part():
    watch = Watch(stop_at=2)
    part = share(share(watch, 0.5, 1.0, "a: "), 0.0, 0.5, "b: ")
    part(0.5, "x")
    assert watch.reports == [(0.625, "a: b: x")]
    check_stop(part)
    with pytest.raises(Stop):
        check_stop(part)
    assert share(None, 0.0, 1.0) is None
    check_stop(None)
    check_stop(lambda fraction, message: None)          # a plain callback has no check
    Silent(watch)(0.3, "not shown")
    assert len(watch.reports) == 1 and isinstance(part, Share)


def test_a_network_training_stops_at_the_check(small):
    watch = Watch(stop_at=5)
    cal = make_calibrator("svm", n_networks=1, max_iter=200)
    with pytest.raises(Stop):
        cal.fit(small.train, small.model, progress=watch)
    assert watch.checks == 5


def test_a_part_that_reports_nothing_still_checks(small):
    """The boosting round's compensator reports no progress; its training still checks."""
    watch = Watch()
    make_calibrator("em", combine="adaboost", methods=("lm",), member_compensator="svm",
                    base_options={"svm": {"n_networks": 1, "max_iter": 20}}).fit(small.train, small.model,
                                                                                progress=watch)
    assert watch.checks >= 20
    assert not any("svm" in m for _, m in watch.reports)
    stopped = Watch(stop_at=3)
    with pytest.raises(Stop):
        make_calibrator("em", combine="adaboost", methods=("lm",), member_compensator="svm",
                        base_options={"svm": {"n_networks": 1, "max_iter": 20}}).fit(small.train, small.model,
                                                                                    progress=stopped)
