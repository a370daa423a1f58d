"""The cookie that names a worksheet's step for one live session (``/worksheet/{id}/lab`` sets it, the session's
websocket, app/routes/live.py, resolves it from its own labs folder)."""

from __future__ import annotations

import re

from app.labs import library
from app.live.session import CONCEAL_KEY, OPEN_KEY, PAUSED_KEY

STEP_COOKIE = "maglev_step"  # "<worksheet id>[.<step id>]", only on the path of one lab session
STEP_COOKIE_RE = re.compile(r"^([a-z0-9][a-z0-9_-]{0,63})(?:\.([a-z0-9][a-z0-9_-]{0,63}))?$")  # ids: maglev.labs
STEP_COOKIE_MAX_AGE = 86400  # at most; normally the session's reload time (settings.session_ttl)


def step_cookie(ws_id: str, step: str | None) -> str:
    """The value of :data:`STEP_COOKIE`: names only (a worksheet id, a step id), never settings.

    Why a cookie that names the step and not one that carries its settings: whoever serves the
    session's websocket looks the settings and the open controls up in its own labs folder. Editing
    the cookie can therefore only name another step of a worksheet of the same preset (a lab the
    student may open anyway from that worksheet), or drop the worksheet (an ordinary lab, which
    ``/lab/<preset>`` gives anyone); it cannot open a control that no step of a worksheet opens, nor
    set a value no step sets. The cookie is HttpOnly and scoped to the one session's path.
    """
    return ws_id if step is None else f"{ws_id}.{step}"


def step_settings(settings, cookie: str | None, preset: str, student: str | None = None) -> dict | None:
    """A new session's settings from its :data:`STEP_COOKIE` (the step's overrides and its open
    controls under ``OPEN_KEY``), or None: no cookie, a malformed one, an unknown worksheet or step,
    or a worksheet of another preset than the lab's address. Blocks while the labs load (seconds)."""
    m = STEP_COOKIE_RE.match(cookie or "")
    if m is None:
        return None
    lib = library(settings)
    if lib is None:
        return None
    ws_id, step = m.group(1), m.group(2)
    try:
        ws = lib.get(ws_id)  # by id only (not by file name)
        if ws.preset != preset:
            return None
        return {**ws.overrides(step, values=ws.values_for(student)), OPEN_KEY: list(ws.open_controls(step)),
                CONCEAL_KEY: ws.conceals(step), PAUSED_KEY: bool(step and ws.step(step).paused)}
    except KeyError:
        return None
