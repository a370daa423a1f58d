"""The routes' typed dependencies (app/deps.py): the live lab's Protocol is what both kinds of live lab provide; the
app's tables (own settings computed per minute, logins logged out, regrades under way) are each app's own."""

from __future__ import annotations

import inspect
import threading

import pytest


@pytest.mark.parametrize("where", ["app.live.manager:LabManager", "app.live.workers:LabRouter"])
def test_both_live_labs_are_what_the_routes_ask_for(where):
    import importlib

    from app.deps import LiveLab

    mod, name = where.split(":")
    cls = getattr(importlib.import_module(mod), name)
    wanted = [n for n, v in vars(LiveLab).items() if callable(v) and not n.startswith("_")]
    assert wanted
    for n in wanted:
        assert callable(getattr(cls, n, None)), f"{name} has no {n}"
        want = list(inspect.signature(getattr(LiveLab, n)).parameters)
        have = list(inspect.signature(getattr(cls, n)).parameters)
        assert have[:len(want)] == want, (name, n, have, want)  # the routes call them by these names


def test_recent_limit_counts_each_key_once_under_races():
    from app.security import RecentLimit

    now = [100.0]
    lim = RecentLimit(6, clock=lambda: now[0])
    passed = []
    barrier = threading.Barrier(24)

    def one():
        barrier.wait()
        passed.append(lim.wait("k") == 0.0)

    threads = [threading.Thread(target=one) for _ in range(24)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sum(passed) == 6  # never more than the limit, however many ask at once
    assert lim.wait("k") == pytest.approx(60.0) and lim.wait("other") == 0.0
    now[0] += 60.0
    assert lim.wait("k") == 0.0  # a minute later the window has moved on


def test_claims_and_revoked_logins():
    from app.security import Claims, RevokedLogins

    c = Claims()
    assert c.claim("ws") and not c.claim("ws") and c.claim("other")
    c.release("ws")
    assert c.claim("ws")
    now = [0.0]
    r = RevokedLogins(clock=lambda: now[0])
    r.revoke("n1", 10)
    assert "n1" in r and "n2" not in r
    now[0] = 11.0
    r.revoke("n2", 10)  # a revoke forgets the nonces past their end
    assert "n1" not in r and "n2" in r


def test_each_app_has_its_own_state(tmp_path):
    from app.main import create_app
    from app.settings import Settings

    a = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'a.db'}"), live_lab=False)
    b = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'b.db'}"), live_lab=False)
    try:
        for name in ("own_limit", "revoked_logins", "regrading"):  # nothing of one app outlives it in another
            assert getattr(a.state, name) is not getattr(b.state, name), name
    finally:
        a.state.progress.close()
        b.state.progress.close()
