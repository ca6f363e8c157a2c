"""The bad-input corpus against the real service: each case names its expected status and the
start (or a part) of its ``detail``; nothing is stored by a refused request.

Findings of issue 12 reproduced here: options never checked at submit (``max_iter: "many"``
accepted with 201, ``damping: -1`` looping forever, ``n_networks: 1000000``, ``pf noise_sd 0``,
``epf inflation 1e300``, a 20 MB options string), NaN / Infinity in the body (the 422 failed
to serialise), JSON nested 100,000 deep (RecursionError 500), identical rows, non-positive cable
lengths, radians and metres uploaded as degrees and mm, 28-38 rows accepted and then every job
failing, ``test_fraction`` silently ignored for a file with a split column, ``fix_anchor``
without an anchor, ``anchor nan,0,0``.
"""
import json
import math

import pytest

HEADER = "q1,q2,q3,q4,q5,q6,L\n"


def _csv(paper, n=None, angle=math.degrees, length=1.0, edit=None, header=HEADER, split=False):
    joints, lengths = paper[0].joints.tolist(), paper[0].measurements.tolist()
    rows = []
    for i, (q, m) in enumerate(zip(joints, lengths)):
        cells = [repr(angle(v)) for v in q] + [repr(m[0] * length)]
        if split:
            cells.append("test" if i % 5 == 0 else "train")
        rows.append(cells)
    rows = rows[:n]
    if edit is not None:
        edit(rows)
    return (header + "\n".join(",".join(r) for r in rows) + "\n").encode()


def _set(row, col, value):
    def edit(rows):
        rows[row][col] = value
    return edit


def _identical(rows):
    rows[:] = [rows[0][:] for _ in rows]


# --- uploads: (fields, content builder, status, detail part) --------------------------------------
UPLOADS = {
    "identical_rows": ({}, lambda p: _csv(p, edit=_identical), 422,
                       "file: row 2: it repeats row 1; only 1 distinct pose(s) among 120 rows"),
    "zero_cable_length": ({}, lambda p: _csv(p, edit=_set(6, 6, "0")), 422,
                          "file: row 7, column 'L': a cable length must be positive, got 0 mm"),
    "negative_cable_length": ({}, lambda p: _csv(p, edit=_set(3, 6, "-12.5")), 422,
                              "file: row 4, column 'L': a cable length must be positive, got -12.5 mm"),
    "radians_declared_degrees": ({}, lambda p: _csv(p, angle=float), 422,
                                 "the angles look like radians, not the declared degrees; give angle_unit=rad"),
    "metres_declared_mm": ({}, lambda p: _csv(p, length=1e-3), 422,
                           "the lengths look like metres, not the declared mm; give length_unit=m"),
    "mm_declared_metres": ({"length_unit": "m"}, lambda p: _csv(p, length=1e3), 422,
                           "the lengths look like mm, not the declared metres; give length_unit=mm"),
    "degrees_declared_radians": ({"angle_unit": "rad"}, lambda p: _csv(p, angle=lambda v: math.degrees(v) * 10), 422,
                                 "the angles look like degrees, not the declared radians"),
    "rad_and_m_as_defaults": ({}, lambda p: _csv(p, angle=float, length=1e-3), 422, "look like radians"),
    "too_few_rows_for_default_split": ({}, lambda p: _csv(p, n=33), 422,
                                       "file: too few readings: 33 rows, of which a test fraction of 0.2 leaves 26 "
                                       "training rows (26 readings), but 31 parameters to identify; upload at "
                                       "least 39 rows"),
    "too_few_rows_38": ({}, lambda p: _csv(p, n=38), 422, "upload at least 39 rows"),
    "json_nested_deep": ({}, lambda p: b"[" * 100_000 + b"]" * 100_000, 422, "file:"),
    "json_nested_deep_object": ({}, lambda p: b'{"samples": ' + b"[" * 50_000 + b"]" * 50_000 + b"}", 422, "file:"),
    "anchor_nan": ({"anchor": "nan,0,0"}, lambda p: _csv(p), 422, "anchor: expected three finite numbers 'x,y,z' in mm"),
    "anchor_inf": ({"anchor": "inf,0,0"}, lambda p: _csv(p), 422, "anchor: expected three finite numbers"),
    "anchor_huge": ({"anchor": "1e12,0,0"}, lambda p: _csv(p), 422, "anchor: expected three finite numbers 'x,y,z' in mm (each within 100000)"),
    "anchor_two_values": ({"anchor": "1,2"}, lambda p: _csv(p), 422, "anchor: expected three finite numbers"),
    "anchor_words": ({"anchor": "a,b,c"}, lambda p: _csv(p), 422, "anchor: expected three finite numbers"),
    "tool_nan": ({"tool": "0,nan,100"}, lambda p: _csv(p), 422, "tool: expected three finite numbers"),
    "fix_anchor_without_anchor": ({"fix_anchor": True}, lambda p: _csv(p), 422, "fix_anchor: true needs an anchor"),
    "nan_cell": ({}, lambda p: _csv(p, edit=_set(9, 6, "nan")), 422, "file: row 10 (line 11), column 'L'"),
    "inf_cell": ({}, lambda p: _csv(p, edit=_set(9, 2, "inf")), 422, "file: row 10 (line 11), column 'q3'"),
    "empty_file": ({}, lambda p: b"", 422, "file:"),
    "header_only": ({}, lambda p: HEADER.encode(), 422, "file:"),
    "unknown_robot_id": ({"robot": "999999"}, lambda p: _csv(p), 422, "robot: unknown robot '999999'"),
    "bad_angle_unit": ({"angle_unit": "grad"}, lambda p: _csv(p), 422, None),
    "bad_measurement": ({"measurement": "laser"}, lambda p: _csv(p), 422, None),
    "name_too_long": ({"name": "n" * 201}, lambda p: _csv(p), 422, None),
}


