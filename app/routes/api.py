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
from app.security import browser_of, retry_after_header, session_bound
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
        return PresetInfo(name=name, title=cfg.title, title_pt=cfg.title_pt, description=cfg.description, architecture=cfg.architecture,
                          source=cfg.source, source_pt=cfg.source_pt, lab_url=f"/lab/{name}")
    except Exception:  # a preset being written: still listed
        return PresetInfo(name=name, lab_url=f"/lab/{name}")


@router.get("/presets", response_model=list[PresetInfo], summary="Presets (the labs a student can open)")
def presets(engine=Depends(get_engine)) -> list[PresetInfo]:
    return [preset_info(engine, n) for n in engine.list_presets()]


@router.get("/presets/{name}/controls", summary="The controls of a preset's lab (the table the lab is built from)")
def preset_controls(name: str, engine=Depends(get_engine)):
    """``{"controls": [{"key", "label": {"pt", "en"}, "unit", "kind", "min", "max", "choices", ...}]}``:
    every control the lab shows for this preset, from :mod:`maglev.controls`."""
    if name not in engine.list_presets():
        return problems_response([f"preset: unknown preset '{name}'; allowed: {', '.join(engine.list_presets())}"], 404)
    from maglev.controls import controls_json

    return controls_json(engine.load_config(name))


def simulate_result(engine, req: dict, limits: dict) -> tuple:
    """One ``POST /api/simulate`` computed and encoded (in a compute process: app/compute.py):
    ``("problems", [..])``, ``("csv", bytes)`` or ``("json", bytes)``."""
    from app.compute import encode_json

    err = config_error_type(engine)
    max_duration, max_steps, max_rows = limits["duration"], limits["steps"], limits["rows"]
    try:
        cfg = engine.load_config(req["preset"], overrides=req["overrides"])
        duration = req["duration"] if req["duration"] is not None else cfg.duration
        if duration > max_duration:
            return ("problems", [f"duration: the preset's {duration:g} s is too long; allowed: <= "
                                 f"{max_duration:g} s (give a shorter duration)"])
        steps = duration / cfg.integration.dt
        if steps > max_steps:
            return ("problems", [f"integration.dt: {duration:g} s at dt = {cfg.integration.dt:g} s is {steps:.3g}"
                                 f" steps; allowed: <= {max_steps:.3g} steps per request (a larger dt or a"
                                 " shorter duration)"])
        rows = duration * min(cfg.output.sample_rate, 1.0 / cfg.integration.dt)
        if rows > max_rows:
            return ("problems", [f"output.sample_rate: {duration:g} s at {cfg.output.sample_rate:g} Hz is {rows:.3g}"
                                 f" rows; allowed: <= {max_rows} rows per request (a lower"
                                 " output.sample_rate or a shorter duration)"])
        result = engine.simulate(cfg, duration=duration)
    except err as exc:
        return ("problems", list(getattr(exc, "problems", [str(exc)])))
    names = list(result.signals)
    if req["signals"]:
        unknown = [n for n in req["signals"] if n not in result.signals]
        if unknown:
            return ("problems", [f"signals: unknown signal {', '.join(map(repr, unknown))}; allowed: {', '.join(names)}"])
        names = list(req["signals"])
    if req["format"] == "csv":
        units = engine.signal_units(result.config) if hasattr(engine, "signal_units") else {}
        body = signals_csv(result.signals, names, units)
        return ("csv", body if isinstance(body, bytes) else body.encode("utf-8"))
    doc: dict[str, Any] = {
        "preset": req["preset"], "duration": duration, "status": getattr(result, "status", "tracking"),
        "signals": {n: result.signals[n] for n in names}, "metrics": result.metrics,
        "events": list(result.events), "config": result.config.model_dump(mode="json"),
    }
    return ("json", encode_json(doc))


def design_result(engine, preset: str, overrides: dict) -> tuple:
    from app.compute import encode_json

    err = config_error_type(engine)
    try:
        cfg = engine.load_config(preset, overrides=overrides)
        rep = run_design(cfg)
    except err as exc:
        return ("problems", list(getattr(exc, "problems", [str(exc)])))
    return ("json", encode_json(rep))


async def _compute(request: Request, engine, name: str, *args):
    """Run ``name(engine, *args)`` through the app's compute queue (a 429 when it is full)."""
    from app.compute import Busy

    from app.security import browser_of, client_address

    queue = request.app.state.compute
    owner = browser_of(request.cookies) or client_address(request)  # one client's share of the queue
    try:
        if queue.processes:
            return await queue.run(maglev_job, name, *args, owner=owner)
        return await queue.run(globals()[name], engine, *args, owner=owner)
    except Busy as exc:
        return JSONResponse(status_code=429, headers=retry_after_header(exc.retry_after),
                            content={"detail": [{"loc": ["request"], "type": "busy", "msg":
                                     f"o servidor está calculando outras simulações; tente de novo em "
                                     f"{exc.retry_after:.0f} s / busy with other computations; retry in "
                                     f"{exc.retry_after:.0f} s"}]})


