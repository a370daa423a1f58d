"""The start said while it happens (app/startup.py).

``/healthz`` answers during the start: 503 ``starting`` with the phase under way, then 200 ``ok``; a page
asked for meanwhile waits for the start and is served; past ``MAGLEV_START_HOLD`` it gets a 503 in both
languages with Retry-After; a phase that raises makes ``/healthz`` say ``failed`` with the reason. The slow
phase is the live lab's (its processes); the test holds it (``LabManager.start`` waits for the test), with
the lab in the service's process (no workers). An app without a live lab starts before its first request.
"""

from __future__ import annotations

import threading

import pytest
from fastapi.testclient import TestClient

from app.live.manager import LabManager
from app.main import create_app
from app.settings import Settings

PHASE = "live lab (0 worker process(es))"


def _app(tmp_path, **kw):
    return create_app(Settings(labs=tmp_path, database_url=f"sqlite:///{tmp_path}/p.db", lab_workers=0, **kw))


@pytest.fixture
def slow_lab(monkeypatch):
    """The live lab's start (the slow phase) blocks until the test lets it go."""
    go, entered = threading.Event(), threading.Event()
    real = LabManager.start

    def start(self):
        entered.set()
        assert go.wait(60), "the test never let the start go on"
        return real(self)

    monkeypatch.setattr(LabManager, "start", start)
    yield go, entered
    go.set()


def test_healthz_says_starting_with_its_phase_and_a_page_waits_for_the_start(slow_lab, tmp_path, caplog):
    go, entered = slow_lab
    app = _app(tmp_path)
    with caplog.at_level("INFO", logger="maglev.app"), TestClient(app) as c:
        assert entered.wait(10)
        r = c.get("/healthz")
        assert r.status_code == 503, r.text
        h = r.json()
        assert h["status"] == "starting" and h["phase"] == PHASE, h
        assert h["starting_seconds"] >= 0 and h["lab_workers"] == 0  # the capacity it plans for, said already
        got = {}
        page = threading.Thread(target=lambda: got.update(r=c.get("/?lang=pt")))
        page.start()
        page.join(0.5)
        assert page.is_alive(), "a page asked for during the start was served before the start ended"
        go.set()
        page.join(30)
        assert got["r"].status_code == 200, got["r"].text[:300]
        r = c.get("/healthz")
        assert r.status_code == 200 and r.json()["status"] in ("ok", "degraded") and r.json()["phase"] == "ready"
    text = caplog.text
    assert "start: answers database and spool in" in text and f"start: {PHASE} in" in text, text
    assert "start: ready in" in text


def test_a_request_past_the_hold_gets_a_503_in_both_languages(slow_lab, tmp_path):
    go, entered = slow_lab
    with TestClient(_app(tmp_path, start_hold=0.3)) as c:
        assert entered.wait(10)
        r = c.get("/api/presets")
        assert r.status_code == 503 and r.headers["retry-after"] == "5", r.text
        assert "iniciando" in r.json()["detail"] and "starting" in r.json()["detail"]
        assert r.json()["phase"] == PHASE
        go.set()


def test_a_phase_that_raises_is_said_as_failed(monkeypatch, tmp_path):
    def broken(self):
        raise RuntimeError("o laboratório não abre")

    monkeypatch.setattr(LabManager, "start", broken)
    with TestClient(_app(tmp_path, start_hold=5)) as c:
        import time

        for _ in range(100):
            h = c.get("/healthz")
            if h.json()["status"] != "starting":
                break
            time.sleep(0.05)
        assert h.status_code == 503 and h.json()["status"] == "failed", h.text
        assert h.json()["problems"] == ["RuntimeError: o laboratório não abre"]
        assert c.get("/api/presets").status_code == 503  # nothing half-started is served


def test_an_app_without_a_live_lab_is_ready_at_its_first_request(tmp_path):
    """Nothing slow to start: the start is done before the first request (a test's client, inside ``with`` or
    not, never sees "starting")."""
    app = create_app(Settings(labs=tmp_path, database_url=f"sqlite:///{tmp_path}/p.db"), live_lab=False)
    with TestClient(app) as c:
        r = c.get("/healthz")
        assert r.status_code == 200 and r.json()["phase"] == "ready", r.text
    c = TestClient(create_app(Settings(labs=tmp_path, database_url=f"sqlite:///{tmp_path}/p.db"), live_lab=False))
    assert c.get("/healthz").status_code == 200
    assert c.get("/api/presets").status_code == 200
