"""The fault suite: ``kill -9`` of each kind of process while a class uses the lab.

One real service (``python -m app.server``: two lab workers, each with its design process, and the compute
processes), a class on it the whole time: 6 students whose labs stream frames (websockets through the
public port, as viser's page: they send back frame stamps, move the sampling-rate slider every few seconds
and reconnect when their connection ends) and 4 students answering questions in a loop (2 a number, 2 a
control law, graded in the compute processes), each acknowledged (2xx) answer noted. Then, in turn:

* a **lab worker**: its students' websockets close; within 10 s every student streams again (the lost ones
  on a new session that says the lab restarted), answers are acknowledged again, /healthz said degraded;
* a **compute process** (the busiest): the law answer in flight gets a clear 503, never a 500, every student's
  answers are acknowledged again, /healthz said degraded, and no answer waits for the new process's start (it
  starts in the background while the other process serves: before, the next job to take the lost slot
  started it, 4-22 s here);
* the **design processes** (every worker's): the labs keep streaming; once the students move their sliders
  again each gets a design at once (made in the worker until the new process is up: before, every design
  of the worker waited 4-25 s for it), and /healthz says degraded within a second even while nobody asks
  for a design (before: only once a design failed);
* the **public process**: it is down (no /healthz), its children end with it, a restarted one on the same
  port and database serves every student with their old cookies (the same lab ids, the same student ids).

At the end every acknowledged answer is in the database file and in the instructor's progress.
Loopback only; every wait is bounded and the measured times are in the assertion messages.
"""

from __future__ import annotations

import asyncio
import collections
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

from tests.live_probe import ProbeClient
from tests.conftest import free_port, issued_lab

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "fault-suite-instructor-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
NUMBER = ("pabst-1-malha-aberta", "equilibrio", "ie")  # a number question (its answer computed at load)
LAW = ("fault-lei", "lei", "lei-1k")  # a controller question: each answer compiles and runs a law in compute
HEAL = 10.0  #: [s] the promise: every student has a working lab again (and answers are acknowledged) within it
WATCH = 40.0  #: [s] how long a case watches for the heal (past HEAL only to measure how late it is)
STREAMING = 15  #: sphere moves on one live connection after the kill that make a "working lab"
FRESH = 1.0  #: [s] ... the newest of them at most this old
RETRY = 0.5  #: [s] a student's page connects again this long after its websocket ended
SLIDER_PERIOD = 2.0  #: [s] each lab student moves the sampling-rate slider this often (a design each time)
IDLE = 4.0  #: [s] the design processes lie dead with no design asked for this long
PROMPT = 2.5  #: [s] longer than any steady answer or design here (< 1 s), shorter than any process start (>= 4 s)
POLES = ("Polos de malha fechada", "Closed-loop poles")  #: the design panel's heading once a design is shown

LAW_TEXT = """state e1 = 0
state e2 = 0
state v1 = 0
Kp = 60.0
Ti = 0.002734617557640367
Td = 0.001108519527998742
q0 = Kp * (1 + T0 / (2 * Ti) + Td / T0)
q1 = -Kp * (1 + 2 * Td / T0 - T0 / (2 * Ti))
q2 = Kp * Td / T0
e = r - i
v = v1 + q0 * e + q1 * e1 + q2 * e2
v1 = clip(v, -v_max, v_max)
e2 = e1
e1 = e
"""

LAW_SHEET = '''+++
id = "fault-lei"
title.pt = "Uma lei de corrente"
title.en = "A current law"
source = "Pabst (2018)"
section = "3.2.1"
preset = "pabst-inner"
duration = 0.1

[[steps]]
id = "lei"
title.pt = "Envie uma lei"
title.en = "Submit a law"
set = { "sampling.f0" = 1000.0 }
open = ["law.source"]

[[steps.questions]]
id = "lei-1k"
kind = "controller"
prompt.pt = """Envie uma lei de controle de corrente."""
prompt.en = """Submit a current control law."""
output = "v"
duration = 0.1
solution = """%s"""
criteria = [{ simulate = "saturated_fraction", max = 0.05 }]
+++

::: intro pt
Uma lei de corrente (a suíte de falhas, tests/test_fault_suite.py).

::: intro en
A current law (the fault suite, tests/test_fault_suite.py).

::: lei pt
Envie a lei.

::: lei en
Submit the law.
''' % LAW_TEXT

#: what each kind's loss reads like in /healthz's problems
PROBLEM = {"worker": re.compile(r"lab worker \d+ died"), "compute": re.compile(r"^compute: "),
           "design": re.compile(r"design process")}

