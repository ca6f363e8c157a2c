"""Progress that moves: em reports every member of every fold and of the refit, networks report
every training iteration, and the fractions only go forwards.

The wall-clock gaps between reports of all 14 methods (real data, paper preset) are measured by
benchmarks/bench_progress.py, not asserted here.
"""
import re

import numpy as np
import pytest

from calib_core.methods import make_calibrator
from calib_core.calibrate import prepare
from calib_core.simulate.session import simulate

MEMBERS = ("lm", "phys", "phys+rbf", "phys+bp", "svm")
LIGHT = {"member_options": {"rbf": {"n_centers": 16}, "svm": {"max_iter": 40, "n_networks": 2},
                            "bp": {"max_iter": 30}}, "cv_folds": 3}
REPORT = re.compile(r"^em: (?:fold (\d) of 3|refitting on the training set), member (\d) of 5 \(([^)]+)\): (.*)$")


@pytest.fixture(scope="module")
def paper():
    data, truth = simulate("paper", seed=0)
    return prepare(data, truth.robot, truth.run_spec)


def recorded(calibrator, paper) -> list[tuple[float, str]]:
    reports = []
    calibrator.fit(paper.train, paper.model, progress=lambda f, m: reports.append((f, m)))
    return reports


@pytest.fixture(scope="module")
def em_reports(paper):
    """em's reports between its "em: start" and "em: done"."""
    reports = recorded(make_calibrator("em", members=MEMBERS, **LIGHT), paper)
    assert reports[0] == (0.0, "em: start") and reports[-1] == (1.0, "em: done")
    return reports[1:-1]


def test_em_reports_each_member_of_each_fold_then_of_the_refit(em_reports):
    parsed = [(f, REPORT.match(m)) for f, m in em_reports]
    assert all(match for _, match in parsed), [m for (_, m), (_, match) in zip(em_reports, parsed) if not match][:5]
    stages = [(int(m.group(1) or 4), int(m.group(2)), m.group(3)) for _, m in parsed]
    order = list(dict.fromkeys(stages))            # first appearance of each (fold, member)
    assert order == [(k, i + 1, name) for k in (1, 2, 3, 4) for i, name in enumerate(MEMBERS)]
    for (fraction, match), (k, i, _) in zip(parsed, stages):
        low, high = (k - 1 + (i - 1) / 5) / 4, (k - 1 + i / 5) / 4     # the member's share of its fold
        assert low - 1e-12 <= fraction <= high + 1e-12, (fraction, match.group(0))
    starts = [(f, s) for (f, m), s in zip(parsed, stages) if m.group(4) == "start"]
    assert [s for _, s in starts] == order            # each member announced once, at its share's start
    assert [f for f, _ in starts] == pytest.approx([(k - 1 + (i - 1) / 5) / 4 for k, i, _ in order])


def test_em_fractions_go_forwards_and_move_within_every_member(em_reports):
    fractions = np.array([f for f, _ in em_reports])
    assert np.all(np.diff(fractions) >= 0) and fractions[-1] > 0.99
    for name in MEMBERS:     # every member's own fit reports a fraction that advances
        inside = {f for f, m in em_reports if REPORT.match(m).group(3) == name and not m.endswith(": start")}
        assert len(inside) >= 3, (name, sorted(inside))
    # a network member reports its training iterations (svm: 2 networks of at most 40 each, per fold)
    svm_fold1 = [m for _, m in em_reports if m.startswith("em: fold 1 of 3, member 5 of 5 (svm)")]
    assert any("network 1 of 2" in m for m in svm_fold1) and any("network 2 of 2" in m for m in svm_fold1)
    assert len(svm_fold1) > 40


@pytest.mark.parametrize("method, options, parts", [
    ("svm", {"features": "kernel", "n_networks": 3, "max_iter": 25}, ["network 1 of 3", "network 2 of 3", "network 3 of 3"]),
    ("ann", {"n_networks": 2, "max_iter": 25}, ["network 1 of 2", "network 2 of 2"]),
    ("bp", {"max_iter": 25}, ["bp: training the joint-error network"]),
    ("rbf", {}, ["width factor 1", "width factor 2", "width factor 4"]),
])
def test_networks_report_their_training(paper, method, options, parts):
    reports = recorded(make_calibrator(method, **options), paper)
    fractions = [f for f, _ in reports]
    assert np.all(np.diff(fractions) >= 0)
    seen = [next(i for i, (_, m) in enumerate(reports) if part in m) for part in parts]
    assert seen == sorted(seen), "the parts are reported in order"
    if method != "rbf":      # one report per training iteration, with a fraction that moves
        assert len(reports) >= 25 and len(set(fractions)) >= 25
