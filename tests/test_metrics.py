"""``GET /metrics``: Prometheus's text format, the figures the docs list, read from
the running service. A worker killed with kill -9 counts as a restart: tests/test_app_fault_workers.py."""

from __future__ import annotations

import asyncio
import re

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

import app.metrics
from tests.live_probe import ProbeClient
from tests.conftest import LiveServer, issued_lab, warm_core

# the fast tier (`make check`) leaves this module out: ~10 s of servers, processes or long runs
pytestmark = pytest.mark.slow

#: every metric the module's table documents (the docs' list): each must be in a scrape
DOCUMENTED = re.findall(r"^``(maglev_[a-z_]+)(?:\{[a-z]+\})?``", app.metrics.__doc__, re.M)


def scrape(base: str) -> dict[tuple[str, tuple], float]:
    r = httpx.get(base + "/metrics", timeout=20)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain"), r.text[:300]
    out = {}
    for fam in text_string_to_metric_families(r.text):
        for s in fam.samples:
            out[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return out


def value(m: dict, name: str, **labels) -> float:
    return m[(name, tuple(sorted(labels.items())))]


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    warm_core()
    with LiveServer(max_sessions=8, lab_workers=2, labs=tmp_path_factory.mktemp("no-labs")) as s:
        yield s


def test_the_scrape_has_every_documented_figure_and_counts_a_students_frames(srv):
    assert len(DOCUMENTED) >= 15, DOCUMENTED
    m = scrape(srv.base)
    assert value(m, "maglev_ready") == 1.0
    assert value(m, "maglev_lab_workers") == 2.0 and value(m, "maglev_max_sessions") == 8.0
    assert value(m, "maglev_lab_worker_restarts_total") == 0.0
    frames0 = value(m, "maglev_frames_total")
    for proc in ("service", "lab worker 0", "lab worker 1"):  # resident memory of each process, 50 MB-4 GB
        assert 50e6 < value(m, "maglev_process_resident_memory_bytes", process=proc) < 4e9, proc
    sid, headers = issued_lab(srv.base)
    p = ProbeClient(srv.ws(f"/lab/pabst-pid/{sid}"), headers=headers)
    asyncio.run(p.run(3.0))
    assert len(p.sphere_updates) > 10
    m = scrape(srv.base)
    names = {n for n, _ in m} | {n.removesuffix("_total") for n, _ in m}
    # (the memory limit only where a cgroup sets one; the frame loop's quantiles once a session is drawn)
    missing = [d for d in DOCUMENTED if d not in names and d != "maglev_memory_limit_bytes"]
    assert not missing, f"documented but not scraped: {missing}"
    health = httpx.get(srv.base + "/healthz", timeout=10).json()
    assert value(m, "maglev_live_sessions") == health["live_sessions"] >= 1
    drawn = value(m, "maglev_frames_total") - frames0
    assert drawn >= len(p.sphere_updates) * 0.5, (drawn, len(p.sphere_updates))  # frames the student received
    queued = sum(int(x) for x in re.findall(r"storage: (\d+) answers queued", " ".join(health["problems"])))
    assert value(m, "maglev_answers_queued") == queued
    assert value(m, "maglev_storage_down") == 0.0
    assert 0.0 < value(m, "maglev_frame_loop_seconds", quantile="0.5") <= value(m, "maglev_frame_loop_seconds",
                                                                                quantile="0.95")


def test_metrics_answer_while_the_service_starts(tmp_path, monkeypatch):
    """During the start (app/startup.py) /metrics says maglev_ready 0 instead of waiting."""
    import threading
    import time

    from fastapi.testclient import TestClient

    from app.live.manager import LabManager
    from app.main import create_app
    from app.settings import Settings

    go = threading.Event()
    real = LabManager.start
    monkeypatch.setattr(LabManager, "start", lambda self: (go.wait(60), real(self)))
    app_ = create_app(Settings(labs=tmp_path, database_url=f"sqlite:///{tmp_path}/p.db", lab_workers=0))
    try:
        with TestClient(app_) as c:
            r = c.get("/metrics")
            assert r.status_code == 200 and "maglev_ready 0.0" in r.text, r.text[:500]
            go.set()
            for _ in range(200):
                if "maglev_ready 1.0" in c.get("/metrics").text:
                    break
                time.sleep(0.05)
            assert "maglev_ready 1.0" in c.get("/metrics").text
    finally:
        go.set()
