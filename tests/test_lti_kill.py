"""kill -9 of the public process while a grade waits in the LTI outbox: the restarted service sends it.

The outbox is a table of the database (app/lti/store.py), so a score the LMS has not taken yet outlives
the process that queued it. Here the stand-in Moodle (tests/lti_platform.py) refuses every token request
until the kill, the lab notes a failed try and its next one, and is killed with SIGKILL before that next try;
a new process on the same port and database sends the score, once. The service runs as ``python -m
app.server`` (a child to kill); the LMS in this process.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import free_port, until
from tests.lti_platform import Platform

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
WS, STEP, QUESTION = "pabst-1-malha-aberta", "equilibrio", "ie"


def _start(port: int, env: dict, log: Path) -> subprocess.Popen:
    out = open(log, "ab")
    proc = subprocess.Popen([sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port", str(port)],
                            cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    out.close()
    base = f"http://127.0.0.1:{port}"

    def up() -> bool:
        if proc.poll() is not None:
            raise AssertionError(f"the service exited ({proc.returncode}):\n{log.read_text()[-3000:]}")
        try:
            return httpx.get(f"{base}/api/worksheets/{WS}", timeout=5, trust_env=False).status_code == 200
        except httpx.HTTPError:
            return False
    until(up, "the service and its worksheets", 240)
    return proc


def _outbox(db: Path) -> list[dict]:
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in con.execute("SELECT * FROM lti_outbox")]
    except sqlite3.OperationalError:  # not made yet
        return []
    finally:
        con.close()


def test_a_score_queued_when_the_public_process_is_killed_reaches_the_lms_after_the_restart(tmp_path):
    import uvicorn

    port, plat_port = free_port(), free_port()
    base = f"http://127.0.0.1:{port}"
    platform = Platform(f"http://localhost:{plat_port}", base)
    lms = uvicorn.Server(uvicorn.Config(platform.app, host="127.0.0.1", port=plat_port, log_level="warning"))
    threading.Thread(target=lms.run, daemon=True).start()
    (tmp_path / "platforms.toml").write_text(platform.toml(), encoding="utf-8")
    db = tmp_path / "progress.db"
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
    env.update(MAGLEV_DATABASE_URL=f"sqlite:///{db}", MAGLEV_LTI_PLATFORMS=str(tmp_path / "platforms.toml"),
               MAGLEV_LABS=str(ROOT / "labs"), MAGLEV_LAB_WORKERS="0", MAGLEV_COMPUTE_SLOTS="1",
               MAGLEV_LOG_LEVEL="warning", PYTHONUNBUFFERED="1")
    log = tmp_path / "service.log"
    procs = [_start(port, env, log)]
    try:
        platform.token_failures = 10**9  # the LMS is away until the lab is killed
        with httpx.Client(base_url=base, timeout=60, trust_env=False) as b:
            r = platform.launch(b, platform.start_url("u-kill", worksheet=WS, name="Kátia Lima"))
            assert r.status_code == 303, (r.status_code, r.text[:300])
            from app.labs import get_worksheet
            from app.settings import Settings

            right = float(get_worksheet(Settings(labs=ROOT / "labs"), WS).expected(STEP, QUESTION))
            a = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": right})
            assert a.status_code == 200 and a.json()["feedback"]["correct"], a.text[:300]
        row = until(lambda: next((x for x in _outbox(db) if x["last_error"] and x["sent_at"] is None), None),
                    "a failed try noted in the outbox", 30)
        assert row["next_try"] > time.time(), row  # its next try is still to come: kill now
        os.kill(procs[0].pid, signal.SIGKILL)
        procs[0].wait(timeout=30)
        killed = time.time()
        assert not [s for s in platform.scores.get("li-1", []) if s.get("scoreGiven")], platform.scores
        platform.token_failures = 0  # the LMS is back
        procs.append(_start(port, env, log))  # the same port and database, a new process
        got = until(lambda: [s for s in platform.scores.get("li-1", []) if s["userId"] == "u-kill"
                             and s.get("scoreGiven")], "the score at the LMS after the restart", 90)
        time.sleep(2.0)
        given = [s for s in platform.scores.get("li-1", []) if s["userId"] == "u-kill" and s.get("scoreGiven")]
        assert len(given) == len(got) == 1 and given[0]["scoreGiven"] == pytest.approx(1.0), platform.scores
        sent = [x for x in _outbox(db) if x["sent_at"] is not None]
        assert sent and all(x["sent_at"] > killed for x in sent), _outbox(db)
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)
        lms.should_exit = True
