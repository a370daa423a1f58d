"""Soak run of the live lab: N synthetic sessions for M minutes on loopback, one line of figures per interval.

    .venv/bin/python benchmarks/soak_live.py                                  # 60 sessions, 30 min, a line a minute
    .venv/bin/python benchmarks/soak_live.py --sessions 10 --minutes 2 --interval 20

It starts the service as bench_live.py does (``python -m app.server`` in a child process on a free
127.0.0.1 port; its idle pause off, since these sessions never touch a control), opens the sessions
over ``--ramp`` seconds (each its own lab, as N students) and keeps them open for the whole run. A
session whose connection ends early connects again to the same session, as viser's browser client
does, and is counted. A few sessions (``--probes``) decode their frames and keep moving the reference
slider to time its effect. Every ``--interval`` seconds one line:

- elapsed time since the sessions started opening,
- frames/s per session over that interval: the lowest and the median over the sessions,
- slider latency (send -> the reference marker moves in the frames received): median and p95,
- the service's memory (RSS of its whole process tree) and CPU (cores, over the interval), the
  clients' own CPU (they run in this process, on the same machine), live sessions in /healthz,
  and any dropped connections and reconnects in the interval.

The first interval is the warm-up (sessions opening, first designs) and is left out of the summary:
memory growth from the first interval after it to the last ("flat" within 5 %), the fraction of
intervals whose median session got >= 30 frames/s (the target), errors, disconnected sessions,
reconnects, and error lines in the service's output.

``--rounds R`` is the day of classes instead: R rounds, each opening ``--sessions`` sessions (each moves a
slider once: a used session), keeping them ``--round-seconds`` and closing them; the service keeps a
closed session 5 s (``MAGLEV_SESSION_TTL=5``, so that a round's sessions are gone before the next). After
each round, once /healthz counts no live session, one line: the RSS of each of the service's processes
(public, each child: lab workers and compute, each grandchild: design) and the frames/s of the round's
sessions (lowest, median). The figure is the growth of each process from round 2 to the last::

    .venv/bin/python benchmarks/soak_live.py --rounds 10 --sessions 60 --round-seconds 20

Bounded: at most 200 sessions and 120 minutes, stopped by itself; only counters and one row of
aggregates per interval are kept (never a record per frame), so a long run does not grow this
process; the service is always ended, also on Ctrl-C.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import resource
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import httpx

from _live_load import (MAX_SESSIONS, CountingClient, free_port, latency_probe, proc_cpu_seconds, process_tree,
                        settle, start_service, stop_service, tree_rss_mb, wait_healthy)
from app.live.manager import new_session_id
from tests.live_probe import ProbeClient, percentile

MAX_MINUTES = 120
FLAT = 0.05  # memory growth within 5 %: flat
TARGET_FPS = 30.0


@dataclass
class Row:
    """The aggregates of one interval (all that is kept of it)."""
    elapsed: float
    fps_min: float
    fps_median: float
    lat_median: float
    lat_p95: float
    moves: int
    unseen: int
    rss_mb: float
    cores: float
    client_cores: float
    live: int
    drops: int
    reconnects: int


class ErrorLines:
    """Reads the service's stderr as it comes (a thread) and counts its error lines; keeps three."""

    MARKS = ("Traceback", "ERROR", "Error:", "Exception")

    def __init__(self, stream):
        self.count = 0
        self.samples: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode(errors="replace").rstrip()
            if any(m in line for m in self.MARKS):
                self.count += 1
                if len(self.samples) < 3:
                    self.samples.append(line[:200])

    def join(self, timeout: float = 5.0) -> None:
        self._thread.join(timeout)


class ProbeCounter:
    """Counts a probe's sphere moves and keeps its time lists short (trimmed every interval)."""

    def __init__(self, p: ProbeClient):
        self.p = p
        self.dropped = 0  # sphere moves trimmed away so far

    @property
    def frames(self) -> int:
        return self.dropped + len(self.p.sphere_updates)

    def trim(self) -> None:
        keep = 64
        extra = len(self.p.sphere_updates) - keep
        if extra > 0:
            del self.p.sphere_updates[:extra]
            self.dropped += extra
        del self.p.marker_times[:-256]  # the latency probe looks at the newest few only


def cpu_of(pids: list[int]) -> dict[int, float]:
    out = {}
    for p in pids:
        try:
            out[p] = proc_cpu_seconds(p)
        except OSError:
            pass
    return out


def clock(seconds: float) -> str:
    m, s = divmod(int(round(seconds)), 60)
    return f"{m:3d}:{s:02d}"


