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


def cgroup_cpu_limit(root: Path = CGROUP_ROOT, proc_self_cgroup: str | None = None) -> float | None:
    """The CPU quota of this process's cgroup (the tightest on its path up to the root), or None.

    Inside a container the cgroup is usually mounted as its own root (``/sys/fs/cgroup/cpu.max``); on a
    host it sits at the path ``/proc/self/cgroup`` names. Both are looked at, every level up to the root.
    """
    if proc_self_cgroup is None:
        proc_self_cgroup = _read(Path("/proc/self/cgroup")) or ""
    groups = _own_cgroups(proc_self_cgroup)
    limits = []
    # v2 (unified): cpu.max in the process's folder and each parent
    v2_paths = {"/"} | ({groups[""]} if "" in groups else set())
    for rel in v2_paths:
        d = root / rel.lstrip("/")
        while True:
            text = _read(d / "cpu.max")
            if text is not None and (lim := parse_cpu_max(text)) is not None:
                limits.append(lim)
            if d == root or root not in d.parents:
                break
            d = d.parent
    # v1: the cpu controller's own hierarchy (cpu,cpuacct or cpu)
    for base in (root / "cpu", root / "cpu,cpuacct", root / "cpuacct,cpu"):
        if not base.is_dir():
            continue
        rel = groups.get("cpu", "/")
        for d in {base, base / rel.lstrip("/")}:
            while True:
                q, p = _read(d / "cpu.cfs_quota_us"), _read(d / "cpu.cfs_period_us")
                if q is not None and p is not None and (lim := parse_cfs(q, p)) is not None:
                    limits.append(lim)
                if d == base or base not in d.parents:
                    break
                d = d.parent
        break
    return min(limits) if limits else None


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
    """The memory limit of this process's cgroup in bytes (the tightest on its path up to the root), or None.

    ``--memory=1g`` is invisible to the process otherwise: with 2 lab workers and ``max_sessions`` 60 a 1 GB
    container idled at 1,06 GB and was killed by 10 students at once (issue 28, row 4)."""
    if proc_self_cgroup is None:
        proc_self_cgroup = _read(Path("/proc/self/cgroup")) or ""
    groups = _own_cgroups(proc_self_cgroup)
    limits = []
    for rel in {"/"} | ({groups[""]} if "" in groups else set()):  # v2
        d = root / rel.lstrip("/")
        while True:
            if (lim := parse_memory_limit(_read(d / "memory.max"))) is not None:
                limits.append(lim)
            if d == root or root not in d.parents:
                break
            d = d.parent
    base = root / "memory"  # v1
    if base.is_dir():
        rel = groups.get("memory", "/")
        for d in {base, base / rel.lstrip("/")}:
            while True:
                if (lim := parse_memory_limit(_read(d / "memory.limit_in_bytes"))) is not None:
                    limits.append(lim)
                if d == base or base not in d.parents:
                    break
                d = d.parent
    return min(limits) if limits else None
