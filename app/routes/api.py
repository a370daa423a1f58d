"""REST API: ``GET /api/presets``, ``POST /api/simulate`` (JSON or CSV), ``POST /api/design``.

The names are the CLI's (``preset``, ``overrides`` with dotted keys, ``duration``). A configuration
the core refuses is a 422 whose ``detail`` names the field and its allowed range.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, Response

from app.dependencies import get_app_settings, get_engine, get_lab_manager
from app.engine import config_error_type
from app.exporting import jsonable, signals_csv
from app.live.session import run_design
from app.security import browser_of, session_bound
from app.schemas import DesignRequest, PresetInfo, ProblemResponse, SimulateRequest, SimulateResponse

router = APIRouter(prefix="/api", tags=["api"])

_FIELD = re.compile(r"^([A-Za-z_][A-Za-z0-9_.\[\]]*)\s*:")


def problems_response(problems: list[str], status: int = 422) -> JSONResponse:
    detail = []
    for p in problems:
        m = _FIELD.match(p)
        field = m.group(1) if m else "config"
        detail.append({"loc": ["body", field], "msg": p, "type": "config"})
    return JSONResponse(status_code=status, content={"detail": detail, "problems": problems})


def preset_info(engine, name: str) -> PresetInfo:
    try:
        cfg = engine.load_config(name)
        return PresetInfo(name=name, title=cfg.title, description=cfg.description, architecture=cfg.architecture,
                          source=cfg.source, lab_url=f"/lab/{name}")
    except Exception:  # a preset being written: still listed
        return PresetInfo(name=name, lab_url=f"/lab/{name}")


@router.get("/presets", response_model=list[PresetInfo], summary="Presets (the labs a student can open)")
def presets(engine=Depends(get_engine)) -> list[PresetInfo]:
    return [preset_info(engine, n) for n in engine.list_presets()]


@router.post("/simulate", summary="Run a preset with overrides (as `maglev-lab simulate`)",
             response_model=SimulateResponse,
             responses={200: {"content": {"text/csv": {}}, "description": "JSON, or CSV of the signals"},
                        422: {"model": ProblemResponse, "description": "a field out of its allowed range"}})
async def simulate(req: SimulateRequest, request: Request,
                   format: Annotated[Literal["json", "csv"] | None, Query(description="overrides the body's format")] = None,
                   engine=Depends(get_engine), settings=Depends(get_app_settings)):
    err = config_error_type(engine)
    fmt = format or req.format
    if format is None and "text/csv" in request.headers.get("accept", ""):
        fmt = "csv"
    if req.duration is not None and req.duration > settings.api_max_duration:
        return problems_response([f"duration: {req.duration:g} s is too long; allowed: > 0 and <= "
                                  f"{settings.api_max_duration:g} s"])
    try:
        cfg = await run_in_threadpool(engine.load_config, req.preset, overrides=req.overrides)
        duration = req.duration if req.duration is not None else cfg.duration
        if duration > settings.api_max_duration:
            return problems_response([f"duration: the preset's {duration:g} s is too long; allowed: <= "
                                      f"{settings.api_max_duration:g} s (give a shorter duration)"])
        steps = duration / cfg.integration.dt
        if steps > settings.api_max_steps:
            return problems_response([f"integration.dt: {duration:g} s at dt = {cfg.integration.dt:g} s is {steps:.3g} steps;"
                                      f" allowed: <= {settings.api_max_steps:.3g} steps per request (a larger dt or a"
                                      " shorter duration)"])
        rows = duration * min(cfg.output.sample_rate, 1.0 / cfg.integration.dt)
        if rows > settings.api_max_rows:
            return problems_response([f"output.sample_rate: {duration:g} s at {cfg.output.sample_rate:g} Hz is {rows:.3g}"
                                      f" rows; allowed: <= {settings.api_max_rows} rows per request (a lower"
                                      " output.sample_rate or a shorter duration)"])
        result = await run_in_threadpool(engine.simulate, cfg, duration=duration)
    except err as exc:
        return problems_response(list(getattr(exc, "problems", [str(exc)])))
    names = list(result.signals)
    if req.signals:
        unknown = [s for s in req.signals if s not in result.signals]
        if unknown:
            return problems_response([f"signals: unknown signal {', '.join(map(repr, unknown))}; allowed: {', '.join(names)}"])
        names = list(req.signals)
    if fmt == "csv":
        body = await run_in_threadpool(signals_csv, result.signals, names)
        return Response(body, media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="{req.preset}.csv"'})
    doc: dict[str, Any] = {
        "preset": req.preset, "duration": duration, "status": getattr(result, "status", "tracking"),
        "signals": {n: result.signals[n] for n in names}, "metrics": result.metrics,
        "events": list(result.events), "config": result.config.model_dump(mode="json"),
    }
    return JSONResponse(await run_in_threadpool(jsonable, doc))


@router.post("/design", summary="Design report of a preset's controller (gains, poles, paper check)",
             responses={422: {"model": ProblemResponse}})
async def design(req: DesignRequest, engine=Depends(get_engine)):
    err = config_error_type(engine)
    try:
        cfg = await run_in_threadpool(engine.load_config, req.preset, overrides=req.overrides)
        rep = await run_in_threadpool(run_design, engine, cfg)
    except err as exc:
        return problems_response(list(getattr(exc, "problems", [str(exc)])))
    return JSONResponse(rep)


def _mine(request: Request, sid: str) -> bool:
    """A live session is its browser's only (issue 12, row 11): the id must be signed for this cookie."""
    return session_bound(sid, browser_of(request.cookies))


@router.get("/sessions/{sid}", summary="State of a live lab session (what its student chose)")
async def session_state(sid: str, request: Request, labs=Depends(get_lab_manager)):
    st = await run_in_threadpool(labs.session_state, sid) if labs and _mine(request, sid) else None
    if st is None:
        return JSONResponse(status_code=404, content={"detail": f"no live session {sid!r}"})
    return st


@router.get("/sessions/{sid}/export", summary="The last seconds of a live session as CSV or JSON")
async def session_export(sid: str, request: Request, format: Literal["csv", "json"] = "csv",
                         seconds: Annotated[float | None, Query(gt=0, le=3600, description="the last seconds"
                                                                " (> 0 and <= 3600 s; the record keeps "
                                                                "history_seconds)")] = None,
                         labs=Depends(get_lab_manager)):
    got = await run_in_threadpool(labs.session_export, sid, format, seconds) if labs and _mine(request, sid) else None
    if got is None:
        return JSONResponse(status_code=404, content={"detail": f"no live session {sid!r}"})
    name, data = got
    return Response(data, media_type="text/csv" if format == "csv" else "application/json",
                    headers={"Content-Disposition": f'attachment; filename="{name}"'})
