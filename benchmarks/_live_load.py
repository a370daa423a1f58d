"""Pieces shared by the live lab's load scripts (``bench_live.py``, ``soak_live.py``): the service as a
child process on a loopback port, synthetic sessions, the slider-latency probe, and CPU and memory of
the service's process tree read from ``/proc``. Loopback only: these are measuring tools, not clients.
"""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import websockets  # noqa: E402

from tests.live_probe import ProbeClient, camera_message  # noqa: E402
from app.live.viser_compat import SUBPROTOCOL  # noqa: E402

MAX_SESSIONS = 200  #: hard cap of synthetic sessions of any load script

# Session ids are signed (app/security.py): the load scripts make theirs with the same key as the service
# they start (the environment's MAGLEV_SECRET, which start_service hands down), cookie-less like a probe.
os.environ.setdefault("MAGLEV_SECRET", __import__("secrets").token_urlsafe(24))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# -- the service --------------------------------------------------------------------------------
def start_service(port: int, sessions: int, frame_rate: float | None = None, env: dict | None = None,
                  stderr=subprocess.DEVNULL) -> subprocess.Popen:
    """``python -m app.server`` on 127.0.0.1:``port`` with room for ``sessions`` (in its own process group)."""
    full = dict(os.environ, MAGLEV_MAX_SESSIONS=str(sessions + 5), MAGLEV_LOG_LEVEL="warning")
    if frame_rate:
        full["MAGLEV_FRAME_RATE"] = str(frame_rate)
    full.update(env or {})
    return subprocess.Popen([sys.executable, "-m", "app.server", "--host", "127.0.0.1", "--port", str(port)],
                            cwd=ROOT, env=full, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)


async def wait_healthy(base: str, tries: int = 600) -> None:
    async with httpx.AsyncClient() as http:
        for _ in range(tries):
            try:
                if (await http.get(base + "/healthz", timeout=1)).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            await asyncio.sleep(0.1)
    raise RuntimeError("service did not start")


def stop_service(server: subprocess.Popen) -> None:
    """Ctrl-C to the service's process group; killed if it has not ended within 15 s."""
    os.killpg(server.pid, signal.SIGINT)
    try:
        server.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


# -- CPU and memory of a process tree (/proc) ----------------------------------------------------
def proc_cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / tick  # utime + stime


def proc_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def process_tree(pid: int) -> list[int]:
    """``pid`` and all its descendants (the service's lab worker and design processes)."""
    parent: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    tree, frontier = [pid], [pid]
    while frontier:
        kids = [c for c, p in parent.items() if p in frontier]
        tree += kids
        frontier = kids
    return tree


def tree_cpu_seconds(pids: list[int]) -> float:
    total = 0.0
    for p in pids:
        try:
            total += proc_cpu_seconds(p)
        except OSError:
            pass
    return total


def cpu_by_role(pids: list[int], root: int) -> dict[str, float]:
    """CPU seconds of the public process, the lab workers (its children) and the design processes."""
    parent = {}
    for p in pids:
        try:
            parent[p] = int(Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            pass
    roles = {"public": 0.0, "workers": 0.0, "design": 0.0}
    for p in pids:
        try:
            cpu = proc_cpu_seconds(p)
        except OSError:
            continue
        role = "public" if p == root else "workers" if parent.get(p) == root else "design"
        roles[role] += cpu
    return roles


def tree_rss_mb(pids: list[int]) -> float:
    total = 0.0
    for p in pids:
        try:
            total += proc_rss_mb(p)
        except OSError:
            pass
    return total


async def settle(pid: int, idle: float = 0.15, timeout: float = 180.0) -> None:
    """Wait until the service's processes use less than ``idle`` cores over a second."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        tree = process_tree(pid)
        c0 = tree_cpu_seconds(tree)
        await asyncio.sleep(1.0)
        if tree_cpu_seconds(tree) - c0 < idle:
            return


# -- synthetic sessions --------------------------------------------------------------------------
class CountingClient:
    """A light session: keeps the websocket drained and counts frames (no decoding).

    ``keep_times`` keeps each frame's arrival time in ``times`` (a short benchmark's rates); without it
    only the running counts ``frames`` and ``bytes`` grow (a long soak). With ``reconnect`` a connection
    that ends early (a close or an error) is opened again on the same URL, so the same session, as
    viser's browser client does: ``drops`` counts the early ends, ``reconnects`` the new connections.
    """

    def __init__(self, url: str, keep_times: bool = True, reconnect: bool = False):
        self.url = url
        self.keep_times = keep_times
        self.reconnect = reconnect
        self.times: list[float] = []
        self.frames = 0
        self.bytes = 0
        self.error: str | None = None  # the first error (connection refused, closed early, ...)
        self.drops = 0
        self.reconnects = 0

    async def run(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            try:
                async with websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None,
                                              compression=None, open_timeout=60, ping_interval=None) as ws:
                    await ws.send(camera_message())
                    while (left := end - time.monotonic()) > 0:
                        try:
                            raw = await asyncio.wait_for(ws.recv(), timeout=left)
                        except asyncio.TimeoutError:
                            break
                        if self.keep_times:
                            self.times.append(time.monotonic())
                        self.frames += 1
                        self.bytes += len(raw)
                return
            except Exception as exc:  # reported, not raised: one failed session must not hide the rest
                self.error = self.error or f"{type(exc).__name__}: {exc}"
                self.drops += 1
            if not self.reconnect or end - time.monotonic() < 2.0:
                return
            await asyncio.sleep(1.0)
            self.reconnects += 1


async def latency_probe(p: ProbeClient, start_at: float, stop_at: float, out: list[float]) -> None:
    """Move ``p``'s reference slider back and forth from ``start_at`` to ``stop_at``; append to ``out``
    each move's delay until the reference marker moves in the frames ``p`` receives (inf: unseen in 2 s)."""
    while time.monotonic() < start_at or "reference.mean" not in p.controls or p.marker_z is None:
        if time.monotonic() > stop_at - 2.0:
            return
        await asyncio.sleep(0.05)
    await p.set_control("reference.amplitude", 0.0)
    await p.set_control("reference.kind", "constant")
    await asyncio.sleep(0.6)
    target = 25.0
    while time.monotonic() < stop_at - 1.0:
        z0 = p.marker_z
        t0 = await p.set_control("reference.mean", target)
        end = t0 + 2.0
        seen = None
        while time.monotonic() < end:
            hit = next((t for t, z in reversed(p.marker_times) if t >= t0 and abs(z - z0) > 3e-4), None)
            if hit is not None:
                seen = hit
                break
            await asyncio.sleep(0.002)
        out.append((seen - t0) if seen is not None else float("inf"))
        target = 15.0 if target == 25.0 else 25.0
        await asyncio.sleep(0.5)