@pytest.mark.parametrize("case", list(UPLOADS))
def test_bad_upload(service, paper, case):
    fields, build, status, detail = UPLOADS[case]
    before = service.client.get("/sessions").json()["count"]
    r = service.upload(build(paper), filename="data.json" if case.startswith("json") else "data.csv", **fields)
    assert r.status_code == status, r.text
    body = r.json()
    if detail is not None:
        assert detail in body["detail"], body["detail"]
    assert service.client.get("/sessions").json()["count"] == before


def test_units_intended_accepts_the_odd_units(service, paper):
    """The plausibility check can be overridden by saying the units are intended."""
    r = service.upload(_csv(paper, angle=float), name="tiny angles on purpose", units_intended=True)
    assert r.status_code == 201, r.text


def test_upload_body_over_limit_is_413_before_parsing(service):
    r = service.client.post("/sessions", files={"file": ("big.csv", b"0" * 400_000)}, data={"robot": "irb120"})
    assert r.status_code == 413 and r.json()["detail"] == "file: larger than the upload limit of 200000 bytes"


# --- POST /jobs: (body without session_id, status, detail part) -----------------------------------
JOBS = {
    "lm_damping_negative": ({"algorithm": "lm", "options": {"damping": -1}}, 422,
                            "options.damping: expected a number in (0, 1e+10], got -1"),
    "lm_max_iter_text": ({"algorithm": "lm", "options": {"max_iter": "many"}}, 422,
                         "options.max_iter: expected an int in [1, 100000], got 'many'"),
    "lm_max_iter_zero": ({"algorithm": "lm", "options": {"max_iter": 0}}, 422,
                         "options.max_iter: expected an int in [1, 100000], got 0"),
    "lm_max_iter_float": ({"algorithm": "lm", "options": {"max_iter": 10.5}}, 422, "options.max_iter: expected an int"),
    "lm_max_iter_bool": ({"algorithm": "lm", "options": {"max_iter": True}}, 422, "options.max_iter: expected an int"),
    "lm_max_iter_null": ({"algorithm": "lm", "options": {"max_iter": None}}, 422, "options.max_iter: expected an int"),
    "ekf_n_passes_negative": ({"algorithm": "ekf", "options": {"n_passes": -1}}, 422,
                              "options.n_passes: expected an int in [1, 1000], got -1"),
    "ga_population_zero": ({"algorithm": "ga", "options": {"population_size": 0}}, 422,
                           "options.population_size: expected None or an int in [4, 5000], got 0"),
    "ga_generations_huge": ({"algorithm": "ga", "options": {"generations": 10**9}}, 422,
                            "options.generations: expected an int in [1, 20000]"),
    "svm_n_networks_million": ({"algorithm": "svm", "options": {"n_networks": 1000000}}, 422,
                               "options.n_networks: expected an int in [1, 50], got 1000000"),
    "svm_features_unknown": ({"algorithm": "svm", "options": {"features": "fourier"}}, 422,
                             "options.features: expected one of 'auto'"),
    "pf_noise_sd_zero": ({"algorithm": "pf", "options": {"noise_sd": 0}}, 422,
                         "options.noise_sd: expected a number in [0.0001, 1000], got 0"),
    "pf_particles_huge": ({"algorithm": "pf", "options": {"n_particles": 10**8}}, 422,
                          "options.n_particles: expected an int in [10, 20000]"),
    "epf_inflation_1e300": ({"algorithm": "epf", "options": {"inflation": 1e300}}, 422,
                            "options.inflation: expected a number in (0, 10000], got 1e+300"),
    "epf_old_prefix_name": ({"algorithm": "epf", "options": {"ekf_n_passes": 2}}, 422,
                            "options: unknown option(s) ['ekf_n_passes'] for epf"),
    "epf_stage_option_bad": ({"algorithm": "epf", "options": {"ekf__noise_sd": -1}}, 422,
                             "options.ekf__noise_sd: expected a number in (0, 1000], got -1"),
    "lmga_stage_option_bad": ({"algorithm": "lmga", "options": {"lm__damping": 0}}, 422,
                              "options.lm__damping: expected a number in (0, 1e+10], got 0"),
    "sga_stage_option_bad": ({"algorithm": "sga", "options": {"svm__n_networks": 10**6}}, 422,
                             "options.svm__n_networks: expected an int in [1, 50]"),
    "sga_unknown_stage": ({"algorithm": "sga", "options": {"lm__max_iter": 5}}, 422,
                          "options: unknown option(s) ['lm__max_iter'] for sga"),
    "ann_hidden_huge": ({"algorithm": "ann", "options": {"hidden": [10**6]}}, 422,
                        "options.hidden: expected a list of 1 to 5 items, each an int in [1, 1024]"),
    "rbf_centers_zero": ({"algorithm": "rbf", "options": {"n_centers": 0}}, 422, "options.n_centers: expected an int in [1, 2000]"),
    "ukf_alpha_zero": ({"algorithm": "ukf", "options": {"alpha": 0}}, 422, "options.alpha: expected a number in (0, 1]"),
    "bp_max_iter_negative": ({"algorithm": "bp", "options": {"max_iter": -5}}, 422, "options.max_iter: expected an int"),
    "em_methods_self": ({"algorithm": "em", "options": {"methods": ["em"]}}, 422, "options.methods: expected a list of 1 to 32 method keys"),
    "em_base_options_bad": ({"algorithm": "em", "options": {"base_options": {"pf": {"noise_sd": 0}}}}, 422,
                            "options.base_options.pf.noise_sd: expected a number in [0.0001, 1000], got 0"),
    "em_member_option_bad": ({"algorithm": "em", "options": {"members": ["lm", "phys@mdh+rbf"],
                                                             "phys@mdh+rbf__n_centers": 0}}, 422,
                             "options.phys@mdh+rbf__n_centers: expected an int in [1, 2000], got 0"),
    "em_option_of_no_member": ({"algorithm": "em", "options": {"members": ["lm"], "phys__max_iter": 5}}, 422,
                               "options: unknown option(s) ['phys__max_iter'] for em"),
    "several_keyed_bad": ({"algorithms": ["lm", "ekf"], "options": {"ekf": {"n_passes": 0}}}, 422,
                          "options.ekf.n_passes: expected an int in [1, 1000], got 0"),
    "several_not_object": ({"algorithms": ["lm", "ekf"], "options": {"lm": 5}}, 422, "options.lm: expected an object"),
    "random_state": ({"algorithm": "lm", "options": {"random_state": 3}}, 422, "options.random_state: the run's 'seed' sets it"),
    "test_fraction_with_split_column": ({"algorithm": "lm", "test_fraction": 0.3}, 422,
                                        "test_fraction: the data has a split column, which fixes the test rows"),
    "test_fraction_too_big": ({"algorithm": "lm", "test_fraction": 0.95}, 422, None),
    "seed_negative": ({"algorithm": "lm", "seed": -1}, 422, None),
    "time_limit_zero": ({"algorithm": "lm", "time_limit_seconds": 0}, 422, None),
    "algorithm_too_long": ({"algorithm": "x" * 100}, 422, None),
}


