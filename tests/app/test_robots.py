"""Robot models: shipped ones listed, users' model files validated and stored."""
import copy


def test_builtin_robots(service):
    robots = service.client.get("/robots").json()
    keys = {r["key"] for r in robots["data"]}
    assert {"irb120", "puma560", "ur5e"} <= keys and robots["count"] == len(robots["data"])
    irb = service.client.get("/robots/irb120").json()
    assert irb["builtin"] and irb["spec"]["convention"] == "dh"
    assert service.client.get(f"/robots/{irb['id']}").json()["key"] == "irb120"
    r = service.client.get("/robots/no_such")
    assert r.status_code == 404 and "no_such" in r.json()["detail"]


def test_user_robot(service, paper_csv):
    spec = copy.deepcopy(service.client.get("/robots/irb120").json()["spec"])
    spec["key"], spec["name"] = "my_irb", "my IRB120"
    r = service.client.post("/robots", json=spec)
    assert r.status_code == 201, r.text
    assert not r.json()["builtin"]
    assert service.client.post("/robots", json=spec).status_code == 409
    ms = service.upload(paper_csv.read_bytes(), robot="my_irb", name="own robot")
    assert ms.status_code == 201 and ms.json()["robot_key"] == "my_irb"


def test_bad_robot_names_the_field(service):
    spec = copy.deepcopy(service.client.get("/robots/irb120").json()["spec"])
    spec["key"] = "broken"
    spec["joints"][2]["limits"] = [10, -10]
    r = service.client.post("/robots", json=spec)
    assert r.status_code == 422 and "joints[2].limits" in r.json()["detail"]
    assert service.client.get("/robots/broken").status_code == 404


def test_huge_number_is_a_client_error(service):
    spec = copy.deepcopy(service.client.get("/robots/irb120").json()["spec"])
    spec["key"] = "huge"
    spec["joints"][0]["a"] = 10**400
    r = service.client.post("/robots", content=f'{spec}'.replace("'", '"').replace("True", "true"),
                            headers={"content-type": "application/json"})
    assert r.status_code == 422