@router.post("/simulate", summary="Run a preset with overrides (as `maglev-lab simulate`)",
             response_model=SimulateResponse,
             responses={200: {"content": {"text/csv": {}}, "description": "JSON, or CSV of the signals"},
                        422: {"model": ProblemResponse, "description": "a field out of its allowed range"},
                        429: {"description": "every compute slot is busy (Retry-After)"}})
async def simulate(req: SimulateRequest, request: Request,
                   format: Annotated[Literal["json", "csv"] | None, Query(description="overrides the body's format")] = None,
                   engine=Depends(get_engine), settings=Depends(get_app_settings)):
    fmt = format or req.format
    if format is None and "text/csv" in request.headers.get("accept", ""):
        fmt = "csv"
    if req.duration is not None and req.duration > settings.api_max_duration:
        return problems_response([f"duration: {req.duration:g} s is too long; allowed: > 0 and <= "
                                  f"{settings.api_max_duration:g} s"])
    job = {"preset": req.preset, "overrides": req.overrides, "duration": req.duration, "format": fmt,
           "signals": req.signals}
    limits = {"duration": settings.api_max_duration, "steps": settings.api_max_steps, "rows": settings.api_max_rows}
    got = await _compute(request, engine, "simulate_result", job, limits)
    if isinstance(got, Response):
        return got
    kind, body = got
    if kind == "problems":
        return problems_response(body)
    if kind == "csv":
        return Response(body, media_type="text/csv",
                        headers={"Content-Disposition": f'attachment; filename="{req.preset}.csv"'})
    return Response(body, media_type="application/json")


def concealed_response(sheets: list) -> JSONResponse:
    """403 for a student while worksheets that conceal design values are open (:func:`design`)."""
    names = list(dict.fromkeys(ws.id for ws in sheets))
    ids, one = ", ".join(names), len(names) == 1
    msg = (f"o relatório de projeto fica com o professor enquanto {'o roteiro' if one else 'os roteiros'} {ids}"
           f" {'estiver aberto' if one else 'estiverem abertos'}: {'ele pede' if one else 'eles pedem'} aos alunos"
           " valores que este relatório mostra (ganhos, polos, a conferência com a tese); o token do professor"
           " (Authorization: Bearer ...) ou o login de professor dá acesso"
           f" / the design report is the instructor's while {'worksheet' if one else 'worksheets'} {ids}"
           f" {'is' if one else 'are'} open: {'it asks' if one else 'they ask'} students for values this report"
           " shows (gains, poles, the paper check); the instructor's token (Authorization: Bearer ...) or login gives it")
    return JSONResponse(status_code=403, content={"detail": [{"loc": ["body", "preset"], "type": "concealed",
                                                              "msg": msg}], "worksheets": names})


@router.post("/design", summary="Design report of a preset's controller (gains, poles, paper check)",
             responses={403: {"description": "a student, while a worksheet that conceals design values is open"},
                        422: {"model": ProblemResponse}, 429: {"description": "every compute slot is busy"}})
async def design(req: DesignRequest, request: Request, engine=Depends(get_engine),
                 settings=Depends(get_app_settings)):
    """The design report for any overrides answers what a worksheet conceals: a student picks
    ``sampling.f0`` and reads the poles whose |z| a question asks for. A partial redaction would not hold
    (the concealed number follows from the others), so while any worksheet open to the students conceals a
    quantity (:func:`app.labs.concealing_worksheets`), only the teacher (the instructor's token or login, an
    LMS course's instructor) gets the report; with none open (or no worksheets) it is everyone's."""
    from app.labs import concealing_worksheets
    from app.routes.worksheets import is_teacher

    if req.preset in engine.list_presets() and not is_teacher(request):  # an unknown preset: its 422 as before
        hiding = await run_in_threadpool(concealing_worksheets, settings)
        if hiding:
            return concealed_response(hiding)
    got = await _compute(request, engine, "design_result", req.preset, req.overrides)
    if isinstance(got, Response):
        return got
    kind, body = got
    return problems_response(body) if kind == "problems" else Response(body, media_type="application/json")


def _mine(request: Request, sid: str) -> bool:
    """A live session is its browser's only: the id must be signed for this cookie."""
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


def maglev_job(name: str, *args: Any) -> Any:
    """Entry point in a compute process: ``<name>(maglev, *args)`` of this module."""
    import maglev

    return globals()[name](maglev, *args)
