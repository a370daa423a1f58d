"""Storage that says when it is broken, replayed with two uids of group 0 on one folder.

Replayed: the hardened run (uid 12345, group 0) made the database 0644, a second uid of the same group then got
"attempt to write a readonly database" while /healthz said ok, and after the admin's chmod the running service
still queued until a restart. Now: the service's files are group-writable (umask 002 in ``serve``), a store that
cannot write says so in ``problems()`` (what /healthz shows) with the folder, the uid/gid and the fix, and a
fixed folder is written again by the running store without a restart."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SETPRIV = shutil.which("setpriv")
as_others = pytest.mark.skipif(os.geteuid() != 0 or SETPRIV is None,
                               reason="needs root and setpriv to run as two other uids")

_STORE = r"""
import json, os, sys, time
os.umask(0o002)  # what app.server.serve sets
from app.progress import ProgressStore
s = ProgressStore(sys.argv[1])
got = s.record(student_id="s1", student_name="Ana", session=None, worksheet="w", digest=None, step="a",
               question=sys.argv[2], kind="number", answer="1", feedback={"correct": True}, expected=1.0,
               max_points=1, attempt=1, lang="pt")
print(json.dumps({"stored": got.status, "problems": s.problems()}))
"""


def _as(uid: int, db: Path, question: str) -> dict:
    out = subprocess.run([SETPRIV, f"--reuid={uid}", "--regid=0", "--clear-groups", sys.executable, "-c", _STORE,
                          f"sqlite:///{db}", question], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "HOME": "/tmp"})
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture
def shared(tmp_path):
    """A folder other uids can reach (pytest's own temporary folders are root's alone, 0700)."""
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="maglev-storage-"))
    base.chmod(0o755)
    yield base
    shutil.rmtree(base, ignore_errors=True)


def _folder(base: Path) -> Path:
    d = base / "data"
    d.mkdir()
    os.chown(d, 0, 0)
    d.chmod(0o2775)  # the docs' bind-mount folder: group 0, group-writable, setgid
    return d


@as_others
def test_two_uids_of_group_0_store_answers_on_one_volume(shared):
    d = _folder(shared)
    db = d / "maglev-progress.db"
    assert _as(12345, db, "q1") == {"stored": "saved", "problems": []}  # the hardened run
    assert _as(10001, db, "q2") == {"stored": "saved", "problems": []}  # the plain one, same volume
    assert _as(12345, db, "q3")["stored"] == "saved"  # and back
    for f in d.iterdir():
        assert f.stat().st_mode & 0o060 == 0o060, f  # group-writable, every file the service made


@as_others
def test_files_another_uid_left_unwritable_refuse_the_start_in_one_line(shared):
    d = _folder(shared)
    db = d / "maglev-progress.db"
    assert _as(12345, db, "q1")["stored"] == "saved"
    db.chmod(0o644)  # what an earlier release left
    out = subprocess.run([SETPRIV, "--reuid=10001", "--regid=0", "--clear-groups", sys.executable, "-c", _STORE,
                          f"sqlite:///{db}", "q2"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "HOME": "/tmp"})
    assert out.returncode != 0
    line = out.stderr.strip().splitlines()[-1]
    assert "StoragePathError" in line and str(db) in line and "(uid 10001, gid 0)" in line
    assert f"chgrp -R 0 {d} && chmod -R g+rwX {d}" in line


@as_others
def test_a_database_that_stops_taking_writes_is_reported_then_written_once_fixed(shared):
    """While running: the answer is queued, problems() (/healthz) names it with the uid and the fix, and after
    the admin's chmod the same store writes again, without a restart."""
    import sqlite3  # noqa: F401 - imported as root: this uid cannot read root's folders on sys.path

    from app.progress import ProgressStore

    d = _folder(shared)
    db = d / "maglev-progress.db"
    assert _as(12345, db, "q1")["stored"] == "saved"
    os.seteuid(10001)
    try:
        store = ProgressStore(f"sqlite:///{db}", spool=d / "spool.jsonl")
    finally:
        os.seteuid(0)
    try:
        db.chmod(0o644)  # another uid's run left it so
        store.engine.dispose()  # a connection opened from now on (the pool recycles them)
        os.seteuid(10001)
        try:
            got = store.record(student_id="s2", student_name="Bia", session=None, worksheet="w", digest=None,
                               step="a", question="q2", kind="number", answer="1", feedback={"correct": True},
                               expected=1.0, max_points=1, attempt=1, lang="pt")
            text = " ".join(store.problems())
        finally:
            os.seteuid(0)
        assert got.status == "queued"
        assert "storage: the database refuses writes" in text and "readonly" in text
        assert "uid 10001 gid 0" in text and f"chgrp -R 0 {d}" in text and "1 answers queued" in text
        db.chmod(0o664)  # the admin's fix
        os.seteuid(10001)
        try:
            assert store.drain() and store.queued == 0 and store.problems() == []
        finally:
            os.seteuid(0)
    finally:
        store.close()


def test_healthz_says_degraded_while_answers_wait_in_the_spool(tmp_path):
    """Answers waiting (a database away, a file another uid owns): /healthz says so, with their age."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    app = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", labs=ROOT / "labs"), live_lab=False)
    with TestClient(app) as c:
        assert c.get("/healthz").json()["status"] == "ok"
        store = app.state.progress
        store.stop()  # no retry thread: the answer stays queued while we look
        store._queue({"op": "answer", "key": "k1", "row": {"created_at": time.time() - 42, "student_id": "s"}})
        h = c.get("/healthz").json()
        assert h["status"] == "degraded"
        assert any("1 answers queued" in p and "the oldest 4" in p for p in h["problems"]), h["problems"]
