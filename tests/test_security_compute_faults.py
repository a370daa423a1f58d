"""Promises: a compute process that dies is replaced, a job past its time limit is
killed alone, one client holds at most its share of the queue; /healthz says degraded meanwhile.

Before: ``kill -9`` of one compute process left the pool broken (``BrokenProcessPool``): every later
``/api/simulate``, ``/api/design`` and controller answer was a 500 until a restart, and /healthz said ok;
a 58 s job held its slot for 58 s; one client's 6 requests took both slots and all 4 queue places.
Replayed on loopback with one or two compute processes, each step bounded in time.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import httpx
import pytest

from tests.conftest import LiveServer, issued_lab, until, warm_core

# the fast tier (`make check`) leaves this module out: ~21 s of servers, processes or long runs
pytestmark = pytest.mark.slow

QUICK = {"preset": "pabst-pid", "duration": 0.2, "signals": ["x"]}
# 60 simulated seconds at dt = 3e-7: 2e8 steps, some 7-10 s of one core (within api_max_steps)
LONG = {"preset": "pabst-pid", "duration": 60.0, "overrides": {"integration.dt": 3e-7, "output.sample_rate": 10},
        "signals": ["x"]}


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    warm_core()
    # no worksheets (a research deployment): /api/design is everyone's; open worksheets that conceal design
    # values make it the teacher's (tests/test_security_api_design.py)
    with LiveServer(max_sessions=4, compute_slots=2, compute_queue=2,
                    labs=tmp_path_factory.mktemp("no-labs"), compute_timeout=4.0, compute_per_owner=2) as s:
        yield s


def _pids(srv) -> list[int]:
    return [pid for slot in srv.app.state.compute._all for pid in (getattr(slot.pool, "_processes", None) or {})]


def _health(srv) -> dict:
    return httpx.get(f"{srv.base}/healthz", timeout=10).json()


def test_a_killed_idle_compute_process_is_replaced_and_healthz_says_so(srv):
    assert httpx.post(f"{srv.base}/api/simulate", json=QUICK, timeout=120).status_code == 200
    pids = _pids(srv)
    assert pids
    os.kill(pids[0], signal.SIGKILL)
    until(lambda: _health(srv)["status"] == "degraded", "healthz degraded after the kill", 10)
    print("\n/healthz:", _health(srv)["problems"])
    for _ in range(3):  # every later request is answered, by a new process
        r = httpx.post(f"{srv.base}/api/simulate", json=QUICK, timeout=120)
        assert r.status_code == 200, r.text
    assert pids[0] not in _pids(srv)
    assert httpx.post(f"{srv.base}/api/design", json={"preset": "pabst-pid"}, timeout=120).status_code == 200


def test_a_job_whose_process_is_killed_gets_a_clear_error_and_the_next_one_works(srv):
    got = {}

    def run():
        got["r"] = httpx.post(f"{srv.base}/api/simulate", json=LONG, timeout=120)

    t = threading.Thread(target=run)
    before = set(_pids(srv))
    t.start()
    time.sleep(1.5)  # the job is running in one of the processes
    busy = [pid for slot in srv.app.state.compute._all if slot not in srv.app.state.compute._free
            for pid in (getattr(slot.pool, "_processes", None) or {})]
    assert busy, (before, _pids(srv))
    os.kill(busy[0], signal.SIGKILL)
    t.join(timeout=60)
    r = got["r"]
    assert r.status_code == 503, r.text
    assert "processo de cálculo parou" in r.json()["detail"]
    assert _health(srv)["status"] == "degraded"
    assert httpx.post(f"{srv.base}/api/simulate", json=QUICK, timeout=120).status_code == 200


def test_a_job_past_its_time_limit_is_killed_and_answered(srv):
    t0 = time.monotonic()
    r = httpx.post(f"{srv.base}/api/simulate", json=LONG, timeout=120)
    took = time.monotonic() - t0
    print(f"\na 2e8-step run with a 4 s limit: {r.status_code} after {took:.1f} s")
    assert r.status_code == 503 and "passou do limite de 4 s" in r.json()["detail"], r.text
    assert took < 15
    assert httpx.post(f"{srv.base}/api/simulate", json=QUICK, timeout=120).status_code == 200


def test_one_client_holds_at_most_its_share_of_the_queue(srv):
    _sid, cookie = issued_lab(srv.base)  # one browser (its cookie)
    codes: list[int] = []

    def run(headers):
        codes.append(httpx.post(f"{srv.base}/api/simulate", json=LONG, headers=headers, timeout=120).status_code)

    threads = [threading.Thread(target=run, args=(cookie,)) for _ in range(2)]
    for t in threads:
        t.start()
    time.sleep(1.0)
    third = httpx.post(f"{srv.base}/api/simulate", json=QUICK, headers=cookie, timeout=120)
    assert third.status_code == 429, third.text  # the browser's share (2) is taken
    other = httpx.post(f"{srv.base}/api/simulate", json=QUICK, timeout=120)  # another client: a queue place
    assert other.status_code == 200, other.text
    for t in threads:
        t.join(timeout=60)
    assert sorted(codes) == [503, 503]  # both past the 4 s limit
