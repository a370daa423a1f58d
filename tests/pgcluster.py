"""A throw-away PostgreSQL cluster from the machine's PostgreSQL binaries, for the tests that need one.

``with pg_cluster() as pg:`` gives a running cluster on a free loopback port (``pg.url``), which a
test may ``stop()`` (``pg_ctl stop -m fast``) and ``start()`` again; it is removed at the end. The
test is skipped when there is no PostgreSQL (initdb/pg_ctl), no psycopg, or no way to run it as a
non-root user (as root it runs as ``postgres`` through ``runuser``).
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

import pytest

from tests.conftest import free_port


def _bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


class PgCluster:
    def __init__(self, run_as: list[str], initdb: str, pg_ctl: str):
        self.run_as, self.pg_ctl = run_as, pg_ctl
        self.dir = Path(tempfile.mkdtemp(prefix="maglev-pg-"))  # not under pytest's root-only tmp: postgres enters it
        if run_as:
            shutil.chown(self.dir, "postgres")
        self.data, self.port = self.dir / "data", free_port()
        self.url = f"postgresql://maglev@127.0.0.1:{self.port}/postgres"
        subprocess.run(run_as + [initdb, "-D", str(self.data), "-A", "trust", "-U", "maglev"], check=True,
                       capture_output=True, timeout=60)

    def start(self) -> None:
        opts = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1 -c fsync=on"
        subprocess.run(self.run_as + [self.pg_ctl, "-D", str(self.data), "-o", opts, "-l", str(self.dir / "log"),
                                      "-w", "start"], check=True, capture_output=True, timeout=60)

    def stop(self) -> None:
        """``pg_ctl stop -m fast``: clients are disconnected, the server is gone when this returns."""
        subprocess.run(self.run_as + [self.pg_ctl, "-D", str(self.data), "-m", "fast", "-w", "stop"],
                       check=True, capture_output=True, timeout=60)

    def remove(self) -> None:
        subprocess.run(self.run_as + [self.pg_ctl, "-D", str(self.data), "-m", "fast", "-w", "stop"],
                       capture_output=True, timeout=60)
        shutil.rmtree(self.dir, ignore_errors=True)


@contextmanager
def pg_cluster():
    pytest.importorskip("psycopg", reason="psycopg is not installed (pip install '.[postgres]')")
    initdb, pg_ctl = _bin("initdb"), _bin("pg_ctl")
    if not initdb or not pg_ctl:
        pytest.skip("no PostgreSQL binaries")
    run_as: list[str] = []
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root
        if shutil.which("runuser") is None:
            pytest.skip("root without runuser")
        try:
            import pwd

            pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("no postgres user to run the server as")
        run_as = ["runuser", "-u", "postgres", "--"]
    pg = None
    try:
        pg = PgCluster(run_as, initdb, pg_ctl)
        pg.start()
    except (subprocess.SubprocessError, OSError) as exc:
        if pg is not None:
            pg.remove()
        pytest.skip(f"could not start a PostgreSQL cluster: {exc}")
    try:
        yield pg
    finally:
        pg.remove()
