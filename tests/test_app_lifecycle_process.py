"""The service's life as a process: a clean stop on SIGTERM or Ctrl-C; replicas starting together.

The real service (``python -m app.server``) in a session of its own, stopped right after it answers
/healthz: that is when its design processes are still warming up (imports and kernel compiles for
seconds), the moment a stop used to wait for them, get a lab worker terminated after 10 s and print
``resource_tracker: There appear to be 5 leaked semaphore objects`` (the design executor's queues).
stderr is read to its end, which comes when the last process holding it (the resource tracker, which
prints that warning, and every worker) has exited.

Replicas starting at once on one empty PostgreSQL (a throw-away cluster, :mod:`tests.pgcluster`) all
make their tables and write the same new student.

Every wait polls against a generous deadline (no timed asserts).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import free_port

# the fast tier (`make check`) leaves this module out: ~32 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
WS = "pabst-1-malha-aberta"  # the lightest worksheet to load


def _service_env(tmp: Path, **more: str) -> dict[str, str]:
    labs = tmp / "labs"
    labs.mkdir(exist_ok=True)
    shutil.copy(ROOT / "labs" / f"{WS}.md", labs)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
    env.update(MAGLEV_DATABASE_URL=f"sqlite:///{tmp / 'progress.db'}", MAGLEV_LABS=str(labs),
               MAGLEV_ANSWER_SPOOL=str(tmp / "spool.jsonl"), MAGLEV_LOG_LEVEL="info", PYTHONUNBUFFERED="1")
    env.update(more)
    return env


def _healthy(base: str) -> bool:
    try:
        return httpx.get(base + "/healthz", timeout=2, trust_env=False).status_code == 200
    except httpx.HTTPError:
        return False


@pytest.mark.parametrize("workers, sig, to_group, after", [
    # the live lab in two worker processes, each with its design process, stopped while their first
    # design (the warm-up: imports, kernel compiles) is likely running
    ("2", signal.SIGTERM, False, 2.0),
    # Ctrl-C in a terminal (SIGINT to the whole process group) at once: the design process is still
    # importing
    ("0", signal.SIGINT, True, 0.0),
], ids=["sigterm-2-workers", "ctrl-c-in-process"])
def test_a_stop_ends_every_process_cleanly(tmp_path, workers, sig, to_group, after):
    port = free_port()
    env = _service_env(tmp_path, MAGLEV_LAB_WORKERS=workers, MAGLEV_DESIGN_PROCESS="true")
    out = open(tmp_path / "stdout.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port", str(port)],
                            cwd=tmp_path, env=env, stdout=out, stderr=subprocess.PIPE, start_new_session=True)
    out.close()
    try:
        deadline = time.monotonic() + 180
        while not _healthy(f"http://127.0.0.1:{port}"):
            assert proc.poll() is None, f"the service exited ({proc.returncode}): {proc.stderr.read().decode()[-3000:]}"
            assert time.monotonic() < deadline, "the service did not answer /healthz within 180 s"
            time.sleep(0.2)
        time.sleep(after)
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=60)  # exited, and stderr closed by every process that held it
        except subprocess.TimeoutExpired:
            pytest.fail("the service (or a process holding its stderr) was still running 60 s after the signal")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    err = err.decode(errors="replace")
    assert "Application shutdown complete" in err, err[-3000:]  # the lifespan's stop ran to its end
    assert "leaked" not in err, err[-3000:]
    assert "Traceback" not in err, err[-6000:]
    assert "did not stop" not in err, err[-3000:]  # no worker ended by force
    # uvicorn re-raises the signal it handled once the shutdown is complete (SIGINT ends as its
    # KeyboardInterrupt, caught: status 0; SIGTERM ends the process by that signal: -15)
    allowed = (0, -signal.SIGTERM) if sig == signal.SIGTERM else (0,)
    assert proc.returncode in allowed, proc.returncode


def test_a_stop_does_not_wait_for_a_running_design():
    """A design in progress when the lab stops is ended with its process, not waited for: a worker that
    waited (its warm-up design compiles for seconds on a busy machine) outlived the router's grace and
    was terminated, leaving its design executor's semaphores behind."""
    import maglev

    from app.live.manager import LabManager
    from app.settings import Settings

    labs = LabManager(Settings(design_process=True, viser_port=0))
    labs.start()
    stopper = None
    try:
        labs.designer(maglev.load_config("pabst-pid"))  # the warm-up is done: the process is up
        procs = list(labs._design_proc._processes.values())
        assert len(procs) == 1 and procs[0].is_alive()
        busy = labs._design_proc.submit(time.sleep, 600)  # a design that would take ten minutes
        deadline = time.monotonic() + 60
        while not busy.running():
            assert time.monotonic() < deadline, "the long job did not start"
            time.sleep(0.05)
        stopper = threading.Thread(target=labs.stop, daemon=True)
        stopper.start()
        stopper.join(timeout=60)
        assert not stopper.is_alive(), "stop() waited for the running design"
        procs[0].join(timeout=10)
        assert not procs[0].is_alive()
        assert busy.done()  # failed (its process is gone), not left pending
    finally:
        if stopper is None:
            labs.stop()


