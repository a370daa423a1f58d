"""Live frames while the REST API is hammered (issue 12, row 6): the same sessions, quiet then hammered.

    .venv/bin/python benchmarks/bench_hammer.py --sessions 6 --clients 8 --seconds 10

It starts the service (``python -m app.server``) on a free 127.0.0.1 port, opens ``--sessions`` live
sessions and measures their frames/s for ``--seconds`` (the baseline); then ``--clients`` clients post
``/api/simulate`` (5 s at dt = 1 us, 100k rows of JSON) and ``/api/design`` back to back, each again at
once after a 429, and the same sessions are measured for ``--seconds`` more. Printed: frames/s of
both phases and their ratio, ``/healthz`` latency in each, the answers' status codes, and the CPU of
the service's processes by role. The row's target: >= 30 frames/s hammered, /healthz < 0.5 s.

The clients run in this process, on the same machine (as the attack did): their CPU is printed.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import resource
import statistics
import time

import httpx

from _live_load import (cpu_by_role, free_port, process_tree, settle, start_service, stop_service,
                        wait_healthy)
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient, percentile

HEAVY = {"preset": "pabst-pid", "duration": 5.0, "overrides": {"integration.dt": 1e-6, "output.sample_rate": 20000},
         "signals": ["x", "i", "v"]}  # 5e6 steps, 100k rows of JSON (the security test's run)


async def _phase(base: str, probes: list[ProbeClient], seconds: float, clients: int, tree: list[int], root: int):
    codes: list[int] = []
    health: list[float] = []
    stop = time.monotonic() + seconds

    async def hammer(k: int):
        async with httpx.AsyncClient(timeout=300) as c:
            while time.monotonic() < stop:
                if k % 4 == 3:
                    r = await c.post(f"{base}/api/design", json={"preset": "pabst-pid"})
                else:
                    r = await c.post(f"{base}/api/simulate", json=HEAVY)
                codes.append(r.status_code)
                if r.status_code == 429:
                    await asyncio.sleep(0.05)

    async def watch():
        async with httpx.AsyncClient(timeout=30) as c:
            while time.monotonic() < stop:
                t0 = time.monotonic()
                await c.get(f"{base}/healthz")
                health.append(time.monotonic() - t0)
                await asyncio.sleep(0.25)

    since = time.monotonic() + (2.0 if clients else 0.0)  # hammered: from when the queue is full
    roles0, me0 = cpu_by_role(tree, root), resource.getrusage(resource.RUSAGE_SELF)
    t0 = time.monotonic()
    await asyncio.gather(*[hammer(k) for k in range(clients)], watch())
    wall = time.monotonic() - t0
    roles1, me1 = cpu_by_role(tree, root), resource.getrusage(resource.RUSAGE_SELF)
    fps = [p.fps(since=since) for p in probes]
    return {"fps": fps, "health": health, "codes": codes,
            "roles": {k: (roles1[k] - roles0[k]) / wall for k in roles0},
            "client_cores": ((me1.ru_utime + me1.ru_stime) - (me0.ru_utime + me0.ru_stime)) / wall}


async def run(args) -> tuple[dict, dict]:
    port = free_port()
    server = start_service(port, args.sessions)
    base = f"http://127.0.0.1:{port}"
    try:
        await wait_healthy(base)
        await settle(server.pid)
        async with httpx.AsyncClient(timeout=300) as c:  # the compute processes start with the first run
            for _ in range(2):
                assert (await c.post(f"{base}/api/simulate", json=HEAVY)).status_code == 200
        probes = [ProbeClient(f"ws://127.0.0.1:{port}/lab/pabst-pid/{new_session_id()}") for _ in range(args.sessions)]
        tasks = [asyncio.create_task(p.run(3 * args.seconds + 120)) for p in probes]
        end = time.monotonic() + 60
        while time.monotonic() < end and not all(len(p.sphere_updates) > 20 for p in probes):
            await asyncio.sleep(0.2)
        tree = process_tree(server.pid)
        quiet = await _phase(base, probes, args.seconds, 0, tree, server.pid)
        tree = process_tree(server.pid)
        loud = await _phase(base, probes, args.seconds, args.clients, tree, server.pid)
        for p in probes:
            p.stop()
        await asyncio.gather(*tasks, return_exceptions=True)
    finally:
        stop_service(server)
    return quiet, loud


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=6, help="live sessions (1..20)")
    ap.add_argument("--clients", type=int, default=8, help="clients hammering the API (1..32)")
    ap.add_argument("--seconds", type=float, default=10.0, help="seconds of each phase (2..120)")
    args = ap.parse_args()
    args.sessions = max(1, min(args.sessions, 20))
    args.clients = max(1, min(args.clients, 32))
    args.seconds = max(2.0, min(args.seconds, 120.0))
    quiet, loud = asyncio.run(run(args))
    print(f"live frames with the REST API hammered: {args.sessions} sessions, {args.clients} clients, "
          f"{args.seconds:g} s a phase, {os.cpu_count()} cores")
    for name, r in (("quiet", quiet), ("hammered", loud)):
        fps, h = sorted(r["fps"]), sorted(r["health"])
        codes = {c: r["codes"].count(c) for c in sorted(set(r["codes"]))}
        print(f"{name:>9}: frames/s min {fps[0]:.1f} median {statistics.median(fps):.1f}; /healthz median "
              f"{statistics.median(h) * 1e3:.0f} ms max {h[-1] * 1e3:.0f} ms; answers {codes or '-'}")
        print(f"{'':>11}cores by role: " + ", ".join(f"{k} {v:.2f}" for k, v in r["roles"].items())
              + f"; the clients {r['client_cores']:.2f}")
    ratio = statistics.median(loud["fps"]) / max(1e-9, statistics.median(quiet["fps"]))
    print(f"hammered / quiet median frames/s: {ratio:.2f}; target >= 30 frames/s hammered: "
          f"{'met' if min(loud['fps']) >= 30 else 'NOT met'} (min {min(loud['fps']):.1f}),"
          f" /healthz < 0.5 s: {'met' if max(loud['health']) < 0.5 else 'NOT met'}"
          f" (p95 {percentile(loud['health'], 95) * 1e3:.0f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
