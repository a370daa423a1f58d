"""``GET /healthz``: the Docker HEALTHCHECK and the tests poll it."""

from __future__ import annotations

import viser
from fastapi import APIRouter, Depends

import app as _app_pkg  # noqa: F401
from app.dependencies import get_app_settings, get_lab_manager
from app.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=Health, summary="Liveness of the service")
def healthz(settings=Depends(get_app_settings), labs=Depends(get_lab_manager)) -> Health:
    try:
        from maglev import __version__ as version
    except ImportError:  # pragma: no cover
        version = "unknown"
    return Health(version=version, viser=viser.__version__, live_sessions=labs.live_count() if labs else 0,
                  max_sessions=settings.max_sessions)
