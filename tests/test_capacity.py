"""The workers and sessions follow the cgroup's memory limit as they follow its CPUs.

Replayed: ``--memory=1g`` with 2 lab workers idled at 1,063 of 1,074 GB and 10 students killed it (exit 137);
``max_sessions`` stayed 60 whatever the limits. Now the limit is read (cgroup v2 ``memory.max``, v1
``memory.limit_in_bytes``), the plan of app/capacity.py lowers the workers and ``max_sessions`` to what it holds,
and the start log and /healthz say what was found."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.capacity import BASE_MB, HEADROOM, SESSION_MB, WORKER_MB, plan
from app.cpus import cgroup_memory_limit, parse_memory_limit

ROOT = Path(__file__).resolve().parent.parent
GB = 2**30


def test_the_limit_is_read_from_cgroup_v2_and_v1(tmp_path):
    v2 = tmp_path / "v2"
    (v2 / "kubepods" / "pod1").mkdir(parents=True)
    (v2 / "memory.max").write_text("max\n")
    (v2 / "kubepods" / "memory.max").write_text(f"{2 * GB}\n")
    (v2 / "kubepods" / "pod1" / "memory.max").write_text(f"{GB}\n")
    assert cgroup_memory_limit(v2, "0::/kubepods/pod1\n") == GB  # the tightest on the path
    assert cgroup_memory_limit(v2, "0::/\n") is None
    v1 = tmp_path / "v1"
    (v1 / "memory" / "docker" / "abc").mkdir(parents=True)
    (v1 / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712\n")  # v1's "unlimited"
    (v1 / "memory" / "docker" / "abc" / "memory.limit_in_bytes").write_text(f"{GB // 2}\n")
    assert cgroup_memory_limit(v1, "5:memory:/docker/abc\n") == GB // 2
    assert parse_memory_limit("junk") is None and parse_memory_limit("max") is None


def test_a_1_gb_container_gets_one_worker_and_the_sessions_that_fit():
    cap = plan(cpus=2, workers=2, max_sessions=60, memory_limit_bytes=GB)
    assert cap.lab_workers == 1 and cap.lowered
    assert cap.max_sessions == int((1024 * HEADROOM - BASE_MB - WORKER_MB) // SESSION_MB)
    # what it plans fits the measured rule with the headroom left: no kernel kill at the capacity
    assert BASE_MB + WORKER_MB + SESSION_MB * cap.max_sessions <= 1024 * HEADROOM
    assert BASE_MB + WORKER_MB * 2 > 1024 * HEADROOM - SESSION_MB * 10  # two workers would leave no room
    assert "1024 MB memory limit -> 1 lab worker(s)" in cap.line()


def test_enough_memory_changes_nothing_and_never_raises_the_sessions():
    assert plan(2, 2, 60, 8 * GB) == plan(2, 2, 60, None).__class__(2, 8192.0, 2, 60, False)
    assert plan(2, 2, 60, None).max_sessions == 60
    assert plan(2, 2, 5, 8 * GB).max_sessions == 5  # MAGLEV_MAX_SESSIONS is a ceiling the memory only lowers
    assert plan(1, 0, 60, 256 * 2**20).max_sessions == 1  # too little memory: one session, never zero


def test_healthz_and_the_settings_follow_the_limit(monkeypatch, tmp_path):
    from fastapi.testclient import TestClient

    import app.cpus as cpus
    from app.main import create_app
    from app.settings import Settings

    monkeypatch.setattr(cpus, "cgroup_memory_limit", lambda *a, **k: GB)
    monkeypatch.setattr(cpus, "available_cpus", lambda: 2)
    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", labs=ROOT / "labs", lab_workers=2),
                     live_lab=False)
    with TestClient(app) as c:
        h = c.get("/healthz").json()
    want = plan(2, 2, 60, GB)
    assert (h["cpus"], h["memory_limit_mb"], h["lab_workers"], h["max_sessions"]) == (
        2, 1024.0, want.lab_workers, want.max_sessions)
    assert app.state.settings.max_sessions == want.max_sessions and app.state.settings.lab_workers == 1