def line(r: Row, warm: bool) -> str:
    lat = (f"latency median {r.lat_median * 1e3:4.0f} ms  p95 {r.lat_p95 * 1e3:4.0f} ms ({r.moves} moves"
           f"{f', {r.unseen} unseen' if r.unseen else ''})" if r.moves else "latency -")
    extra = "".join(f"  {k} {v}" for k, v in (("drops", r.drops), ("reconnects", r.reconnects)) if v)
    return (f"[{clock(r.elapsed)}]  frames/s min {r.fps_min:5.1f}  median {r.fps_median:5.1f}   {lat}   "
            f"service {r.rss_mb:5.0f} MB {r.cores:4.2f} cores   clients {r.client_cores:4.2f} cores   "
            f"live {r.live}{extra}{'   (warm-up)' if warm else ''}")


async def probe_session(p: ProbeClient, seconds: float, errors: list[str], gone: list[int]) -> None:
    end = time.monotonic() + seconds
    try:
        await p.run(seconds)
    except Exception as exc:  # reported, not raised
        if len(errors) < 3:
            errors.append(f"{type(exc).__name__}: {exc}")
        gone[0] += 1
        return
    if time.monotonic() < end - 2.0:  # its connection ended early (no reconnect for a probe)
        gone[0] += 1
        if len(errors) < 3:
            errors.append(f"probe closed early (code {p.close_code})")