RESULTS: dict[str, dict] = {}  #: measured figures per case, printed at the end (pytest -s)


# ---------------------------------------------------------------------------------------------------
# processes, read from /proc (no psutil)
# ---------------------------------------------------------------------------------------------------
def _stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()  # [0] state, [1] ppid, ... [10] utime, [11] stime
    except (OSError, IndexError):
        return None


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _children(pid: int) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit() and (st := _stat(int(d))) is not None and int(st[1]) == pid and st[0] not in ("Z", "X"):
            out.append(int(d))
    return out


def _spawned(pid: int) -> bool:
    """A multiprocessing ``spawn`` child (a lab worker, a compute or a design process), not the resource tracker."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return b"spawn_main" in f.read()
    except OSError:
        return False


def _nice(pid: int) -> int:
    st = _stat(pid)
    return int(st[16]) if st else 0


def _cpu(pid: int) -> int:
    st = _stat(pid)
    return int(st[11]) + int(st[12]) if st else 0


@dataclass
class Tree:
    """The service's processes: its lab workers and compute processes are ``spawn`` children of the public
    process, the compute ones niced (``compute_niceness``); each worker's design process is its own child."""

    public: int
    workers: list[int]
    compute: list[int]
    design: dict[int, list[int]]  # worker pid -> its design process (none while a dead one is not replaced)

    @classmethod
    def of(cls, public: int) -> "Tree":
        mine = _nice(public)
        kids = [c for c in _children(public) if _spawned(c)]
        if mine < 19:
            workers = sorted(c for c in kids if _nice(c) == mine)
        else:  # no room to nice below us: a worker is the one with a child (its design process)
            workers = sorted(c for c in kids if any(_spawned(g) for g in _children(c)))
        return cls(public, workers, sorted(set(kids) - set(workers)),
                   {w: [g for g in _children(w) if _spawned(g)] for w in workers})

    def everyone(self) -> list[int]:
        return [self.public, *self.workers, *self.compute, *(p for g in self.design.values() for p in g)]


# ---------------------------------------------------------------------------------------------------
# the service, on one port for its whole life (a restart keeps it: the students' pages point there)
# ---------------------------------------------------------------------------------------------------
class Service:
    def __init__(self, tmp: Path, labs: Path):
        self.tmp, self.labs = tmp, labs
        self.db, self.spool = tmp / "progress.db", tmp / "answers.spool.jsonl"
        self.port = free_port()
        self.procs: list[subprocess.Popen] = []

    @property
    def proc(self) -> subprocess.Popen:
        return self.procs[-1]

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 240.0) -> float:
        """Start it and wait until it serves both worksheets; returns the seconds that took."""
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAGLEV_")}
        env.update(MAGLEV_DATABASE_URL=f"sqlite:///{self.db}", MAGLEV_LABS=str(self.labs),
                   MAGLEV_INSTRUCTOR_TOKEN=TOKEN, MAGLEV_ANSWER_SPOOL=str(self.spool), MAGLEV_LAB_WORKERS="2",
                   MAGLEV_MAX_SESSIONS="16", MAGLEV_COMPUTE_SLOTS="2", MAGLEV_LOG_LEVEL="warning",
                   PYTHONUNBUFFERED="1")
        log = self.tmp / f"service-{len(self.procs) + 1}.log"
        t0 = time.monotonic()
        with open(log, "wb") as out:
            self.procs.append(subprocess.Popen(
                [sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port", str(self.port)], cwd=ROOT,
                env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True))
        self.log = log
        while True:
            if self.proc.poll() is not None:
                raise AssertionError(f"the service exited ({self.proc.returncode}):\n{log.read_text()[-3000:]}")
            try:
                if all(httpx.get(f"{self.base}{p}", timeout=5, trust_env=False).status_code == 200
                       for p in ("/healthz", f"/api/worksheets/{NUMBER[0]}", f"/api/worksheets/{LAW[0]}")):
                    return time.monotonic() - t0
            except httpx.HTTPError:
                pass
            if time.monotonic() - t0 > timeout:
                raise AssertionError(f"the service did not start within {timeout:g} s:\n{log.read_text()[-3000:]}")
            time.sleep(0.2)

    def close(self) -> None:
        for p in self.procs:  # each run's process group: its public process and whatever it left behind
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=30)