# ---------------------------------------------------------------------------------------------------
# replicas starting together on one empty PostgreSQL
# ---------------------------------------------------------------------------------------------------
def _at_once(n: int, fn) -> list:
    """``fn(i)`` in ``n`` threads released together; the results (or exceptions) in order."""
    barrier = threading.Barrier(n)
    out: list = [None] * n

    def run(i: int) -> None:
        barrier.wait(timeout=60)
        try:
            out[i] = fn(i)
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            out[i] = exc
    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads)
    return out


@pytest.mark.services  # a PostgreSQL cluster of its own
def test_stores_created_at_once_on_an_empty_postgres_all_start(tmp_path):
    """Each ProgressStore has its own engine and connections, as each replica does: all of them make the
    tables of one empty database at the same moment (PostgreSQL's catalog refused all but one with
    UniqueViolation pg_type_typname_nsp_index), then write the same new student at the same moment."""
    import psycopg
    import sqlalchemy as sa

    from app.progress import ProgressStore, students
    from tests.pgcluster import pg_cluster

    n, rounds = 6, 4
    with pg_cluster() as pg:
        for k in range(rounds):
            with psycopg.connect(pg.url, autocommit=True, connect_timeout=10) as conn:
                conn.execute(f"CREATE DATABASE round{k}")
            url = pg.url.rsplit("/", 1)[0] + f"/round{k}"
            got = _at_once(n, lambda i: ProgressStore(url, spool=tmp_path / f"r{k}-{i}.jsonl"))
            errors = [g for g in got if isinstance(g, BaseException)]
            assert not errors, f"round {k}: {len(errors)} of {n} stores failed: {errors[0]!r}"
            try:
                assert all(s._ready and not s._down for s in got)
                status = _at_once(n, lambda i: got[i].set_student("aluno-novo", f"Nome {i}"))
                assert status == ["saved"] * n, status
                with got[0].engine.connect() as c:
                    rows = c.execute(sa.select(students.c.id, students.c.name)).all()
                assert len(rows) == 1 and rows[0].id == "aluno-novo" and rows[0].name.startswith("Nome ")
                assert got[0].student_name("aluno-novo") == rows[0].name
            finally:
                for s in got:
                    s.close()


# ---------------------------------------------------------------------------------------------------
# the control pipe to a lab worker process
# ---------------------------------------------------------------------------------------------------
def test_a_late_answer_of_a_worker_is_not_taken_for_the_next_one():
    """A request to a lab worker that times out (a busy worker; /healthz asks for frame statistics
    with 2 s) is answered later all the same: that answer must not become the next request's."""
    from app.live.workers import LabRouter
    from app.settings import Settings

    router = LabRouter(Settings(lab_workers=1, design_process=False, max_sessions=2), 1)
    router.start()
    try:
        w = router.workers[0]
        for _ in range(50):  # a timeout of 0: the worker cannot have answered yet
            try:
                w.call("stats", timeout=0)
            except TimeoutError:
                break
        else:
            pytest.fail("no request timed out")
        assert w.call("state", sid="no-such-session") is None  # not the statistics answered late
        st = w.call("stats")
        assert st["live_sessions"] == 0 and "frame_times" in st
        assert router.session_state("no-such-session") is None
    finally:
        router.stop()