async def run(args, rows: list[Row], totals: dict) -> None:
    port = free_port()
    server = start_service(port, args.sessions, env={"MAGLEV_IDLE_PAUSE": "0"}, stderr=subprocess.PIPE)
    stderr = ErrorLines(server.stderr)
    totals["stderr"] = stderr
    base = f"http://127.0.0.1:{port}"
    tasks: list[asyncio.Task] = []
    try:
        await wait_healthy(base)
        await settle(server.pid)  # the worksheets' answers are computed at start: begin after that
        total = args.minutes * 60.0
        n_probe = min(args.probes, args.sessions)
        url = lambda: f"ws://127.0.0.1:{port}/lab/{args.preset}/{new_session_id()}"  # noqa: E731
        counters = [CountingClient(url(), keep_times=False, reconnect=True) for _ in range(args.sessions - n_probe)]
        probes = [ProbeClient(url()) for _ in range(n_probe)]
        pcs = [ProbeCounter(p) for p in probes]
        probe_errors: list[str] = []
        probes_gone = [0]
        t_start = time.monotonic()
        totals["load_start"] = os.getloadavg()[0]  # other work on the machine takes its cores too
        stop_at = t_start + total + 2.0  # every session outlives the last interval
        everyone = [c.run for c in counters] + [(lambda s, p=p: probe_session(p, s, probe_errors, probes_gone))
                                                for p in probes]
        for k, fn in enumerate(everyone):
            tasks.append(asyncio.create_task(fn(stop_at - time.monotonic())))
            await asyncio.sleep(args.ramp / max(1, len(everyone)))
        lat: list[float] = []
        for p in probes:
            tasks.append(asyncio.create_task(latency_probe(p, time.monotonic() + 1.0, stop_at - 2.0, lat)))

        def frames() -> list[int]:
            return [c.frames for c in counters] + [pc.frames for pc in pcs]

        n_intervals = int(total // args.interval)
        tree = process_tree(server.pid)
        cpu0, f0, me0, w0 = cpu_of(tree), frames(), resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        drops0 = reconn0 = 0
        async with httpx.AsyncClient() as http:
            for k in range(1, n_intervals + 1):
                await asyncio.sleep(max(0.0, t_start + k * args.interval - time.monotonic()))
                w1, f1 = time.monotonic(), frames()
                cpu1, me1 = cpu_of(tree), resource.getrusage(resource.RUSAGE_SELF)
                dt = w1 - w0
                fps = sorted((b - a) / dt for a, b in zip(f0, f1))
                done = list(lat)
                lat.clear()
                seen = [x for x in done if x != float("inf")]
                try:
                    live = (await http.get(base + "/healthz", timeout=10)).json()["live_sessions"]
                except (httpx.HTTPError, ValueError, KeyError):
                    live = -1
                drops = sum(c.drops for c in counters) + probes_gone[0]
                reconn = sum(c.reconnects for c in counters)
                row = Row(elapsed=w1 - t_start, fps_min=fps[0], fps_median=statistics.median(fps),
                          lat_median=statistics.median(seen) if seen else float("nan"),
                          lat_p95=percentile(seen, 95), moves=len(seen), unseen=len(done) - len(seen),
                          rss_mb=tree_rss_mb(tree),
                          cores=sum(max(0.0, cpu1[p] - cpu0[p]) for p in cpu1 if p in cpu0) / dt,
                          client_cores=((me1.ru_utime + me1.ru_stime) - (me0.ru_utime + me0.ru_stime)) / dt,
                          live=live, drops=drops - drops0, reconnects=reconn - reconn0)
                rows.append(row)
                print(line(row, warm=k == 1), flush=True)
                for pc in pcs:
                    pc.trim()
                tree = process_tree(server.pid)  # a child may have been started or ended
                cpu0, f0, me0, w0 = cpu_of(tree), f1, me1, w1
                drops0, reconn0 = drops, reconn
        await asyncio.gather(*tasks, return_exceptions=True)
        totals["errors"] = [c.error for c in counters if c.error][:3] + probe_errors
        totals["disconnected"] = sum(1 for c in counters if c.drops) + probes_gone[0]
        totals["reconnects"] = sum(c.reconnects for c in counters)
    finally:
        for t in tasks:
            t.cancel()
        stop_service(server)
        stderr.join()


def summary(args, rows: list[Row], totals: dict) -> None:
    load = totals.get("load_start", float("nan")), os.getloadavg()[0]
    print(f"summary: {args.sessions} sessions of {args.preset}, {len(rows)} intervals of {args.interval:g} s "
          f"(the first is the warm-up), {os.cpu_count()} cores; the machine's load average (1 min) "
          f"{load[0]:.1f} at the start, {load[1]:.1f} at the end")
    kept = rows[1:]
    if not kept:
        print("too short: no interval after the warm-up")
        return
    first, last = kept[0], kept[-1]
    growth = last.rss_mb - first.rss_mb
    pct = growth / first.rss_mb if first.rss_mb else float("nan")
    verdict = "flat" if abs(pct) <= FLAT else ("growing" if pct > 0 else "shrinking")
    print(f"memory (service process tree): {first.rss_mb:.0f} MB after the warm-up -> {last.rss_mb:.0f} MB at the "
          f"end ({growth:+.0f} MB, {pct * 100:+.1f} %): {verdict}")
    on_time = sum(r.fps_median >= TARGET_FPS for r in kept)
    medians = [r.fps_median for r in kept]
    print(f"frames on time (median session >= {TARGET_FPS:g} frames/s): {on_time}/{len(kept)} intervals; "
          f"median session {min(medians):.1f}-{max(medians):.1f} frames/s, lowest session {min(r.fps_min for r in kept):.1f}")
    if on_time < len(kept):
        print(f"target NOT met: at {args.sessions} sessions the median session got under {TARGET_FPS:g} frames/s "
              f"in {len(kept) - on_time} of {len(kept)} intervals on this machine")
    else:
        print(f"target met: the median session got >= {TARGET_FPS:g} frames/s in every interval")
    lat = [r for r in kept if r.moves]
    if lat:
        print(f"slider latency: interval medians {min(r.lat_median for r in lat) * 1e3:.0f}-"
              f"{max(r.lat_median for r in lat) * 1e3:.0f} ms, worst p95 {max(r.lat_p95 for r in lat) * 1e3:.0f} ms, "
              f"{sum(r.unseen for r in lat)} of {sum(r.moves + r.unseen for r in lat)} moves unseen within 2 s")
    errors = totals.get("errors") or []
    stderr = totals.get("stderr")
    print(f"errors: {len(errors) or 'none'}{f' {errors}' if errors else ''}; disconnected sessions: "
          f"{totals.get('disconnected', '?')}; reconnects: {totals.get('reconnects', '?')}; "
          f"error lines in the service's output: {stderr.count if stderr else '?'}"
          f"{f' {stderr.samples}' if stderr and stderr.samples else ''}")


def _rss_by_process(root: int) -> dict[str, float]:
    """RSS [MB] of each process of the service's tree, named by its place in it (and its pid)."""
    from _live_load import proc_rss_mb

    parent = {}
    tree = process_tree(root)
    for p in tree:
        try:
            with open(f"/proc/{p}/stat") as f:
                parent[p] = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            pass
    out = {}
    for p in sorted(tree):
        try:
            rss = proc_rss_mb(p)
        except OSError:
            continue
        if rss < 30:  # the resource tracker and other helpers
            continue
        role = "public" if p == root else "child" if parent.get(p) == root else "grandchild"
        out[f"{role}:{p}"] = rss
    return out


async def run_rounds(args) -> list[tuple[int, dict[str, float], float, float]]:
    """The --rounds mode: rounds of sessions opened, used, closed; the memory after each."""
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    server = start_service(port, args.sessions, env={"MAGLEV_SESSION_TTL": "5", "MAGLEV_UNUSED_SESSION_TTL": "2",
                                                     "MAGLEV_SESSIONS_PER_BROWSER": str(args.sessions + 5)})
    out = []
    try:
        await wait_healthy(base)
        await settle(server.pid)
        async with httpx.AsyncClient(timeout=10) as http:
            for r in range(1, args.rounds + 1):
                probes = [ProbeClient(f"ws://127.0.0.1:{port}/lab/{args.preset}/{new_session_id()}")
                          for _ in range(args.sessions)]

                async def use(p: ProbeClient, k: int) -> None:
                    await asyncio.sleep(args.ramp * k / max(1, len(probes)))
                    task = asyncio.ensure_future(p.run(args.round_seconds))
                    end = time.monotonic() + args.round_seconds / 2
                    while "reference.mean" not in p.controls and time.monotonic() < end:
                        await asyncio.sleep(0.2)
                    if "reference.mean" in p.controls:
                        await p.set_control("reference.mean", 22.0)
                    await task

                await asyncio.gather(*(use(p, k) for k, p in enumerate(probes)))
                fps = sorted(p.fps(since=(p.sphere_updates[0] + 3.0) if p.sphere_updates else None) for p in probes)
                end = time.monotonic() + 120
                while time.monotonic() < end:
                    if (await http.get(base + "/healthz")).json()["live_sessions"] == 0:
                        break
                    await asyncio.sleep(1.0)
                await asyncio.sleep(6.0)  # a worker's housekeeping pass (every 5 s) collects its dropped sessions
                await settle(server.pid)
                rss = _rss_by_process(server.pid)
                out.append((r, rss, fps[0], statistics.median(fps)))
                print(f"round {r:2d}: " + "  ".join(f"{k} {v:.0f} MB" for k, v in rss.items())
                      + f"  | frames/s lowest {fps[0]:.1f}, median {statistics.median(fps):.1f}", flush=True)
    finally:
        stop_service(server)
    return out


def rounds_summary(rows) -> None:
    if len(rows) < 3:
        return
    second, last = rows[1][1], rows[-1][1]
    print(f"growth from round 2 to round {rows[-1][0]} (same processes):")
    for k, v in second.items():
        if k in last:
            print(f"  {k}: {v:.0f} -> {last[k]:.0f} MB ({(last[k] - v) / v:+.1%})")
    lost = set(second) - set(last)
    if lost:
        print(f"  processes gone since round 2 (replaced?): {sorted(lost)}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=0, help="rounds of sessions opened, used and closed (0: the soak)")
    ap.add_argument("--round-seconds", type=float, default=20.0, help="seconds a round's sessions stay open")
    ap.add_argument("--sessions", type=int, default=60, help=f"live sessions (1..{MAX_SESSIONS})")
    ap.add_argument("--minutes", type=float, default=30.0, help=f"length of the run (at most {MAX_MINUTES})")
    ap.add_argument("--interval", type=float, default=60.0, help="seconds between lines (5..600)")
    ap.add_argument("--ramp", type=float, default=10.0, help="seconds over which the sessions open")
    ap.add_argument("--probes", type=int, default=4, help="sessions that decode frames and move a slider")
    ap.add_argument("--preset", default="pabst-pid")
    args = ap.parse_args()
    args.sessions = max(1, min(args.sessions, MAX_SESSIONS))
    if args.rounds:
        args.rounds = min(args.rounds, 50)
        args.round_seconds = max(5.0, min(args.round_seconds, 600.0))
        args.ramp = max(0.0, min(args.ramp, args.round_seconds / 2))
        print(f"live lab rounds: {args.rounds} rounds of {args.sessions} sessions of {args.preset}, "
              f"{args.round_seconds:g} s each (loopback; the service starts first)", flush=True)
        rounds_summary(asyncio.run(run_rounds(args)))
        return 0
    args.minutes = max(0.1, min(args.minutes, MAX_MINUTES))
    args.interval = max(5.0, min(args.interval, 600.0))
    if args.minutes * 60 < 2 * args.interval:
        ap.error("--minutes must hold at least two intervals (the first is the warm-up)")
    args.ramp = max(0.0, min(args.ramp, args.interval / 2))
    print(f"live lab soak: {args.sessions} sessions of {args.preset} for {args.minutes:g} min, a line every "
          f"{args.interval:g} s (loopback; the service starts first)", flush=True)
    rows: list[Row] = []
    totals: dict = {}
    try:
        asyncio.run(run(args, rows, totals))
    except KeyboardInterrupt:
        print("interrupted: the service was stopped", flush=True)
    summary(args, rows, totals)
    return 0


if __name__ == "__main__":
    sys.exit(main())