# ---------------------------------------------------------------------------------------------------
# the class: 6 labs (asyncio, one thread), 4 students answering (threads), /healthz every 0.2 s
# ---------------------------------------------------------------------------------------------------
class _Watched(dict):
    """A ProbeClient's markdown store that notes when a design panel with a design in it arrives."""

    def __init__(self, times: list[float]):
        super().__init__()
        self.times = times

    def __setitem__(self, key, value):
        if isinstance(value, str) and any(p in value for p in POLES):
            self.times.append(time.monotonic())
        super().__setitem__(key, value)


class Connection(ProbeClient):
    """One websocket of a student's page (a new one after each reconnect)."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.design_times: list[float] = []
        self.markdown = _Watched(self.design_times)
        self.opened = time.monotonic()
        self.closed_at: float | None = None
        self.error: str | None = None

    def streaming(self, since: float, now: float) -> float | None:
        """When this open connection had brought STREAMING sphere moves after ``since`` (the newest FRESH s old)."""
        if self.closed_at is not None or self._ws is None:
            return None
        ups = [t for t in list(self.sphere_updates) if t > since]
        if len(ups) < STREAMING or now - ups[-1] > FRESH:
            return None
        return ups[STREAMING - 1]


@dataclass
class LabStudent:
    k: int
    sid: str
    headers: dict
    conns: list[Connection] = field(default_factory=list)
    moves: list[float] = field(default_factory=list)  # times the slider was moved

    @property
    def current(self) -> Connection | None:
        return self.conns[-1] if self.conns else None

    def open_at(self, t: float) -> Connection | None:
        return next((c for c in reversed(list(self.conns)) if c.opened <= t and (c.closed_at is None or c.closed_at > t)
                     and c.error is None), None)


class Lab:
    """Six students with the lab open, each its own browser (cookie) and session id."""

    def __init__(self, svc: Service, n: int = 6):
        self.svc = svc
        self.students = [LabStudent(k, *issued_lab(svc.base)) for k in range(n)]
        self.moving = threading.Event()
        self.moving.set()
        self._stop = False
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_until_complete, args=(self._run(),), daemon=True)

    def start(self) -> "Lab":
        self._thread.start()
        return self

    async def _run(self) -> None:
        await asyncio.gather(*(self._page(s) for s in self.students), *(self._slider(s) for s in self.students))

    async def _page(self, s: LabStudent) -> None:
        url = f"ws://127.0.0.1:{self.svc.port}/lab/pabst-pid/{s.sid}"
        while not self._stop:
            c = Connection(url, headers=s.headers, ack=True)
            s.conns.append(c)
            try:
                await c.run(100_000.0)  # until its websocket ends (or stop)
            except Exception as exc:  # refused: 403 while its worker restarts, nothing listening while the service
                c.error = f"{type(exc).__name__}: {exc}"[:160]
            c.closed_at = time.monotonic()
            c._ws = None
            if not self._stop:
                await asyncio.sleep(RETRY)

    async def _slider(self, s: LabStudent) -> None:
        await asyncio.sleep(0.3 * s.k)  # not all at once
        f0 = (2500.0, 3000.0)
        n = 0
        while not self._stop:
            await asyncio.sleep(SLIDER_PERIOD)
            c = s.current
            if not self.moving.is_set() or c is None or c._ws is None or "sampling.f0" not in c.controls:
                continue
            try:
                await c.set_control("sampling.f0", f0[n % 2])
                n += 1
                s.moves.append(time.monotonic())
            except Exception:  # its websocket just ended: the next one
                pass

    def stop(self) -> None:
        self._stop = True

        def end():
            for s in self.students:
                if s.current is not None and s.current._ws is not None:
                    s.current.stop()
        self._loop.call_soon_threadsafe(end)
        self._thread.join(timeout=30)
        assert not self._thread.is_alive(), "the lab students did not stop"

    def healed(self, since: float, new_for: set[int] | None = None, opened_after: float | None = None
               ) -> dict[int, float] | None:
        """Seconds after ``since`` at which each student had a working lab (None: not every one yet): a live
        connection bringing frames; for the students in ``new_for``, one opened after ``opened_after``
        (default ``since``)."""
        now, out = time.monotonic(), {}
        opened_after = since if opened_after is None else opened_after
        for s in self.students:
            c = s.current
            if c is None or (new_for is not None and s.k in new_for and c.opened <= opened_after):
                return None
            t = c.streaming(max(since, opened_after), now)
            if t is None:
                return None
            out[s.k] = max(0.0, t - since)
        return out

    def wait_healed(self, since: float, new_for: set[int] | None = None, extra_new=None,
                    opened_after: float | None = None) -> tuple[dict, float]:
        """Poll (0.2 s) until :meth:`healed`, at most WATCH s; returns (per student seconds or {}, seconds waited).

        ``extra_new()`` -> set: students found, while waiting, to need a new connection (their socket closed)."""
        t_end = since + WATCH
        while time.monotonic() < t_end:
            need = set(new_for or ()) | (extra_new() if extra_new else set())
            got = self.healed(since, need, opened_after)
            if got:
                return got, time.monotonic() - since
            time.sleep(0.2)
        return {}, time.monotonic() - since

    def report(self, since: float) -> str:
        now = time.monotonic()
        lines = []
        for s in self.students:
            c = s.current
            if c is None:
                lines.append(f"student {s.k}: no connection")
                continue
            ups = [t for t in list(c.sphere_updates) if t > since]
            lines.append(f"student {s.k}: {len(s.conns)} connections, current opened {c.opened - since:+.1f} s "
                         f"closed={c.closed_at is not None} error={c.error} close={c.close_code} moves after="
                         f"{len(ups)} newest {now - ups[-1] if ups else float('nan'):.1f} s ago")
        return "\n".join(lines)


class Answerers:
    """Four students answering in a loop, each its own client (cookie): 2 a number question, 2 a control law."""

    def __init__(self, svc: Service):
        self.svc = svc
        self.kinds = ["number", "number", "law", "law"]
        self.acked: list[dict] = []
        self.refused: list[tuple[float, int, object, str]] = []
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.inflight: dict[int, float | None] = {}  # student -> when its unanswered POST was sent
        self.threads = [threading.Thread(target=self._run, args=(k,), daemon=True) for k in range(len(self.kinds))]

    def _body(self, k: int, i: int) -> tuple[str, dict]:
        if self.kinds[k] == "number":
            ws, step, q = NUMBER
            answer = f"{k + 1}{i:05d}"  # a number, unique per student and attempt
        else:
            ws, step, q = LAW
            # 4 laws, each compiled once a process (the service stores the text stripped)
            answer = LAW_TEXT.strip().replace("Kp = 60.0", f"Kp = {55.0 + 2.5 * (i % 4)}")
        return ws, {"step": step, "question": q, "answer": answer, "name": f"Aluno {k}"}

    def _run(self, k: int) -> None:
        with httpx.Client(base_url=self.svc.base, timeout=90, trust_env=False) as c:
            i = 0
            while not self.stop.is_set():
                ws, body = self._body(k, i)
                t0 = time.monotonic()
                self.inflight[k] = t0
                try:
                    r = c.post(f"/api/worksheets/{ws}/answers", json=body)
                except httpx.HTTPError as exc:  # the service is down (killed): no answer, try again
                    self.inflight[k] = None
                    with self.lock:
                        self.refused.append((t0, k, type(exc).__name__, ""))
                    self.stop.wait(RETRY)
                    continue
                self.inflight[k] = None
                if r.status_code == 200:
                    with self.lock:
                        self.acked.append({"k": k, "sent": t0, "at": time.monotonic(), "student": c.cookies.get(
                            "maglev_student"), "worksheet": ws, "question": body["question"], "answer": body["answer"],
                            "stored": r.json()["stored"]})
                    i += 1
                else:
                    with self.lock:
                        self.refused.append((t0, k, r.status_code, r.text[:200]))
                self.stop.wait(0.2 if self.kinds[k] == "number" else 0.3)

    def start(self) -> "Answerers":
        for t in self.threads:
            t.start()
        return self

    def join(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=120)
        assert not any(t.is_alive() for t in self.threads)

    def acked_after(self, since: float) -> dict[int, float]:
        """Seconds after ``since`` of each student's first acknowledgement of an answer sent after it."""
        out: dict[int, float] = {}
        with self.lock:
            for a in self.acked:
                if a["sent"] > since and a["k"] not in out:
                    out[a["k"]] = a["at"] - since
        return out

    def latency(self, since: float, kinds: tuple[str, ...] = ("number", "law")) -> float:
        """The longest any answer sent after ``since`` waited (acknowledged, refused or still in flight) [s]."""
        now, worst = time.monotonic(), 0.0
        with self.lock:
            for a in self.acked:
                if a["sent"] > since and self.kinds[a["k"]] in kinds:
                    worst = max(worst, a["at"] - a["sent"])
        for k, t in list(self.inflight.items()):
            if t is not None and t > since and self.kinds[k] in kinds:
                worst = max(worst, now - t)
        return worst

    def wait_acked(self, since: float, deadline: float | None = None) -> tuple[dict[int, float], float]:
        t_end = deadline or since + WATCH
        while time.monotonic() < t_end:
            got = self.acked_after(since)
            if len(got) == len(self.kinds):
                return got, time.monotonic() - since
            time.sleep(0.2)
        return self.acked_after(since), time.monotonic() - since


