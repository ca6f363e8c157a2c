"""The Python client end to end against a real server: the whole lab loop from a script."""
import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions

import numpy as np
import pytest

from armcal_client import ArmCal, ArmCalError, Compensation, Job, JobFailed, Result, Session, Validation
from calib_core.io.writer import write_csv
from calib_core.use.model_file import CalibratedModel
from calib_core.simulate.session import simulate

from .conftest import REPO, Service


@pytest.fixture(scope="module")
def secured(tmp_path_factory):
    svc = Service(tmp_path_factory.mktemp("client"), api_token="s3cret")
    svc.start_worker(workers=1)
    yield svc
    svc.stop()


def test_the_lab_loop_from_a_script(secured, tmp_path):
    data, _ = simulate("laser-tracker", seed=2)
    write_csv(data, tmp_path / "cell3.csv")
    with pytest.raises(ArmCalError) as info:
        ArmCal(secured.url).upload(tmp_path / "cell3.csv", tool=(0, 0, 118))
    assert info.value.status == 401
    with ArmCal(secured.url, token="s3cret") as api:
        assert api.health()["status"] == "ok"
        session = api.upload(tmp_path / "cell3.csv", name="cell 3", tool=(0, 0, 118))
        assert isinstance(session, Session) and session.n_samples == 300 and session.measurement == "position"
        jobs = api.submit(session.id, ["lm", "rbf"], seed=0)
        assert all(isinstance(j, Job) and j.status == "queued" for j in jobs)
        seen = []
        done = api.wait(jobs, progress=seen.append, poll=0.1)
        assert [j.status for j in done] == ["succeeded", "succeeded"]
        assert len(seen) >= 2 and seen[-1].done and {j.id for j in seen} == {j.id for j in jobs}
        result = api.result(done[0])
        assert isinstance(result, Result) and result.test_rmse > 0 and result.parameters
        table = api.compare(done)
        assert table.best_job_id in {j.id for j in done} and sum(r.best for r in table.rows) == 1
        assert table.verdict == "best" and table.leader_job_id == table.best_job_id and table.tied_job_ids == []
        assert not any(r.tied for r in table.rows) and table.note is None
        doc = api.download_model(table.best_job_id, tmp_path / "model.json")
        model = CalibratedModel.load(tmp_path / "model.json")
        assert doc["job_id"] == table.best_job_id
        assert "armcal_flange" in api.export(table.best_job_id, "urdf", tmp_path / "m.urdf")
        q = np.degrees(data.joints[:5])
        points = np.array(api.predict(table.best_job_id, q))
        np.testing.assert_allclose(points, model.tool_positions(data.joints[:5]), atol=1e-9)
        comp = api.compensate(table.best_job_id, points + [1.0, 0.0, -0.5], q)
        assert isinstance(comp, Compensation) and comp.max_error_mm < 1e-6 and len(comp.joints_deg) == 5
        np.testing.assert_allclose(model.tool_positions(np.radians(comp.joints_deg)), points + [1.0, 0.0, -0.5],
                                   atol=1e-6)
        assert comp.summary["nominal"] == "given" and len(comp.flags) == 5 and len(comp.nominal_error_mm) == 5
        computed = api.compensate(table.best_job_id, points[:2], start_deg=q[0], max_change_deg=0.25)
        assert computed.summary["nominal"] == "computed" and computed.summary["max_change_deg"] == 0.25
        assert max(computed.nominal_error_mm) < 1e-3 and computed.max_error_mm < 1e-6
        again = api.upload(tmp_path / "cell3.csv", name="cell 3, next day", tool=(0, 0, 118))
        val = api.validate(table.best_job_id, again, keep_frame=True)
        assert isinstance(val, Validation) and val.registration["mode"] == "kept"
        best = api.result(table.best_job_id)
        assert val.metrics["test"]["rmse"] == pytest.approx(best.test_rmse, rel=1e-9)
        assert val.baseline["all"]["rmse"] > val.metrics["all"]["rmse"]
        assert any("training session itself" in w for w in val.warnings)
        registered = api.validate(table.best_job_id, again)
        assert registered.registration["mode"] == "registered" and registered.registration["change"]["rotation_deg"] < 0.1
        with pytest.raises(ArmCalError, match="session_id: no session 999999"):
            api.validate(table.best_job_id, 999999)
        (slow,) = api.submit(session.id, "ekf", options={"n_passes": 300})
        api.cancel(slow)
        with pytest.raises(JobFailed, match=f"job {slow.id} .ekf. cancelled"):
            api.wait([slow], poll=0.1)
        assert api.wait([slow], raise_on_failure=False)[0].status == "cancelled"


def test_the_client_imports_only_runtime_dependencies():
    """``import armcal_client`` works on a plain ``pip install armcal`` (no ``test`` extra)."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    runtime = {re.match(r"[A-Za-z0-9_.-]+", d).group(0).lower() for d in project["dependencies"]}
    distributions = packages_distributions()
    needed = set()
    for path in (REPO / "armcal_client").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 else []
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top != "armcal_client":
                    needed.update(d.lower() for d in distributions.get(top, [top]))
    assert needed and needed <= runtime, f"armcal_client imports {sorted(needed - runtime)}, not runtime dependencies"
