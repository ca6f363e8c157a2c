"""The run specification: one parse for CLI flags, upload fields and POST bodies."""
import json
from dataclasses import replace

import pytest

from calib_core.calibrate import prepare
from calib_core.cli.main import main
from calib_core.runspec import Checks, Identify, RunSpec, Setup, SpecError, Split
from calib_core.simulate.session import simulate


def test_round_trip():
    spec = RunSpec.parse({"setup": {"anchor": "1,2,3", "tool": [0, 0, 100], "fix_anchor": True},
                          "split": {"seed": 3, "test_fraction": 0.25},
                          "method": {"key": "epf", "options": {"ekf__n_passes": 2}},
                          "identify": {"drop_near_degenerate": "auto"}})
    assert spec.setup.anchor == (1.0, 2.0, 3.0) and spec.setup.fix_anchor
    assert spec.identify.drop_near_degenerate == "auto"
    assert RunSpec.parse(json.loads(json.dumps(spec.to_dict()))) == spec
    # a row stored before 'identify' existed parses to the default, and 'off' turns it off
    assert RunSpec.parse({"split": {"seed": 1}}).identify.drop_near_degenerate == "auto"
    assert RunSpec.parse({"identify": {"drop_near_degenerate": "off"}}).identify.drop_near_degenerate == "off"
    assert RunSpec.parse({"checks": {"max_change_mm": 2}}).checks == Checks(max_change_mm=2.0)


@pytest.mark.parametrize("data, message", [
    ({"setup": {"anchor": "nan,0,0"}}, "anchor: expected three finite numbers"),
    ({"setup": {"anchor": "1,2"}}, "anchor: expected three finite numbers"),
    ({"setup": {"anchor": [1, 2, True]}}, "anchor: expected three finite numbers"),
    ({"setup": {"anchor": "1e9,0,0"}}, "anchor: expected three finite numbers 'x,y,z' in mm (each within 100000)"),
    ({"setup": {"tool": "a,b,c"}}, "tool: expected three finite numbers"),
    ({"setup": {"tool": "inf,0,0"}}, "tool: expected three finite numbers"),
    ({"setup": {"fix_anchor": True}}, "fix_anchor: true needs an anchor"),
    ({"setup": {"fix_tool": "maybe"}}, "fix_tool: expected true or false"),
    ({"setup": {"colour": 1}}, "setup: unknown field(s) ['colour']"),
    ({"split": {"seed": -1}}, "seed: expected an int in [0, 4294967295], got -1"),
    ({"split": {"seed": 1.5}}, "seed: expected an int"),
    ({"split": {"test_fraction": 0.95}}, "test_fraction: expected a number in [0, 0.9], got 0.95"),
    ({"split": {"test_fraction": "half"}}, "test_fraction: expected a number in [0, 0.9]"),
    ({"method": {"key": "magic"}}, "algorithm: unknown 'magic'"),
    ({"method": {"key": "lm", "options": {"max_iter": 0}}}, "options.max_iter: expected an int in [1, 100000]"),
    ({"identify": {"drop_near_degenerate": -0.1}}, "drop_near_degenerate: expected a reading noise in mm"),
    ({"identify": {"drop_near_degenerate": True}}, "drop_near_degenerate: expected a reading noise in mm"),
    ({"identify": {"drop_near_degenerate": "inf"}}, "drop_near_degenerate: expected a reading noise in mm"),
    ({"identify": {"noise": 1}}, "identify: unknown field(s) ['noise']"),
    ({"checks": {"max_change_mm": 0}}, "max_change_mm: expected a number in (0, 10000], got 0"),
    ({"checks": {"max_change_deg": "big"}}, "max_change_deg: expected a number in (0, 180]"),
    ({"checks": {"max_change_deg": True}}, "max_change_deg: expected a number in (0, 180]"),
    ({"checks": {"limit": 1}}, "checks: unknown field(s) ['limit']"),
    ({"extra": {}}, "spec: unknown field(s) ['extra']"),
    ({"setup": []}, "setup: expected an object"),
])
def test_bad_spec_fields_named(data, message):
    with pytest.raises(SpecError) as info:
        RunSpec.parse(data)
    assert str(info.value).startswith(message)


def test_test_fraction_with_split_column_refused():
    with pytest.raises(SpecError, match="test_fraction: the data has a split column"):
        Split(test_fraction=0.3).fraction_for(True)
    assert Split().fraction_for(True) == 0.2 and Split(test_fraction=0.1).fraction_for(False) == 0.1


def test_prepare_takes_the_spec_and_check():
    data, truth = simulate("paper", seed=0)
    spec = replace(truth.run_spec, split=Split(seed=4), identify=Identify(0.3))
    prepared = prepare(replace(data, split=None), truth.robot, spec)
    assert prepared.spec == spec and prepared.test_fraction == 0.2
    assert len(prepared.test) == 24 and prepared.model.identify_noise == 0.3
    with pytest.raises(SpecError, match="fix_anchor"):
        RunSpec(setup=Setup(fix_anchor=True)).check()
    with pytest.raises(SpecError, match="drop_near_degenerate"):
        RunSpec(identify=Identify("sometimes")).check()


@pytest.fixture(scope="module")
def csv(tmp_path_factory):
    from calib_core.io.writer import write_csv
    from calib_core.simulate.session import simulate
    path = tmp_path_factory.mktemp("spec") / "paper.csv"
    write_csv(simulate("paper", seed=0)[0], path)
    return str(path)


@pytest.mark.parametrize("flags, message", [
    (["--anchor", "nan,0,0"], "anchor: expected three finite numbers"),
    (["--fix-anchor"], "fix_anchor: true needs an anchor"),
    (["--options", '{"max_iter": "many"}'], "options.max_iter: expected an int in [1, 100000], got 'many'"),
    (["--options", '{"damping": -1}'], "options.damping: expected a number in (0, 1e+10], got -1"),
    (["--options", "{not json"], "options: not valid JSON"),
    (["--test-fraction", "0.3"], "test_fraction: the data has a split column"),
    (["--algorithm", "ekf", "--options", '{"n_passes": -1}'], "options.n_passes: expected an int in [1, 1000]"),
])
def test_cli_refuses_like_the_api(csv, flags, message, capsys):
    assert main(["calibrate", csv, *flags]) == 2
    assert f"armcal: error: {message}" in capsys.readouterr().err
