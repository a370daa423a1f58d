"""How many lab workers and live sessions this service can hold: its CPUs and its memory limit.

The CPUs (app/cpus.py) set the number of lab workers; a cgroup memory limit (``--memory``, a Kubernetes limit,
compose's ``mem_limit``) may lower both, so that a class past the capacity is refused with the capacity
message ("cheio", ``max_sessions``) rather than the container killed by the kernel.

The rule, from what the issue's admin measured with podman on a 2-core host:

* idle: ``BASE_MB + WORKER_MB x workers`` (620 MB with 1 lab worker, 1063 MB with 2);
* each live session: ``SESSION_MB`` (11-13 MB measured; 30 sessions on 1 worker were 961 MB);
* ``HEADROOM`` of the limit is used (a compute job, the collector's peaks and the page cache take the rest).

A 1 GB container on 2 CPUs holds 1 worker and 22 sessions; 2 GB, 2 workers and 59. With no memory limit only the CPUs
and ``MAGLEV_MAX_SESSIONS`` count.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

log = logging.getLogger("maglev.app")

BASE_MB = 180.0  #: the public process, idle (1063 MB with 2 workers - 2 x 443)
WORKER_MB = 443.0  #: one lab worker process, idle (1063 - 620 MB)
SESSION_MB = 13.0  #: one live session (the top of the 11-13 MB measured)
HEADROOM = 0.9  #: share of the memory limit the plan fills
MIN_SESSIONS_PER_WORKER = 10  #: a worker is worth its memory only if this many sessions fit beside it


@dataclass(frozen=True)
class Capacity:
    cpus: int
    memory_limit_mb: float | None
    lab_workers: int
    max_sessions: int
    lowered: bool  #: the memory limit lowered the workers or the sessions asked for

    def line(self) -> str:
        mem = f"{self.memory_limit_mb:.0f} MB memory limit" if self.memory_limit_mb else "no memory limit"
        return (f"capacity: {self.cpus} CPU(s), {mem} -> {self.lab_workers} lab worker(s), {self.max_sessions}"
                f" live sessions" + (" (lowered to fit the memory: app/capacity.py)" if self.lowered else ""))


def plan(cpus: int, workers: int, max_sessions: int, memory_limit_bytes: int | None) -> Capacity:
    """The workers and sessions that fit: ``workers`` (from the CPUs or MAGLEV_LAB_WORKERS) and ``max_sessions``
    (MAGLEV_MAX_SESSIONS) lowered, never raised, to what ``memory_limit_bytes`` holds by the rule above."""
    if memory_limit_bytes is None:
        return Capacity(cpus, None, workers, max_sessions, False)
    usable = memory_limit_bytes / 2**20 * HEADROOM
    w = workers
    while w > 1 and usable - BASE_MB - WORKER_MB * w < SESSION_MB * MIN_SESSIONS_PER_WORKER * w:
        w -= 1  # a worker fewer: its memory goes to sessions
    fits = int((usable - BASE_MB - WORKER_MB * max(w, 1)) // SESSION_MB)
    s = max(1, min(max_sessions, fits))
    return Capacity(cpus, memory_limit_bytes / 2**20, w, s, w < workers or s < max_sessions)


def sized(settings):
    """``settings`` with the lab workers and ``max_sessions`` this machine holds, and the capacity found (logged
    once by the caller); the settings themselves when nothing is lowered."""
    from app.cpus import available_cpus, cgroup_memory_limit

    cap = plan(available_cpus(), settings.worker_count(), settings.max_sessions, cgroup_memory_limit())
    if cap.lowered:
        settings = settings.model_copy(update={"lab_workers": cap.lab_workers, "max_sessions": cap.max_sessions})
    return settings, cap
