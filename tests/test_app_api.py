"""REST API, pages and settings through FastAPI's TestClient (no live lab: viser is not started)."""

from __future__ import annotations

import re

import pytest
from fastapi.testclient import TestClient

import maglev
from app.main import create_app
from app.server import build_settings
from app.settings import Settings

# the fast tier (`make check`) leaves this module out: ~11 s of servers, processes or long runs
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def client():
    app = create_app(Settings(), live_lab=False)
    with TestClient(app) as c:
        yield c


def test_healthz(client):
    r = client.get("/healthz")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok" and body["viser"] == "1.1.1" and body["max_sessions"] == 60
    assert all({"t", "ms", "generation"} <= set(p) and p["ms"] >= 5 for p in body["gc_pauses"])
    assert body["viser_fast_paths"] == "off" and body["viser_missing"] == []  # no live lab here (test_viser_compat)


def test_presets_lists_the_core_presets(client):
    r = client.get("/api/presets")
    assert r.status_code == 200
    names = [p["name"] for p in r.json()]
    assert names == maglev.list_presets()
    pid = next(p for p in r.json() if p["name"] == "pabst-pid")
    assert pid["architecture"] == "cascade" and pid["lab_url"] == "/lab/pabst-pid" and pid["title"]


def test_simulate_json(client):
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 0.2, "overrides": {"sampling.f0": 4000}})
    assert r.status_code == 200, r.text
    doc = r.json()
    for name in ("t", "x", "x_ref", "c", "i", "i_ref", "v", "u"):
        assert name in doc["signals"]
    n = len(doc["signals"]["t"])
    assert n > 100 and all(len(v) == n for v in doc["signals"].values())
    assert doc["status"] in ("tracking", "off_reference", "saturated", "on_coil", "fell", "diverged")
    assert doc["config"]["sampling"]["f0"] == 4000
    assert abs(doc["signals"]["t"][-1] - 0.2) < 1e-3
    assert "P_ex" in doc["metrics"]


def test_simulate_signal_subset_and_csv(client):
    r = client.post("/api/simulate", json={"preset": "pabst-pd", "duration": 0.05, "format": "csv", "signals": ["t", "x"]})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/csv")
    lines = r.text.strip().splitlines()
    assert lines[0] == "t [s],x [m]" and len(lines) > 10  # units in the header
    t, x = map(float, lines[-1].split(","))
    assert abs(t - 0.05) < 1e-3 and 0 < x < 0.1
    # ?format= and the Accept header choose CSV too
    r2 = client.post("/api/simulate?format=csv", json={"preset": "pabst-pd", "duration": 0.01})
    assert r2.text.splitlines()[0].startswith("t [s],x [m],x_ref [m]")
    r3 = client.post("/api/simulate", json={"preset": "pabst-pd", "duration": 0.01}, headers={"accept": "text/csv"})
    assert r3.headers["content-type"].startswith("text/csv")


def _problem_fields(r) -> list[str]:
    return [d["loc"][-1] for d in r.json()["detail"]]


def test_simulate_out_of_range_is_422_with_field_and_range(client):
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 0.1, "overrides": {"limits.v_max": -5}})
    assert r.status_code == 422
    body = r.json()
    assert "limits.v_max" in _problem_fields(r)
    msg = body["problems"][0]
    assert msg.startswith("limits.v_max") and "allowed" in msg and "> 0" in msg


def test_simulate_unknown_field_and_preset_are_422(client):
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "overrides": {"sampling.fzero": 1}})
    assert r.status_code == 422 and "sampling.fzero" in _problem_fields(r)
    assert "unknown field" in r.json()["problems"][0]
    r = client.post("/api/simulate", json={"preset": "no-such-lab"})
    assert r.status_code == 422 and "preset" in _problem_fields(r)
    assert "pabst-pid" in r.json()["problems"][0]  # the allowed names


def test_simulate_bad_request_shape_is_422(client):
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": -1})
    assert r.status_code == 422
    assert any("duration" in d["loc"] for d in r.json()["detail"])
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 1e6})
    assert r.status_code == 422 and "duration" in _problem_fields(r)
    r = client.post("/api/simulate", json={"preset": "pabst-pid", "duration": 0.01, "signals": ["nope"]})
    assert r.status_code == 422 and "signals" in _problem_fields(r)


