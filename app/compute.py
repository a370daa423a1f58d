"""The REST API's computations (``POST /api/simulate``, ``POST /api/design``, and the grading of a student's
control law): a bounded queue, at lower priority.

Measured without it (2 cores): 4 parallel 60 s simulations at dt = 3e-7 took 6 live
sessions from 34 to 21 frames/s, and 4 parallel 200k-row JSON runs made ``/healthz`` take 8.2 s
(json.dumps of a large result is one C call that holds the public process's GIL for seconds).

A run goes to one of ``compute_slots`` processes (default one per core, each a pool of one) that are
niced (``compute_niceness`` = 10: they get the CPU the live frames leave over), and the result is
encoded there too, so the public process only copies bytes. At most ``compute_slots +
compute_queue`` requests are admitted, at most ``compute_per_owner`` of them from one browser (else
one address); the next one gets 429 with a Retry-After estimated from the recent run times. A job
runs at most ``compute_timeout`` seconds in ``compute_memory_mb`` of address space: past the time
its own process is killed; a process that dies (killed, out of memory) is replaced, the job in
flight answered with :class:`Lost` (503), and ``/healthz`` reports the loss for a minute
(tests/test_security_compute_faults.py). An engine other than ``maglev`` (tests hand one to
``create_app``) runs in threads, admitted the same way.
"""

from __future__ import annotations

import asyncio
import json
import math
import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable


class Busy(Exception):
    """Every slot and queue place is taken (or this client's share of them): answer 429 with ``retry_after`` seconds."""

    def __init__(self, retry_after: float):
        super().__init__(f"busy; retry after {retry_after:.0f} s")
        self.retry_after = retry_after


class Lost(Exception):
    """A computation that did not finish: its process died (killed, out of memory) or it ran past the
    time limit and was killed. Answered 503 with :attr:`pt` / :attr:`en` (app/main.py)."""

    def __init__(self, why: str, limit: float | None = None):
        self.why = why
        if why == "time":
            self.pt = (f"o cálculo passou do limite de {limit:.0f} s e foi interrompido (uma lei ou simulação longa"
                       f" demais); simplifique-o e envie de novo")
            self.en = f"the computation ran past its {limit:.0f} s limit and was stopped; simplify it and submit again"
        else:
            self.pt = "o processo de cálculo parou no meio (memória esgotada ou encerrado); envie de novo"
            self.en = "the computation's process stopped midway (out of memory or ended); submit again"
        super().__init__(self.en)


def compute_init(parent_pid: int, niceness: int, memory_mb: int = 0) -> None:
    """Start of a compute process: end with the service, yield the CPU to the live frames, and never
    grow past ``memory_mb`` of address space (a job over it fails with MemoryError, or the process dies:
    either way the queue answers :class:`Lost` and replaces it)."""
    from app.live.session import design_process_init

    design_process_init(parent_pid, niceness)
    if memory_mb:
        import resource

        limit = memory_mb * 1024 * 1024
        try:
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        except (ValueError, OSError):  # a lower hard limit is already set: keep it
            pass


def _warm(module: str) -> bool:
    """A new compute process's first job: the imports of the core and of the job's module, and one short
    run (the compiled kernels loaded from their cache), before a job's time limit starts counting."""
    import importlib

    import maglev

    importlib.import_module(module)
    maglev.simulate(maglev.load_config("pabst-pid"), duration=0.01)
    return True


#: [s] the longest a new compute process may take to start (spawn, imports, kernels from the cache)
START_TIMEOUT = 180.0


class _Slot:
    """One compute process (a pool of one): a job past its time limit is killed with its process alone."""

    def __init__(self, make: Callable[[], ProcessPoolExecutor]):
        self._make = make
        self.pool: ProcessPoolExecutor | None = None

    def executor(self, module: str) -> ProcessPoolExecutor:
        """The slot's process, started (and ``module`` imported) if it had none."""
        if self.pool is None:
            pool = self._make()
            try:
                pool.submit(_warm, module).result(timeout=START_TIMEOUT)
            except Exception:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            self.pool = pool
        return self.pool

    def dead(self) -> bool:
        """Its process was started and is gone (killed while idle): the pool is broken."""
        procs = getattr(self.pool, "_processes", None)
        if self.pool is None or procs is None:
            return False
        return bool(getattr(self.pool, "_broken", False)) or any(not p.is_alive() for p in list(procs.values()))

    def kill(self, force: bool = True, wait: bool = False) -> None:
        """End its process (SIGKILL, or SIGTERM with ``force=False``); the next job starts a new one."""
        pool, self.pool = self.pool, None
        if pool is None:
            return
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            if proc.is_alive():
                proc.kill() if force else proc.terminate()
        pool.shutdown(wait=wait, cancel_futures=True)


