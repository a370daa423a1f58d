"""Load benchmark of the live lab: N synthetic browser sessions on loopback, bounded in count and time.

    .venv/bin/python benchmarks/bench_live.py --sessions 60 --seconds 20

It starts the service (``python -m app.server``) in a child process on a free 127.0.0.1 port, opens
N websocket sessions through the relay (each its own lab, as N students), lets them run, and prints:

- frames/s received per session (all sessions count frames; a few also decode them and count the
  sphere's moves, to check a frame is a real update),
- slider latency: a few sessions move the reference slider and time the reference marker's first
  move in the frames they receive (send -> visible effect, through relay, simulation and viser),
- CPU of the service process (cores, and per session) and its memory.

The synthetic clients run in this process and use CPU of the same machine: on a 2-core machine
they take part of what the service could use (their own CPU is printed too). Everything stops by
itself after ``--seconds``; the child process is always ended.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import resource
import statistics
import sys
import time

import httpx

from _live_load import (MAX_SESSIONS, CountingClient, cpu_by_role, free_port, latency_probe, process_tree,
                        settle, start_service, stop_service, tree_cpu_seconds, tree_rss_mb, wait_healthy)
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient, percentile

MAX_SECONDS = 300


async def run(args) -> dict:
    port = free_port()
    server = start_service(port, args.sessions, args.frame_rate)
    base = f"http://127.0.0.1:{port}"
    try:
        await wait_healthy(base)
        # the service computes its worksheets' answers at start (seconds of CPU): measure after that
        await settle(server.pid)
        n_probe = min(args.probes, args.sessions)
        url = lambda: f"ws://127.0.0.1:{port}/lab/{args.preset}/{new_session_id()}"  # noqa: E731
        probes = [ProbeClient(url()) for _ in range(n_probe)]
        counters = [CountingClient(url()) for _ in range(args.sessions - n_probe)]
        total = args.ramp + args.seconds
        t_start = time.monotonic()
        tasks = []
        # open the sessions over --ramp seconds (students do not all click at once)
        everyone = [(c, c.run) for c in counters] + [(p, p.run) for p in probes]
        for k, (_c, fn) in enumerate(everyone):
            tasks.append(asyncio.create_task(fn(total - args.ramp * k / max(1, len(everyone)))))
            await asyncio.sleep(args.ramp / max(1, len(everyone)))
        t_measure = time.monotonic() + 1.0  # one settling second after the last session opened
        lat: list[float] = []
        for p in probes:
            tasks.append(asyncio.create_task(latency_probe(p, t_measure, t_start + total, lat)))
        await asyncio.sleep(max(0.0, t_measure - time.monotonic()))
        tree = process_tree(server.pid)
        cpu0, w0 = tree_cpu_seconds(tree), time.monotonic()
        roles0 = cpu_by_role(tree, server.pid)
        async with httpx.AsyncClient() as http:
            parts0 = (await http.get(base + "/healthz", timeout=5)).json().get("cpu_seconds", {})
        me0 = resource.getrusage(resource.RUSAGE_SELF)
        await asyncio.sleep(max(0.5, t_start + total - 0.5 - time.monotonic()))
        cpu1, w1 = tree_cpu_seconds(tree), time.monotonic()
        roles1 = cpu_by_role(tree, server.pid)
        async with httpx.AsyncClient() as http:
            parts1 = (await http.get(base + "/healthz", timeout=5)).json().get("cpu_seconds", {})
        me1 = resource.getrusage(resource.RUSAGE_SELF)
        rss = tree_rss_mb(tree)
        n_procs = len(tree)
        async with httpx.AsyncClient() as http:
            health = (await http.get(base + "/healthz", timeout=5)).json()
        await asyncio.gather(*tasks, return_exceptions=True)
    finally:
        stop_service(server)

    def rate(ts: list[float]) -> float:
        ts = [t for t in ts if w0 <= t <= w1]
        return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 1 else 0.0

    fps = [rate(c.times) for c in counters] + [rate(p.sphere_updates) for p in probes]
    errors = [c.error for c in counters if c.error]
    silent = sum(1 for c in counters if len([t for t in c.times if w0 <= t <= w1]) < 2)
    if silent:
        errors.append(f"{silent} session(s) received no frames in the measured window "
                      f"(frames before it: {[len(c.times) for c in counters if len([t for t in c.times if w0 <= t <= w1]) < 2][:5]})")
    kb = sum(c.bytes for c in counters) / max(1, len(counters)) / (total) / 1024
    me_cpu = (me1.ru_utime + me1.ru_stime) - (me0.ru_utime + me0.ru_stime)
    gc_pauses = [p for p in health.get("gc_pauses", []) if w0 <= p["t"] <= w1]
    return {"gc_pauses": gc_pauses, "fps": fps, "lat": lat, "cpu_cores": (cpu1 - cpu0) / (w1 - w0), "client_cores": me_cpu / (w1 - w0),
            "rss_mb": rss, "roles": {k: (roles1[k] - roles0[k]) / (w1 - w0) for k in roles0},
            "parts": {k: (parts1[k] - parts0.get(k, 0.0)) / (w1 - w0) for k in parts1}, "procs": n_procs, "errors": errors, "kb_s": kb, "health": health, "window": w1 - w0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sessions", type=int, default=60, help=f"live sessions (1..{MAX_SESSIONS})")
    ap.add_argument("--seconds", type=float, default=20.0, help=f"measured seconds (1..{MAX_SECONDS})")
    ap.add_argument("--ramp", type=float, default=5.0, help="seconds over which the sessions open")
    ap.add_argument("--probes", type=int, default=4, help="sessions that decode frames and move a slider")
    ap.add_argument("--preset", default="pabst-pid")
    ap.add_argument("--frame-rate", type=float, default=None, help="MAGLEV_FRAME_RATE of the service (default: its own)")
    args = ap.parse_args()
    args.sessions = max(1, min(args.sessions, MAX_SESSIONS))
    args.seconds = max(1.0, min(args.seconds, MAX_SECONDS))
    args.ramp = max(0.0, min(args.ramp, 60.0))
    r = asyncio.run(run(args))
    fps = sorted(r["fps"])
    lat = [x for x in r["lat"] if x != float("inf")]
    missed = len(r["lat"]) - len(lat)
    print(f"live lab load benchmark: {args.sessions} sessions of {args.preset}, {r['window']:.1f} s measured, "
          f"{os.cpu_count()} cores, service frame rate {r['health'].get('frame_rate', 0):g}/s")
    print(f"frames/s per session: min {fps[0]:.1f}  p10 {percentile(fps, 10):.1f}  median {statistics.median(fps):.1f}"
          f"  max {fps[-1]:.1f}   sessions >= 30 fps: {sum(f >= 30 for f in fps)}/{len(fps)}")
    if lat:
        print(f"slider latency (send -> reference marker moves): median {statistics.median(lat) * 1e3:.0f} ms"
              f"  p95 {percentile(lat, 95) * 1e3:.0f} ms  max {max(lat) * 1e3:.0f} ms  ({len(lat)} moves"
              f"{f', {missed} not seen within 2 s' if missed else ''})")
    else:
        print(f"slider latency: no move measured ({missed} not seen)")
    print(f"service CPU ({r['procs']} processes): {r['cpu_cores']:.2f} cores = "
          f"{r['cpu_cores'] / args.sessions * 100:.1f} % of a core per session;"
          f" memory {r['rss_mb']:.0f} MB; {r['kb_s']:.0f} KB/s per session")
    print("  by role: " + ", ".join(f"{k} {v:.2f}" for k, v in r["roles"].items())
          + f" cores; per session-frame {r['cpu_cores'] / max(1e-9, sum(fps)) * 1e3:.2f} ms of CPU")
    pt = r["parts"]
    if pt:
        rest = pt.get("process", 0.0) - pt.get("step", 0.0) - pt.get("push", 0.0)
        print(f"  lab processes: stepping {pt.get('step', 0):.2f}, building frames {pt.get('push', 0):.2f},"
              f" viser serializing/sending and the rest {rest:.2f} cores")
    print(f"benchmark clients' own CPU (same machine): {r['client_cores']:.2f} cores")
    h = r["health"]
    if "frame_loop_ms_p95" in h:
        print(f"service frame loop: p50 {h.get('frame_loop_ms_p50', float('nan')):.1f} ms, p95 {h['frame_loop_ms_p95']:.1f} ms"
              f" per pass (budget {1000 / h.get('frame_rate', 1):.0f} ms)")
    gp = r["gc_pauses"]
    worst = max(gp, key=lambda p: p["ms"]) if gp else None
    print(f"collector pauses >= 5 ms in the window (all service processes): {len(gp)}"
          + (f", longest {worst['ms']:.0f} ms (generation {worst['generation']:.0f})" if worst else ""))
    if r["errors"]:
        print(f"session errors: {len(r['errors'])}: {r['errors'][:3]}")
    ok = fps[0] >= 30 and not r["errors"]
    print("target (every session >= 30 frames/s): " + ("met" if ok else "NOT met"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
