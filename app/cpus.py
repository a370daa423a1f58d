"""How many CPUs this process may use: its affinity mask, capped by a cgroup CPU quota.

``os.cpu_count()`` counts the host's CPUs. In a container started with ``--cpuset-cpus 0`` it said 2 on
a 2-core host (the lab then started 2 worker processes for 1 CPU), and a ``--cpus 1.5`` quota (cgroup
``cpu.max`` on v2, ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us`` on v1) is invisible to it. The usable
count is the smaller of the affinity mask (``os.sched_getaffinity``) and the quota rounded up (a 1.5-CPU
quota runs two processes at 75 % each, not one at 100 % and one starved).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

CGROUP_ROOT = Path("/sys/fs/cgroup")


def parse_cpu_max(text: str) -> float | None:
    """cgroup v2 ``cpu.max`` ("QUOTA PERIOD" or "max PERIOD") -> CPUs, or None when unlimited."""
    parts = text.split()
    if not parts or parts[0] == "max":
        return None
    try:
        quota = int(parts[0])
        period = int(parts[1]) if len(parts) > 1 else 100_000
    except ValueError:
        return None
    return quota / period if quota > 0 and period > 0 else None


def parse_cfs(quota_text: str, period_text: str) -> float | None:
    """cgroup v1 ``cpu.cfs_quota_us`` (-1: unlimited) and ``cpu.cfs_period_us`` -> CPUs, or None."""
    try:
        quota, period = int(quota_text.strip()), int(period_text.strip())
    except ValueError:
        return None
    return quota / period if quota > 0 and period > 0 else None


def _own_cgroups(proc_self_cgroup: str) -> dict[str, str]:
    """``/proc/self/cgroup`` lines ("ID:CONTROLLERS:PATH") -> {controller: path}; v2's unified line is ""."""
    out = {}
    for line in proc_self_cgroup.splitlines():
        fields = line.split(":", 2)
        if len(fields) != 3:
            continue
        _, controllers, path = fields
        for c in controllers.split(",") if controllers else [""]:
            out[c] = path
    return out


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except OSError:
        return None


def _up_to(base: Path, rel: str):
    """``base`` and ``base/rel`` with every folder between them: where a limit binding cgroup ``rel`` may sit
    (inside a container the cgroup is usually mounted as its own root; on a host it sits at ``rel``)."""
    for d in {base, base / rel.lstrip("/")}:
        while True:
            yield d
            if d == base or base not in d.parents:
                break
            d = d.parent


def _tightest(root: Path, proc_self_cgroup: str | None, v2, v1_bases: tuple[str, ...], controller: str, v1):
    """The smallest limit ``v2(folder)`` finds on the unified (v2) path and ``v1(folder)`` on the first of
    ``v1_bases`` that exists (the v1 ``controller``'s own hierarchy), or None."""
    if proc_self_cgroup is None:
        proc_self_cgroup = _read(Path("/proc/self/cgroup")) or ""
    groups = _own_cgroups(proc_self_cgroup)
    limits = [lim for d in _up_to(root, groups.get("", "/")) if (lim := v2(d)) is not None]
    for name in v1_bases:
        base = root / name
        if base.is_dir():
            limits += [lim for d in _up_to(base, groups.get(controller, "/")) if (lim := v1(d)) is not None]
            break
    return min(limits) if limits else None


def cgroup_cpu_limit(root: Path = CGROUP_ROOT, proc_self_cgroup: str | None = None) -> float | None:
    """The CPU quota of this process's cgroup (the tightest on its path up to the root), or None: v2's
    ``cpu.max``, v1's ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us`` (in cpu, cpu,cpuacct or cpuacct,cpu)."""
    def v2(d):
        text = _read(d / "cpu.max")
        return parse_cpu_max(text) if text is not None else None

    def v1(d):
        q, p = _read(d / "cpu.cfs_quota_us"), _read(d / "cpu.cfs_period_us")
        return parse_cfs(q, p) if q is not None and p is not None else None

    return _tightest(root, proc_self_cgroup, v2, ("cpu", "cpu,cpuacct", "cpuacct,cpu"), "cpu", v1)


def available_cpus() -> int:
    """CPUs this process may use: affinity mask, capped by the cgroup quota (rounded up); at least 1."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        n = os.cpu_count() or 1
    limit = cgroup_cpu_limit()
    if limit is not None:
        n = min(n, math.ceil(limit - 1e-9))
    return max(1, n)


def parse_memory_limit(text: str | None) -> int | None:
    """cgroup v2 ``memory.max`` ("max" or bytes) or v1 ``memory.limit_in_bytes`` -> bytes, or None when
    unlimited (v1 writes "unlimited" as a number near 2**63)."""
    if text is None or text.strip() in ("", "max"):
        return None
    try:
        n = int(text.strip())
    except ValueError:
        return None
    return n if 0 < n < 2**60 else None


def cgroup_memory_limit(root: Path = CGROUP_ROOT, proc_self_cgroup: str | None = None) -> int | None:
    """The memory limit of this process's cgroup in bytes (the tightest on its path up to the root), or None:
    v2's ``memory.max``, v1's ``memory.limit_in_bytes``.

    ``--memory=1g`` is invisible to the process otherwise: with 2 lab workers and ``max_sessions`` 60 a 1 GB
    container idled at 1,06 GB and was killed by 10 students at once."""
    return _tightest(root, proc_self_cgroup, lambda d: parse_memory_limit(_read(d / "memory.max")), ("memory",),
                     "memory", lambda d: parse_memory_limit(_read(d / "memory.limit_in_bytes")))