class ComputeQueue:
    """``slots`` compute processes and ``queue`` places to wait for one; one owner (a browser, else an
    address) holds at most ``per_owner`` of the places; a job runs at most ``timeout`` seconds."""

    #: seconds /healthz reports a lost compute process after its loss
    LOSS_SHOWN = 60.0

    def __init__(self, slots: int, queue: int, niceness: int, processes: bool, timeout: float = 120.0,
                 memory_mb: int = 0, per_owner: int = 0):
        self.slots = slots or max(1, os.cpu_count() or 1)
        self.limit = self.slots + queue
        self.per_owner = per_owner or self.limit
        self.niceness = niceness
        self.processes = processes
        self.timeout = timeout
        self.memory_mb = memory_mb
        self.admitted = 0
        self._by_owner: dict[str, int] = {}
        self._lock = threading.Lock()
        self._free: list[_Slot] = [_Slot(self._new_pool) for _ in range(self.slots)]
        self._all = list(self._free)
        self._slot_ready = threading.Semaphore(self.slots)
        self._durations: list[float] = []
        self.losses: list[tuple[float, str]] = []  #: (monotonic time, "died" | "time") of each lost process
        self.lost_total = 0  #: processes lost since start (/metrics)
        self._closed = False

    def _new_pool(self) -> ProcessPoolExecutor:
        from app.live.lifeline import sigint_blocked

        with sigint_blocked():
            return ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                                       initializer=compute_init, initargs=(os.getpid(), self.niceness, self.memory_mb))

    def retry_after(self) -> float:
        d = sorted(self._durations[-20:])
        typical = d[len(d) // 2] if d else 2.0
        return max(1.0, math.ceil(typical * max(1, self.admitted - self.slots + 1) / self.slots))

    def _admit(self, owner: str | None) -> float:
        """Take a place, or :class:`Busy` at once when every slot and queue place (or the owner's share) is taken."""
        with self._lock:
            if self.admitted >= self.limit or (owner and self._by_owner.get(owner, 0) >= self.per_owner):
                raise Busy(self.retry_after())
            self.admitted += 1
            if owner:
                self._by_owner[owner] = self._by_owner.get(owner, 0) + 1
        return time.monotonic()

    def _release(self, t0: float, owner: str | None) -> None:
        with self._lock:
            self.admitted -= 1
            if owner:
                n = self._by_owner.get(owner, 1) - 1
                if n > 0:
                    self._by_owner[owner] = n
                else:
                    self._by_owner.pop(owner, None)
            self._durations = (self._durations + [time.monotonic() - t0])[-50:]

    def _lose(self, slot: _Slot, why: str) -> None:
        slot.kill()
        with self._lock:
            self.losses = (self.losses + [(time.monotonic(), why)])[-20:]
            self.lost_total += 1

    def _take(self, module: str) -> _Slot:
        """A free slot, one whose process is up first: a job never waits for a process to start while another
        is ready (a lost slot's new process starts in the background: :meth:`_restart`)."""
        while True:
            self._slot_ready.acquire()
            with self._lock:
                up = [i for i, s in enumerate(self._free) if s.pool is not None and not s.dead()]
                slot = self._free.pop(up[-1] if up else -1)
            if not slot.dead():
                return slot
            self._lose(slot, "died")  # its process died while idle: the loss noted, a new one started off this job
            self._restart(slot, module)

    def _restart(self, slot: _Slot, module: str) -> None:
        """Start a lost slot's new process in a thread of its own; the slot is free again once it is up."""
        def run() -> None:
            try:
                if not self._closed:
                    slot.executor(module)
            except Exception:  # it could not start: the next job that takes the slot tries again
                pass
            finally:
                self._give(slot)
        threading.Thread(target=run, name="maglev-compute-restart", daemon=True).start()

    def _give(self, slot: _Slot) -> None:
        with self._lock:
            self._free.append(slot)
        self._slot_ready.release()

    async def run(self, fn: Callable, *args: Any, owner: str | None = None) -> Any:
        """``fn(*args)`` in a compute process (or a thread), or :class:`Busy` at once when full; :class:`Lost`
        when its process dies or it runs past the time limit."""
        from fastapi.concurrency import run_in_threadpool

        return await run_in_threadpool(self.run_blocking, fn, *args, owner=owner)

    def run_blocking(self, fn: Callable, *args: Any, owner: str | None = None, timeout: float | None = None) -> Any:
        """As :meth:`run`, for a caller that is itself in a worker thread (a plain ``def`` route); ``timeout``
        replaces the queue's limit for this job."""
        limit = timeout or self.timeout
        t0 = self._admit(owner)
        try:
            if not self.processes:
                return fn(*args)
            slot = self._take(fn.__module__)
            lost = None
            try:
                try:
                    pool = slot.executor(fn.__module__)
                except (BrokenProcessPool, FutureTimeout, OSError):  # it could not even start
                    self._lose(slot, "died")
                    raise Lost("died") from None
                fut = pool.submit(fn, *args)
                try:
                    return fut.result(timeout=limit)
                except FutureTimeout:
                    lost = "time"
                    raise Lost("time", limit) from None
                except BrokenProcessPool:
                    lost = "died"
                    raise Lost("died") from None
            finally:
                if lost:  # its process killed (or dead): a new one starts in the background, not in the next job
                    self._lose(slot, lost)
                    self._restart(slot, fn.__module__)
                else:
                    self._give(slot)
        finally:
            self._release(t0, owner)

    def problems(self) -> list[str]:
        """What /healthz reports: a compute process lost in the last LOSS_SHOWN seconds, or dead now."""
        now = time.monotonic()
        out = [f"compute: a process {'ran past its time limit and was killed' if why == 'time' else 'died'}"
               f" {now - t:.0f} s ago (replaced)" for t, why in self.losses if now - t < self.LOSS_SHOWN]
        with self._lock:
            idle = list(self._free)
        out += ["compute: an idle process is dead (replaced at its next job)" for s in idle if s.dead()]
        return out

    def shutdown(self) -> None:
        self._closed = True
        with self._lock:
            slots = list(self._all)
        for slot in slots:
            slot.kill(force=False, wait=True)


def encode_json(doc: Any) -> bytes:
    """As JSONResponse encodes (no NaN: :func:`app.exporting.jsonable` made them null)."""
    from app.exporting import jsonable

    return json.dumps(jsonable(doc), ensure_ascii=False, allow_nan=False, indent=None,
                      separators=(",", ":")).encode("utf-8")


