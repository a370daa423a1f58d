"""``GET /healthz``: the Docker HEALTHCHECK and the tests poll it."""

from __future__ import annotations

import viser
from fastapi import APIRouter, Depends, Request

from app.dependencies import get_app_settings, get_lab_manager
from app.heap import pause_log
from app.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness of the service")
def healthz(request: Request, settings=Depends(get_app_settings), labs=Depends(get_lab_manager)) -> Health:
    try:
        from maglev import __version__ as version
    except ImportError:  # pragma: no cover
        version = "unknown"
    p50 = p95 = None
    st = labs.stats() if labs is not None else {"live_sessions": 0, "frame_times": []}
    ft = sorted(t for t in st["frame_times"] if t > 0)  # passes with a session to step
    if ft:
        p50, p95 = ft[len(ft) // 2] * 1e3, ft[min(len(ft) - 1, int(0.95 * len(ft)))] * 1e3
    # the lab processes' collector pauses and this process's own (it relays every frame)
    pauses = sorted([*st.get("gc_pauses", []), *pause_log()])
    missing = list(st.get("viser_missing", []))
    store = getattr(request.app.state, "progress", None)
    cap = getattr(request.app.state, "capacity", None)
    problems = (list(st.get("problems", [])) + request.app.state.compute.problems()
                + (store.problems() if hasattr(store, "problems") else []))
    return Health(status="degraded" if problems else "ok", problems=problems,
                  version=version, viser=viser.__version__, live_sessions=st["live_sessions"],
                  max_sessions=settings.max_sessions, frame_rate=settings.frame_rate,
                  cpus=cap.cpus if cap else None, memory_limit_mb=cap.memory_limit_mb if cap else None,
                  lab_workers=cap.lab_workers if cap else None,
                  frame_loop_ms_p50=p50, frame_loop_ms_p95=p95, cpu_seconds=st.get("cpu", {}),
                  gc_pauses=[{"t": t, "ms": round(d * 1e3, 2), "generation": g} for t, d, g in pauses],
                  viser_fast_paths="off" if labs is None else "fallback" if missing else "ok", viser_missing=missing)
