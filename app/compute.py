"""The REST API's computations (``POST /api/simulate``, ``POST /api/design``, and the grading of a student's
control law): a bounded queue, at lower priority.

Measured before (issue 12, row 6; 2 cores): 4 parallel 60 s simulations at dt = 3e-7 took 6 live
sessions from 34 to 21 frames/s, and 4 parallel 200k-row JSON runs made ``/healthz`` take 8.2 s
(json.dumps of a large result is one C call that holds the public process's GIL for seconds).

Now a run goes to a small process pool (``compute_slots``, default one per core) whose processes are
niced (``compute_niceness`` = 10: they get the CPU the live frames leave over), and the result is
encoded there too, so the public process only copies bytes. At most ``compute_slots +
compute_queue`` requests are admitted; the next one gets 429 with a Retry-After estimated from the
recent run times. An engine other than ``maglev`` (tests hand one to ``create_app``) runs in
threads, admitted the same way.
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
from typing import Any, Callable


class Busy(Exception):
    """Every slot and queue place is taken: answer 429 with ``retry_after`` seconds."""

    def __init__(self, retry_after: float):
        super().__init__(f"busy; retry after {retry_after:.0f} s")
        self.retry_after = retry_after


def compute_init(parent_pid: int, niceness: int) -> None:
    """Start of a compute process: end with the service, and yield the CPU to the live frames."""
    from app.live.session import design_process_init

    design_process_init(parent_pid, niceness)


class ComputeQueue:
    def __init__(self, slots: int, queue: int, niceness: int, processes: bool):
        self.slots = slots or max(1, os.cpu_count() or 1)
        self.limit = self.slots + queue
        self.niceness = niceness
        self.processes = processes
        self.admitted = 0
        self._lock = threading.Lock()
        self._pool: ProcessPoolExecutor | None = None
        self._durations: list[float] = []

    def _executor(self):
        if not self.processes:
            return None
        with self._lock:
            if self._pool is None:
                from app.live.lifeline import sigint_blocked

                with sigint_blocked():
                    self._pool = ProcessPoolExecutor(max_workers=self.slots,
                                                     mp_context=multiprocessing.get_context("spawn"),
                                                     initializer=compute_init, initargs=(os.getpid(), self.niceness))
            return self._pool

    def retry_after(self) -> float:
        d = sorted(self._durations[-20:])
        typical = d[len(d) // 2] if d else 2.0
        return max(1.0, math.ceil(typical * max(1, self.admitted - self.slots + 1) / self.slots))

    def _admit(self) -> float:
        """Take a place, or :class:`Busy` at once when every slot and queue place is taken."""
        with self._lock:
            if self.admitted >= self.limit:
                raise Busy(self.retry_after())
            self.admitted += 1
        return time.monotonic()

    def _release(self, t0: float) -> None:
        with self._lock:
            self.admitted -= 1
            self._durations = (self._durations + [time.monotonic() - t0])[-50:]

    async def run(self, fn: Callable, *args: Any) -> Any:
        """``fn(*args)`` in a compute process (or a thread), or :class:`Busy` at once when full."""
        t0 = self._admit()
        try:
            pool = self._executor()
            loop = asyncio.get_running_loop()
            if pool is None:
                from fastapi.concurrency import run_in_threadpool

                return await run_in_threadpool(fn, *args)
            return await loop.run_in_executor(pool, fn, *args)
        finally:
            self._release(t0)

    def run_blocking(self, fn: Callable, *args: Any) -> Any:
        """As :meth:`run`, for a caller that is itself in a worker thread (a plain ``def`` route)."""
        t0 = self._admit()
        try:
            pool = self._executor()
            return fn(*args) if pool is None else pool.submit(fn, *args).result()
        finally:
            self._release(t0)

    def shutdown(self) -> None:
        with self._lock:
            pool, self._pool = self._pool, None
        if pool is not None:
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                if proc.is_alive():
                    proc.terminate()
            pool.shutdown(wait=True, cancel_futures=True)


def encode_json(doc: Any) -> bytes:
    """As JSONResponse encodes (no NaN: :func:`app.exporting.jsonable` made them null)."""
    from app.exporting import jsonable

    return json.dumps(jsonable(doc), ensure_ascii=False, allow_nan=False, indent=None,
                      separators=(",", ":")).encode("utf-8")


