"""Promise: REST computations are a bounded queue at lower priority; the class keeps its lab.

Before (2 cores): 4 parallel 60 s simulations at dt = 3e-7 took 6 live sessions from 34 to 21 frames/s;
4 parallel 200k-row JSON runs made /healthz take 8.2 s. Replayed bounded: 8 clients hammer
/api/simulate and /api/design for ~12 s while 3 live sessions run; each client retries at once on 429.
"""

from __future__ import annotations

import asyncio
import time

import httpx
import pytest

from app.live.manager import new_session_id
from tests.live_probe import ProbeClient
from tests.conftest import LiveServer, warm_core

# the fast tier (`make check`) leaves this module out: ~18 s of servers, processes or long runs
pytestmark = pytest.mark.slow

HEAVY = {"preset": "pabst-pid", "duration": 5.0, "overrides": {"integration.dt": 1e-6, "output.sample_rate": 20000},
         "signals": ["x", "i", "v"]}  # 5e6 steps, 100k rows of JSON


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    warm_core()
    # no worksheets (a research deployment): /api/design is everyone's; open worksheets that conceal design
    # values make it the teacher's (tests/test_security_api_design.py)
    with LiveServer(max_sessions=8, compute_slots=2, compute_queue=2,
                    labs=tmp_path_factory.mktemp("no-labs")) as s:
        yield s


def test_hammered_api_gets_429_and_healthz_and_live_frames_stay_fast(srv):
    # the compute processes start with the first request (spawn, imports, kernels): not part of the replay
    for body in (HEAVY, HEAVY):
        assert httpx.post(f"{srv.base}/api/simulate", json=body, timeout=300).status_code == 200

    async def main():
        probes = [ProbeClient(srv.ws(f"/lab/pabst-pid/{new_session_id()}")) for _ in range(3)]
        ptasks = [asyncio.create_task(p.run(90.0)) for p in probes]
        end = time.monotonic() + 60
        while time.monotonic() < end and not all(len(p.sphere_updates) > 20 for p in probes):
            await asyncio.sleep(0.2)
        codes: list[int] = []
        retry_after: list[str] = []
        health: list[float] = []
        stop = time.monotonic() + 12.0

        async def hammer(k: int):
            async with httpx.AsyncClient(timeout=300) as c:
                while time.monotonic() < stop:
                    if k % 4 == 3:
                        r = await c.post(f"{srv.base}/api/design", json={"preset": "pabst-pid"})
                    else:
                        r = await c.post(f"{srv.base}/api/simulate", json=HEAVY)
                    codes.append(r.status_code)
                    if r.status_code == 429:
                        retry_after.append(r.headers.get("retry-after", ""))
                        await asyncio.sleep(0.05)

        async def watch():
            async with httpx.AsyncClient(timeout=30) as c:
                while time.monotonic() < stop:
                    t0 = time.monotonic()
                    assert (await c.get(f"{srv.base}/healthz")).status_code == 200
                    health.append(time.monotonic() - t0)
                    await asyncio.sleep(0.25)

        since = time.monotonic() + 2.0  # the queue is full from here on
        await asyncio.gather(*[hammer(k) for k in range(8)], watch())
        fps = [p.fps(since=since) for p in probes]
        for p in probes:
            p.stop()
        await asyncio.gather(*ptasks, return_exceptions=True)
        return codes, retry_after, health, fps

    codes, retry_after, health, fps = asyncio.run(main())
    assert codes.count(429) > 0 and all(v.isdigit() and int(v) >= 1 for v in retry_after), codes
    assert codes.count(200) > 0 and set(codes) <= {200, 429}, codes
    assert max(health) < 0.5, f"/healthz took {max(health):.2f} s (median {sorted(health)[len(health) // 2]:.3f})"
    # frames keep flowing; the 30 frames/s target is a benchmark's figure, not a timed assert (this
    # machine gave 21-25 frames/s here with the API hammered, 34 without)
    print(f"live sessions at {[round(f, 1) for f in fps]} frames/s while the API was hammered")
    assert min(fps) >= 10, f"live sessions at {[round(f, 1) for f in fps]} frames/s while the API was hammered"
