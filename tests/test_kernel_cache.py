"""Compiled kernels are cached per version of the package's sources (maglev/_kernel_cache.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from maglev._kernel_cache import sources_digest

ROOT = Path(__file__).resolve().parents[1]


def test_an_edit_of_any_source_changes_the_cache_folder(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "engine").mkdir(parents=True)
    (pkg / "engine" / "common.py").write_text("def travel_limits(): return 1\n")
    (pkg / "kernel.py").write_text("from engine.common import travel_limits\n")
    before = sources_digest(pkg)
    assert sources_digest(pkg) == before  # the same tree, the same kernels
    # a helper the kernel inlines changes, the kernel's own file does not: numba alone would reuse it
    (pkg / "engine" / "common.py").write_text("def travel_limits(): return 2\n")
    assert sources_digest(pkg) != before


def _cache_dir_of_a_fresh_process(env_extra: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(env_extra)
    code = "import maglev, numba.core.config as c, os; print(os.environ['NUMBA_CACHE_DIR']); print(c.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120, check=True).stdout.split()
    assert out[0] == out[1]  # numba itself uses it
    return out[0]


def test_the_package_points_numba_at_its_sources_folder(tmp_path):
    folder = _cache_dir_of_a_fresh_process({"XDG_CACHE_HOME": str(tmp_path)})
    assert folder == str(tmp_path / "maglev-lab" / f"numba-{sources_digest(ROOT / 'maglev')}")


def test_an_explicit_numba_cache_dir_is_kept(tmp_path):
    # the Docker image warms its kernels into one at build
    assert _cache_dir_of_a_fresh_process({"NUMBA_CACHE_DIR": str(tmp_path / "warm")}) == str(tmp_path / "warm")


def test_an_unwritable_cache_home_leaves_numba_its_own_places(tmp_path):
    locked = tmp_path / "locked"
    locked.write_text("a file, not a folder: nothing can be made under it")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(locked)
    code = "import os, maglev; maglev.simulate('pabst-pid', duration=0.01); print(os.environ.get('NUMBA_CACHE_DIR', '-'))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=300, check=True).stdout.split()
    assert out == ["-"]  # not set, and the kernels still run
