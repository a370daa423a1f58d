"""The FastAPI application: pages, REST API with offline docs, the live lab relay and /healthz."""

from __future__ import annotations

import asyncio
import logging
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.concurrency import run_in_threadpool
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline

from app.engine import config_error_type, default_engine
from app.progress import ProgressStore, StoreUnavailable, progress_unavailable
from app.routes import api, classlist, health, instructor, live, lti, pages, students, worksheets
from app.heap import freeze_startup_heap, tune_malloc
from app.settings import Settings, get_settings
from app.startup import HoldUntilReady, Startup

log = logging.getLogger("maglev.app")
STATIC = Path(__file__).parent / "static"


def create_app(settings: Settings | None = None, engine=None, live_lab: bool = True):
    """Build the app. ``engine`` defaults to the simulation core ``maglev``; ``live_lab=False`` skips viser."""
    settings = settings or get_settings()
    from app.capacity import sized

    settings, capacity = sized(settings)  # the CPUs and the memory limit found: workers and sessions that fit
    log.info("%s", capacity.line())
    tune_malloc()  # large freed blocks go back to the system, here and in every process started from here
    engine = engine or default_engine()
    from app import security

    security.configure(settings)  # the key of the signed ids: the same on every replica (docs/security.md)
    from app.identity import check_settings

    check_settings(settings)  # MAGLEV_CLASS_MODE, MAGLEV_SHARED_ADDRESSES: one line

    startup = Startup()

    async def start(app) -> None:
        """The start's phases, in a task beside the server (app/startup.py: /healthz says where it is)."""
        labs = None
        try:
            # answers a database outage or a killed service left in the spool go in now; then a retry thread
            startup.begin("answers database and spool")
            await run_in_threadpool(app.state.progress.start)
            app.state.lti.start()  # scores to the LMS, from the outbox (a thread once there is a platform)
            startup.done()
            from app.labs import warm

            warm(settings)  # the worksheets load in a thread (their answers computed: seconds) meanwhile
            if live_lab:
                n = settings.worker_count()
                startup.begin(f"live lab ({n} worker process(es))")
                if n >= 1:
                    from app.live.workers import LabRouter

                    labs = LabRouter(settings, n)
                else:
                    from app.live.manager import LabManager

                    labs = LabManager(settings)
                app.state.labs = labs  # set before its start: the lifespan's end stops what it started
                await run_in_threadpool(labs.start)
                startup.done()
            await run_in_threadpool(freeze_startup_heap)  # short collector pauses from now on (app/heap.py)
        except Exception as exc:  # noqa: BLE001 - said on /healthz ("failed") and in the log, not lost in a task
            startup.finish(exc)
            return
        startup.finish()

    @asynccontextmanager
    async def lifespan(app):
        startup.bind()
        if live_lab:  # the lab's processes take seconds: started beside the server, /healthz says so
            task = asyncio.create_task(start(app))
        else:  # nothing slow to start (a test's client, the REST API alone): ready before the first request
            await start(app)
            task = None
        try:
            yield
        finally:
            if task is not None:
                await asyncio.shield(task)  # a stop during the start: let its phase end, then stop what it started
            if app.state.labs is not None:
                await run_in_threadpool(app.state.labs.stop)
            await run_in_threadpool(app.state.compute.shutdown)
            await run_in_threadpool(app.state.lti.stop)
            app.state.progress.close()

    # FastAPIOffline serves Swagger UI and ReDoc from files shipped in its wheel: no CDN
    app = FastAPIOffline(title="Maglev Lab", version=_version(), lifespan=lifespan,
                         description="Virtual lab of digital control of magnetic levitation: REST API of the "
                                     "simulation core and the live lab. Field names are the CLI's.")
    app.state.settings = settings
    app.state.startup = startup
    app.state.engine = engine
    app.state.labs = None
    from app.compute import ComputeQueue

    # REST computations: a bounded queue in niced processes (the real core) or threads (a test's engine)
    app.state.capacity = capacity
    app.state.compute = ComputeQueue(settings.compute_slots, settings.compute_queue, settings.compute_niceness,
                                     processes=getattr(engine, "__name__", "") == "maglev",
                                     timeout=settings.compute_timeout, memory_mb=settings.compute_memory_mb,
                                     per_owner=settings.compute_per_owner)
    app.state.progress = ProgressStore(settings.database_url, spool=settings.answer_spool)  # tables made here
    from app.routes.worksheets import OWN_NEW_PER_MINUTE
    from app.security import Claims, RecentLimit, RevokedLogins

    app.state.own_limit = RecentLimit(OWN_NEW_PER_MINUTE)  # a student's own settings computed, per minute
    app.state.revoked_logins = RevokedLogins()  # instructor logins logged out before their end
    app.state.regrading = Claims()  # the worksheets being regraded: one regrade at a time each
    from app.lti import make_service, worksheet_score

    # LTI 1.3 (app/lti/): the LMS platforms of MAGLEV_LTI_PLATFORMS and those of dynamic registration (kept in the
    # database); the service exists without any, so that /lti/register can add the first
    lti_svc = app.state.lti = make_service(app.state.progress.engine, settings.lti_platforms,
                                           lambda student, ws: worksheet_score(app.state.progress, settings, student, ws))

    def _lti_changed(student: str, ws: str) -> None:
        if lti_svc.platforms:  # a lab without LTI asks nothing of the LTI tables on each answer
            lti_svc.grades.changed(student, ws)

    def _lti_origins() -> None:  # the LMS shows the lab in its iframe (read per request by SecurityHeaders)
        app.state.frame_ancestors = tuple(lti_svc.origins())

    app.state.progress.listeners.append(_lti_changed)
    lti_svc.listeners.append(_lti_origins)  # also right after a dynamic registration
    _lti_origins()
    from app.lti.register import hide_keys_in_access_log

    hide_keys_in_access_log()  # /lti/register's one-time key and Moodle's registration token stay out of the log
    app.mount("/static", StaticFiles(directory=STATIC), name="static")
    app.add_middleware(security.BodyLimit, max_bytes=settings.max_body)  # 413 over 64 KB
    app.add_middleware(security.SecurityHeaders)  # CSP, nosniff, frame-ancestors, Referrer-Policy, Secure
    app.add_middleware(HoldUntilReady, startup=startup, hold=settings.start_hold)  # wait for the start, or 503
    app.include_router(health.router)
    app.include_router(api.router)
    app.include_router(pages.router)
    app.include_router(live.router)
    app.include_router(worksheets.router)
    app.include_router(instructor.router)
    app.include_router(lti.router)
    app.include_router(students.router)
    app.include_router(classlist.router)

    app.add_exception_handler(StoreUnavailable, progress_unavailable)  # a 503 with one line, not a traceback
    from app.compute import Lost

    @app.exception_handler(Lost)
    async def _compute_lost(_request: Request, exc: Lost):
        # a computation whose process died or ran past its limit: one line, in both languages, never a 500
        from fastapi.responses import JSONResponse

        return JSONResponse(status_code=503, content={"detail": f"{exc.pt} / {exc.en}"})
    err_type = config_error_type(engine)

    @app.exception_handler(err_type)
    async def _config_error(_request: Request, exc: Exception):
        return api.problems_response(list(getattr(exc, "problems", [str(exc)])))

    @app.exception_handler(RequestValidationError)
    async def _request_error(_request: Request, exc: RequestValidationError):
        # the same 422 body as a configuration error: one line per problem, naming the field
        problems = []
        for e in exc.errors():
            loc = [str(p) for p in e.get("loc", ()) if p not in ("body", "query", "path")]
            problems.append(f"{'.'.join(loc) or 'request'}: {e.get('msg', 'invalid')}")
        return api.problems_response(problems or ["request: invalid"])

    return app


def _version() -> str:
    try:
        from maglev import __version__

        return __version__
    except ImportError:  # pragma: no cover
        return "0"