def test_design(client):
    # labs/ (the service's folder here) has open worksheets that conceal design values: a student is refused
    # (tests/test_security_api_design.py), the instructor's token gets the report
    r = client.post("/api/design", json={"preset": "pabst-pid", "overrides": {"inner.bandwidth_hz": 120}})
    assert r.status_code == 403 and r.json()["detail"][0]["type"] == "concealed", r.text
    with TestClient(create_app(Settings(instructor_token="t0ken-27-of-the-api"), live_lab=False)) as c:
        auth = {"Authorization": "Bearer t0ken-27-of-the-api"}
        r = c.post("/api/design", json={"preset": "pabst-pid", "overrides": {"inner.bandwidth_hz": 120}}, headers=auth)
        assert r.status_code == 200, r.text
        rep = r.json()
        assert rep["architecture"] == "cascade"
        assert rep["gains"]["inner"]["kp"] > 0 and rep["poles"]
        r = c.post("/api/design", json={"preset": "pabst-pid", "overrides": {"inner.bandwidth_hz": 0}}, headers=auth)
        assert r.status_code == 422 and "inner.bandwidth_hz" in _problem_fields(r)


def test_openapi_docs_are_offline(client):
    spec = client.get("/openapi.json").json()
    assert {"/api/simulate", "/api/design", "/api/presets", "/healthz"} <= set(spec["paths"])
    for page in ("/docs", "/redoc"):
        html = client.get(page).text
        assert not re.search(r"(src|href)=[\"']https?://", html), page
        for asset in re.findall(r"(?:src|href)=[\"'](/static-offline-docs/[^\"']+)", html) or ["/static-offline-docs/swagger-ui-bundle.js"]:
            assert client.get(asset).status_code == 200, asset


def test_landing_page_lists_presets_in_both_languages(client):
    pt = client.get("/", headers={"accept-language": "pt-BR,pt;q=0.9"}).text
    en = client.get("/?lang=en").text
    for name in maglev.list_presets():
        assert f"/lab/{name}" in pt
    assert "Laboratórios" in pt and "Labs on their own" in en
    # each lab's title in the page's language (every preset has a title_pt)
    for name in maglev.list_presets():
        cfg = maglev.load_config(name)
        assert cfg.title_pt and cfg.title_pt in pt and cfg.title in en and cfg.title not in pt
    assert "https://" not in pt and "http://" not in pt.replace("http://www.w3.org", "")


def test_lab_redirects_to_a_session_and_serves_viser(client):
    r = client.get("/lab/pabst-pid", follow_redirects=False)
    assert r.status_code == 303
    loc, mark = r.headers["location"].split("#")
    assert re.fullmatch(r"/lab/pabst-pid/[A-Za-z0-9_-]{6,64}", loc)
    assert mark == "new"  # the page's script: this tab opened the session (app.routes.pages.TAB_SCRIPT)
    assert client.get("/lab/pabst-pid", follow_redirects=False).headers["location"] != loc  # a new tab, a new session
    page = client.get(loc)
    assert page.status_code == 200 and page.headers["cache-control"] == "no-cache"
    assert page.text.startswith("<!doctype html>") and len(page.content) > 100_000
    # the one-session-per-tab script (app/static/lab-tab.js) runs before viser's client
    assert page.text.index('<script src="/static/lab-tab.js">') < page.text.index("<script data-p")
    assert "maglev-lab-sessions" in client.get("/static/lab-tab.js").text
    assert client.get("/lab/no-such-lab", follow_redirects=False).status_code == 404
    assert client.get("/lab/pabst-pid/x").status_code == 404  # malformed session id


def test_settings_env_then_cli(monkeypatch, tmp_path):
    monkeypatch.setenv("MAGLEV_PORT", "9123")
    monkeypatch.setenv("MAGLEV_MAX_SESSIONS", "7")
    monkeypatch.setenv("MAGLEV_LABS", str(tmp_path))
    s = build_settings()
    assert (s.host, s.port, s.max_sessions, s.labs) == ("127.0.0.1", 9123, 7, tmp_path)
    s = build_settings(host="0.0.0.0", port=8001)
    assert (s.host, s.port, s.max_sessions) == ("0.0.0.0", 8001, 7)
    with pytest.raises(ValueError):
        build_settings(port=70000)


def test_worksheets_folder_is_listed(tmp_path):
    (tmp_path / "lab1-pid.md").write_text("# Lab 1\n")
    (tmp_path / "figure.svg").write_text("<svg/>")
    app = create_app(Settings(labs=tmp_path, instructor_token="an-instructor-token-16+"), live_lab=False)
    with TestClient(app) as c:
        page = c.get("/").text
        # the worksheet's page is linked, its source (answers' recipes) is the instructor's (docs/security.md)
        assert "/worksheet/lab1-pid" in page and "/labs/lab1-pid.md" not in page
        assert ">lab1-pid</a>" in page  # a file that is not a worksheet yet: listed by its name
        assert c.get("/labs/lab1-pid.md").status_code == 404
        assert c.get("/labs/lab1-pid.md", headers={"Authorization": "Bearer an-instructor-token-16+"}).text == "# Lab 1\n"
        assert c.get("/labs/figure.svg").text == "<svg/>"  # other files of the folder are still served
        assert c.get("/labs/../pyproject.toml").status_code == 404