class Health:
    """``/healthz`` every 0.2 s: (time, status or None when nothing answers, problems)."""

    def __init__(self, svc: Service):
        self.svc = svc
        self.samples: list[tuple[float, str | None, list[str]]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(timeout=3, trust_env=False) as c:
            while not self.stop.is_set():
                t = time.monotonic()
                try:
                    h = c.get(f"{self.svc.base}/healthz").json()
                    self.samples.append((t, h["status"], list(h["problems"])))
                except (httpx.HTTPError, ValueError, KeyError):
                    self.samples.append((t, None, []))
                self.stop.wait(max(0.0, 0.2 - (time.monotonic() - t)))

    def start(self) -> "Health":
        self.thread.start()
        return self

    def degraded(self, kind: str, since: float, until: float | None = None) -> float | None:
        """Seconds after ``since`` of the first degraded /healthz naming this kind's loss (None: none)."""
        for t, status, problems in list(self.samples):
            if t > since and (until is None or t <= until) and status == "degraded" \
                    and any(PROBLEM[kind].search(p) for p in problems):
                return t - since
        return None

    def down(self, since: float) -> tuple[float, float] | None:
        """(first, last) seconds after ``since`` at which /healthz did not answer."""
        ts = [t - since for t, status, _ in list(self.samples) if t > since and status is None]
        return (ts[0], ts[-1]) if ts else None

    def seen(self, since: float) -> list[tuple[float, str | None, list[str]]]:
        return [(round(t - since, 1), s, p) for t, s, p in list(self.samples) if t > since]


@dataclass
class Class:
    svc: Service
    lab: Lab
    answers: Answerers
    health: Health
    start_s: float


@pytest.fixture(scope="module")
def cls(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fault-suite")
    labs = tmp / "labs"
    labs.mkdir()
    shutil.copy(ROOT / "labs" / f"{NUMBER[0]}.md", labs)
    (labs / f"{LAW[0]}.md").write_text(LAW_SHEET, encoding="utf-8")
    svc = Service(tmp, labs)
    lab = answers = health = None
    try:
        started = svc.start()
        health = Health(svc).start()
        lab = Lab(svc).start()
        answers = Answerers(svc).start()
        c = Class(svc, lab, answers, health, started)
        t0 = time.monotonic()
        got, waited = lab.wait_healed(t0)  # every student streaming, every answerer acknowledged once
        assert got, f"the class did not get going in {waited:.0f} s:\n{lab.report(t0)}"
        acked, _ = answers.wait_acked(0.0, deadline=time.monotonic() + 90)  # a first law starts a compute process
        assert len(acked) == 4, f"not every student's answer was acknowledged: {acked} {answers.refused[-5:]}"
        RESULTS["start"] = {"service_s": round(started, 1)}
        yield c
    finally:
        for part in (answers, lab):
            if part is not None:
                try:
                    part.join() if part is answers else part.stop()
                except AssertionError:
                    pass
        if health is not None:
            health.stop.set()
            health.thread.join(timeout=10)
        svc.close()
        if RESULTS:
            print("\nfault suite, measured:")
            for k, v in RESULTS.items():
                print(f"  {k}: {v}")


def _settle(c: Class, timeout: float = 150.0, designs: bool = True) -> Tree:
    """Wait until the service has its two lab workers (each with its design process unless not ``designs``),
    the class streams and the answers are acknowledged promptly."""
    t0 = time.monotonic()
    while True:
        tree = Tree.of(c.svc.proc.pid)
        if len(tree.workers) == 2 and (not designs or all(tree.design.get(w) for w in tree.workers)):
            break
        assert time.monotonic() - t0 < timeout, f"the service's processes did not settle in {timeout:g} s: {tree}"
        time.sleep(0.2)
    got, waited = c.lab.wait_healed(time.monotonic())
    assert got, f"the class is not streaming before the kill ({waited:.0f} s):\n{c.lab.report(t0)}"
    # answers steady: both compute processes started (a second one starts when two laws overlap, in seconds
    # of CPU: a kill then would measure its start) and each student's last answers acknowledged promptly
    while True:
        now, tree = time.monotonic(), Tree.of(c.svc.proc.pid)
        recent = {k: [a["at"] - a["sent"] for a in list(c.answers.acked) if a["k"] == k][-4:] for k in range(4)}
        quiet = not [r for r in list(c.answers.refused) if r[0] > now - 3] and not [
            t for t in list(c.answers.inflight.values()) if t is not None and now - t > 1.5]
        if len(tree.compute) == 2 and quiet and all(len(v) == 4 and max(v) < 1.5 for v in recent.values()):
            return tree
        assert now - t0 < timeout, f"the answers did not settle in {timeout:g} s: {tree} {recent}"
        time.sleep(0.2)


def _no_500(c: Class, since: float) -> None:
    bad = [r for r in list(c.answers.refused) if r[0] > since and r[2] == 500]
    assert not bad, f"an answer got a 500 after the kill: {bad[:3]}"


# ---------------------------------------------------------------------------------------------------
# the cases, in order (each leaves the service whole for the next)
# ---------------------------------------------------------------------------------------------------
def test_a_killed_lab_worker(cls):
    c = cls
    tree = _settle(c)
    victim = tree.workers[0]
    os.kill(victim, signal.SIGKILL)
    t_kill = time.monotonic()
    before = {s.k: s.open_at(t_kill) for s in c.lab.students}

    def lost() -> set[int]:  # the students whose websocket the kill ended
        return {k for k, conn in before.items() if conn is not None and conn.closed_at is not None}
    healed, waited = c.lab.wait_healed(t_kill, extra_new=lost)
    acked, _ = c.answers.wait_acked(t_kill)
    degraded = c.health.degraded("worker", t_kill)
    victims = sorted(lost())
    notice = {k: any("data-restarted" in conn.readout() for conn in c.lab.students[k].conns if conn.opened > t_kill)
              for k in victims}
    worst = max(healed.values()) if healed else None
    RESULTS["lab worker"] = {"students_lost": victims, "heal_s": round(worst, 1) if worst else None,
                             "answers_acked_s": round(max(acked.values()), 1) if len(acked) == 4 else acked,
                             "degraded_after_s": degraded}
    assert healed and worst <= HEAL, (
        f"after kill -9 of a lab worker not every student streamed again within {HEAL:g} s (waited {waited:.1f} s; "
        f"per student {healed}):\n{c.lab.report(t_kill)}")
    assert victims, "the killed worker held none of the 6 sessions: the case proves nothing"
    assert all(notice.values()), f"a lost session's student got no 'the lab restarted' notice: {notice}"
    assert len(acked) == 4 and max(acked.values()) <= HEAL, f"answers acknowledged again after (s): {acked}"
    assert degraded is not None, f"/healthz never said degraded: {c.health.seen(t_kill)[:10]}"
    _no_500(c, t_kill)
    t_back = time.monotonic()
    _settle(c)  # replaced: two workers again (before the next case)
    RESULTS["lab worker"]["replaced_after_s"] = round(time.monotonic() - t_kill, 1)
    assert victim not in Tree.of(c.svc.proc.pid).workers
    print(f"\nlab worker {victim} killed: {len(victims)} sessions lost, every student streaming after {worst:.1f} s;"
          f" replaced after {time.monotonic() - t_kill:.1f} s (settled in {time.monotonic() - t_back:.1f} s)")


def test_a_killed_compute_process(cls):
    c = cls
    _settle(c)
    compute = Tree.of(c.svc.proc.pid).compute
    cpu0 = {p: _cpu(p) for p in compute}
    time.sleep(0.5)
    victim = max(compute, key=lambda p: _cpu(p) - cpu0[p])  # the busiest: most likely grading a law right now
    os.kill(victim, signal.SIGKILL)
    t_kill = time.monotonic()
    acked, _ = c.answers.wait_acked(t_kill)
    healed, _ = c.lab.wait_healed(t_kill)
    _settle(c)  # two compute processes again, and no answer waiting: the slot's replacement has been paid for
    replaced = time.monotonic() - t_kill
    degraded = c.health.degraded("compute", t_kill)
    lost = [r for r in list(c.answers.refused) if r[0] > t_kill - 1 and r[2] == 503]
    RESULTS["compute"] = {"answers_acked_s": {k: round(v, 1) for k, v in sorted(acked.items())},
                          "longest_answer_wait_s": round(c.answers.latency(t_kill), 1),
                          "replaced_after_s": round(replaced, 1), "labs_s": round(max(healed.values()), 1)
                          if healed else None, "degraded_after_s": degraded, "answers_lost_in_flight": len(lost)}
    refused = [r for r in c.answers.refused if r[0] > t_kill][:4]
    assert len(acked) == 4, (f"after kill -9 of a compute process not every student's answer was acknowledged again "
                             f"within {WATCH:g} s: {acked} (refusals: {refused})")
    assert healed and max(healed.values()) <= HEAL, f"labs: {healed}\n{c.lab.report(t_kill)}"
    assert degraded is not None, f"/healthz never said degraded: {c.health.seen(t_kill)[:10]}"
    _no_500(c, t_kill)
    for _, _, status, text in lost:  # the law in flight: a clear error, not a 500
        assert "processo de cálculo parou" in text or "the computation" in text, text
    assert victim not in Tree.of(c.svc.proc.pid).compute


def test_after_a_compute_kill_no_answer_waits_for_a_process_start(cls):
    got = RESULTS.get("compute")
    if not got or len(got["answers_acked_s"]) < 4:
        pytest.skip("test_a_killed_compute_process did not measure it")
    assert max(got["answers_acked_s"].values()) <= HEAL and got["longest_answer_wait_s"] <= PROMPT, (
        f"every student acknowledged again within {HEAL:g} s and no answer waiting more than {PROMPT:g} s "
        f"(a law is graded in well under 1 s): {got}")


def test_a_killed_design_process(cls):
    c = cls
    _settle(c)
    c.lab.moving.clear()  # the students only watch: nobody asks for a design
    time.sleep(SLIDER_PERIOD + 2.0)  # the designs asked for before are done (debounce 0.2 s, at most 1 s)
    tree = Tree.of(c.svc.proc.pid)
    victims = [p for w in tree.workers for p in tree.design[w]]
    for p in victims:
        os.kill(p, signal.SIGKILL)
    t_kill = time.monotonic()
    time.sleep(IDLE)
    idle_degraded = c.health.degraded("design", t_kill)
    watching, _ = c.lab.wait_healed(t_kill)  # the frames never needed the design process
    RESULTS["design (idle)"] = {"watched_s": IDLE, "degraded_after_s": idle_degraded,
                                "labs_streaming_s": round(max(watching.values()), 1) if watching else None}
    c.lab.moving.set()  # the students move their sliders again: each move asks for a design
    t_move = time.monotonic()

    def designed() -> dict[int, float] | None:  # seconds from each student's first move to the design it brought
        out = {}
        for s in c.lab.students:
            cur = s.current
            moved = next((t for t in list(s.moves) if t > t_move), None)
            ts = [t for t in list(cur.design_times) if moved and t > moved] if cur else []
            if not ts:
                return None
            out[s.k] = ts[0] - moved
        return out
    got = None
    while time.monotonic() < t_move + WATCH and not (got := designed()):
        time.sleep(0.2)
    healed, _ = c.lab.wait_healed(t_kill)
    acked, _ = c.answers.wait_acked(t_kill)
    degraded = c.health.degraded("design", t_move)
    RESULTS["design"] = {"design_after_move_s": {k: round(v, 1) for k, v in (got or {}).items()},
                         "degraded_after_moving_s": degraded,
                         "answers_acked_s": {k: round(v, 1) for k, v in sorted(acked.items())}}
    assert watching and max(watching.values()) <= HEAL, f"labs while the design processes lay dead: {watching}"
    assert got, (f"not every student got a design within {WATCH:g} s of moving a slider again "
                 f"({IDLE:g} s after the kill):\n{c.lab.report(t_kill)}")
    assert healed and max(healed.values()) <= HEAL, f"labs: {healed}\n{c.lab.report(t_kill)}"
    assert len(acked) == 4 and max(acked.values()) <= HEAL, f"answers acknowledged again after (s): {acked}"
    assert degraded is not None, f"/healthz never said degraded: {c.health.seen(t_move)[:20]}"
    _no_500(c, t_kill)
    assert not set(victims) & set(p for g in Tree.of(c.svc.proc.pid).design.values() for p in g)


def test_after_a_design_kill_a_slider_move_gets_its_design_at_once(cls):
    got = RESULTS.get("design")
    if not got or len(got["design_after_move_s"]) < 6:
        pytest.skip("test_a_killed_design_process did not measure it")
    assert max(got["design_after_move_s"].values()) <= PROMPT, (
        f"seconds from each student's slider move to its design (steady: well under 1 s): {got}")


def test_a_dead_design_process_is_reported_before_the_next_design(cls):
    got = RESULTS.get("design (idle)")
    if got is None:
        pytest.skip("test_a_killed_design_process did not run")
    assert got["degraded_after_s"] is not None, (f"/healthz did not say degraded within {IDLE:g} s of kill -9 of the "
                                                 f"design processes while no design was asked for: {got}")


def test_a_killed_public_process(cls):
    c = cls
    tree = _settle(c, designs=False)  # a worker nobody asked a design of since the last case may have none
    old = tree.everyone()
    before = {a["k"]: a["student"] for a in list(c.answers.acked)}
    os.kill(c.svc.proc.pid, signal.SIGKILL)
    t_kill = time.monotonic()
    c.svc.proc.wait(timeout=30)
    t0 = time.monotonic()
    while any(_alive(p) for p in old):  # its workers, compute and design processes end with it (app/live/lifeline.py)
        left = [p for p in old if _alive(p)]
        assert time.monotonic() - t0 < 15 or not left, f"left running after the public process was killed: {left}"
        time.sleep(0.1)
    orphans_gone = time.monotonic() - t_kill
    time.sleep(1.0)
    down = c.health.down(t_kill)
    restart = c.svc.start()  # the same port and database, a new process
    t_up = time.monotonic()
    # every student on a new connection (the old ones died with the process), streaming within HEAL of the restart
    healed, waited = c.lab.wait_healed(t_up, new_for={s.k for s in c.lab.students}, opened_after=t_kill)
    acked, _ = c.answers.wait_acked(t_up)
    RESULTS["public"] = {"down_s": (round(down[0], 1), round(down[1], 1)) if down else None,
                         "children_gone_s": round(orphans_gone, 1), "restart_s": round(restart, 1),
                         "labs_after_restart_s": round(max(healed.values()), 1) if healed else None,
                         "answers_after_restart_s": {k: round(v, 1) for k, v in sorted(acked.items())}}
    assert down, f"/healthz answered after the public process was killed: {c.health.seen(t_kill)[:5]}"
    assert healed and max(healed.values()) <= HEAL, (
        f"after the restart ({restart:.1f} s) not every student streamed again within {HEAL:g} s "
        f"(waited {waited:.1f} s; {healed}):\n{c.lab.report(t_up)}")
    # a number answer at once; a law waits for the new service's first compute process to start (on demand)
    assert len(acked) == 4, f"answers acknowledged again after the restart (s): {acked}"
    assert max(v for k, v in acked.items() if c.answers.kinds[k] == "number") <= HEAL, acked
    after = {}
    for a in list(c.answers.acked):
        if a["sent"] > t_up:
            after.setdefault(a["k"], a["student"])
    assert after == before, "a student's cookie was not taken after the restart (a new student id)"


def test_no_acknowledged_answer_is_lost(cls):
    c = cls
    c.answers.join()
    acked = list(c.answers.acked)
    assert not [r for r in c.answers.refused if r[2] == 500], "an answer got a 500"
    assert {a["stored"] for a in acked} <= {"saved", "queued"}

    def progress():
        r = httpx.get(f"{c.svc.base}/api/instructor/progress", headers=AUTH, timeout=30, trust_env=False)
        return r.status_code == 200 and r.json()["queued"] == 0 and r.json()
    t0 = time.monotonic()
    while not (prog := progress()):  # a queued answer reaches the database
        assert time.monotonic() - t0 < 60, "the spooled answers did not reach the database"
        time.sleep(0.5)
    con = sqlite3.connect(c.svc.db)  # the file itself, read with the stdlib driver
    try:
        rows = collections.Counter(con.execute("SELECT student_id, worksheet, question, answer FROM answers"))
    finally:
        con.close()
    want = collections.Counter((a["student"], a["worksheet"], a["question"], a["answer"]) for a in acked)
    missing = want - rows
    RESULTS["answers"] = {"acknowledged": len(acked), "stored": sum(rows.values()), "missing": sum(missing.values())}
    assert not missing, f"{sum(missing.values())} of {len(acked)} acknowledged answers are not in the database"
    from app.security import public_id

    attempts = {(st["student_id"], sheet["worksheet"]): sum(q["attempts"] for q in st["questions"])
                for sheet in prog["worksheets"] for st in sheet["students"]}
    for (student, ws), n in collections.Counter((a["student"], a["worksheet"]) for a in acked).items():
        # at least what was acknowledged; a few more at most (a POST in flight at a kill)
        got = attempts.get((public_id(student), ws), 0)
        assert n <= got <= n + 3, (student, ws, n, got)
