"""The lab's worker count follows the CPUs the process may use (app/cpus.py), not the host's count."""

from __future__ import annotations

import os

import pytest

from app import cpus
from app.settings import Settings


def test_cgroup_v2_cpu_max():
    assert cpus.parse_cpu_max("max 100000\n") is None
    assert cpus.parse_cpu_max("150000 100000\n") == 1.5
    assert cpus.parse_cpu_max("50000 100000") == 0.5
    assert cpus.parse_cpu_max("200000") == 2.0  # period omitted: the kernel's default 100 ms
    assert cpus.parse_cpu_max("") is None
    assert cpus.parse_cpu_max("garbage here") is None


def test_cgroup_v1_cfs_quota():
    assert cpus.parse_cfs("-1\n", "100000\n") is None
    assert cpus.parse_cfs("100000\n", "100000\n") == 1.0
    assert cpus.parse_cfs("250000", "100000") == 2.5
    assert cpus.parse_cfs("", "100000") is None


def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_v2_quota_inside_a_container(tmp_path):
    # a private cgroup namespace (docker/podman on cgroup v2): the container's group is the mount's root
    _write(tmp_path / "cpu.max", "150000 100000\n")
    assert cpus.cgroup_cpu_limit(tmp_path, "0::/\n") == 1.5


def test_v2_quota_of_a_parent_group_counts(tmp_path):
    # the process sits below the limited group (a host's systemd slice): the tightest level wins
    _write(tmp_path / "cpu.max", "max 100000\n")
    _write(tmp_path / "lab.slice" / "cpu.max", "100000 100000\n")
    _write(tmp_path / "lab.slice" / "svc.scope" / "cpu.max", "max 100000\n")
    assert cpus.cgroup_cpu_limit(tmp_path, "0::/lab.slice/svc.scope\n") == 1.0


def test_v1_quota(tmp_path):
    # cgroup v1 (this development machine runs hybrid v1/v2): the cpu controller's own hierarchy
    _write(tmp_path / "cpu,cpuacct" / "docker" / "abc" / "cpu.cfs_quota_us", "50000\n")
    _write(tmp_path / "cpu,cpuacct" / "docker" / "abc" / "cpu.cfs_period_us", "100000\n")
    _write(tmp_path / "cpu,cpuacct" / "cpu.cfs_quota_us", "-1\n")
    _write(tmp_path / "cpu,cpuacct" / "cpu.cfs_period_us", "100000\n")
    text = "12:memory:/docker/abc\n4:cpu,cpuacct:/docker/abc\n0::/\n"
    assert cpus.cgroup_cpu_limit(tmp_path, text) == 0.5


def test_v1_container_sees_its_group_at_the_mount_root(tmp_path):
    # docker on v1 without a cgroup namespace: /proc/self/cgroup names /docker/<id>, but the mount shows
    # that group itself at /sys/fs/cgroup/cpu
    _write(tmp_path / "cpu" / "cpu.cfs_quota_us", "200000\n")
    _write(tmp_path / "cpu" / "cpu.cfs_period_us", "100000\n")
    assert cpus.cgroup_cpu_limit(tmp_path, "3:cpu:/docker/0123\n") == 2.0


def test_no_limit_anywhere(tmp_path):
    assert cpus.cgroup_cpu_limit(tmp_path, "0::/\n") is None


def test_available_cpus_is_affinity_capped_by_quota(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3})
    monkeypatch.setattr(cpus, "cgroup_cpu_limit", lambda: None)
    assert cpus.available_cpus() == 4
    monkeypatch.setattr(cpus, "cgroup_cpu_limit", lambda: 1.5)
    assert cpus.available_cpus() == 2  # 1.5 CPUs run two processes at 75 %
    monkeypatch.setattr(cpus, "cgroup_cpu_limit", lambda: 0.25)
    assert cpus.available_cpus() == 1
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {3})  # --cpuset-cpus 3
    monkeypatch.setattr(cpus, "cgroup_cpu_limit", lambda: None)
    assert cpus.available_cpus() == 1


@pytest.mark.parametrize("n, workers", [(1, 0), (2, 2), (3, 3)])
def test_worker_count_from_usable_cpus(monkeypatch, n, workers):
    monkeypatch.setattr(cpus, "available_cpus", lambda: n)
    assert Settings(lab_workers=-1).worker_count() == workers
    assert Settings(lab_workers=1).worker_count() == 1  # an explicit count is kept


def test_this_process(monkeypatch):
    assert 1 <= cpus.available_cpus() <= len(os.sched_getaffinity(0))