@pytest.mark.parametrize("case", list(JOBS))
def test_bad_job(service, paper_session, case):
    body, status, detail = JOBS[case]
    before = service.client.get("/jobs").json()["count"]
    r = service.client.post("/jobs", json={"session_id": paper_session["id"], **body})
    assert r.status_code == status, r.text
    if detail is not None:
        assert detail in r.json()["detail"], r.json()["detail"]
    assert service.client.get("/jobs").json()["count"] == before


def _raw_post(service, body: bytes):
    return service.client.post("/jobs", content=body, headers={"Content-Type": "application/json"})


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_literals_in_body_are_a_clean_422(service, paper_session, literal):
    for field in ("test_fraction", "seed"):
        r = _raw_post(service, f'{{"session_id": {paper_session["id"]}, "algorithm": "lm", "{field}": {literal}}}'.encode())
        assert r.status_code == 422 and r.headers["content-type"] == "application/json", r.text
        assert r.json()["detail"][0]["loc"][-1] == field
    r = _raw_post(service, f'{{"session_id": {paper_session["id"]}, "algorithm": "lm", "options": {{"damping": {literal}}}}}'.encode())
    assert r.status_code == 422 and r.json()["detail"].startswith("options.damping: expected a number")


def test_deeply_nested_job_body_is_422(service, paper_session):
    r = _raw_post(service, b'{"session_id": 1, "algorithm": "lm", "options": {"x": ' + b"[" * 100_000 + b"]" * 100_000 + b"}}")
    assert r.status_code == 400 and r.json() == {"detail": "There was an error parsing the body"}, r.text


def test_twenty_megabyte_options_are_refused_unstored(service, paper_session):
    before = service.client.get("/jobs").json()["count"]
    body = json.dumps({"session_id": paper_session["id"], "algorithm": "lm", "options": {"damping": "x" * 20_000_000}})
    r = _raw_post(service, body.encode())
    assert r.status_code == 413 and r.json()["detail"] == "body: larger than the limit of 1048576 bytes"
    assert service.client.get("/jobs").json()["count"] == before


def test_too_small_split_for_the_session_is_refused(service, paper):
    """A session without a split column: a test fraction that leaves too few training rows is a 422
    at submit, not a job that fails in the worker."""
    r = service.upload(_csv(paper, n=45), name="45 rows")
    assert r.status_code == 201, r.text
    r = service.client.post("/jobs", json={"session_id": r.json()["id"], "algorithm": "lm", "test_fraction": 0.5})
    assert r.status_code == 422
    assert r.json()["detail"].startswith(
        "test_fraction: leaves 22 training rows (22 readings) of 45, fewer readings than the 31 parameters")
