"""The live view's websocket: the same path as the lab page, relayed to viser's internal port.

Before relaying, the route checks what a browser could forge (docs/security.md):

* the session id must be one this service signed for this browser's cookie
  (:func:`app.security.session_bound`): a client cannot choose ids, and another browser's id is refused;
* a browser's ``Origin`` must name the host it connected to (no lab driven from another site);
* the language is ``pt`` or ``en``, nothing else reaches the upstream URL, and that URL is quoted.

A worksheet step's lab (``/worksheet/<id>/lab?step=..``) redirects here with the cookie
``maglev_step`` scoped to this session's path; the step's settings and open controls are looked up
in the labs folder when the websocket comes (any replica has that folder) and handed to the lab
process over its control pipe (``prepare``) before the websocket is relayed: settings never travel in
a URL a client can write. A session that already exists ignores them (its own settings are kept).

A free lab (no step cookie) of a student hides its design panel while it runs a preset of which a worksheet
open to the students conceals design values (:func:`free_lab_settings`); the teacher's shows it.
"""

from __future__ import annotations

from fastapi import APIRouter, WebSocket
from fastapi.concurrency import run_in_threadpool

from app.live.i18n import lang_from_header
from app.live.manager import PRESET_RE, SID_RE
from app.live.session import CONCEAL_KEY
from app.live.relay import relay
from app.live.workers import LabRestarting
from app.routes.step_cookie import STEP_COOKIE, step_settings
from app.security import browser_of, client_address, origin_allowed, session_bound

router = APIRouter(tags=["live"])


def free_lab_settings(conn, settings, preset: str) -> dict | None:
    """A student's free lab hides its design panel, as a concealing step does (:data:`CONCEAL_KEY`), while it
    runs a preset of which an open worksheet conceals design values: else the student sets the step's
    settings here and reads the answers. The teacher's free lab keeps it; None: nothing to hide."""
    from app.labs import concealing_worksheets
    from app.routes.worksheets import is_teacher

    if is_teacher(conn):
        return None
    presets = sorted({w.preset for w in concealing_worksheets(settings)})  # a switch of preset in the lab too
    return {CONCEAL_KEY: presets} if presets else None


@router.websocket("/lab/{preset}/{sid}")
async def lab_socket(ws: WebSocket, preset: str, sid: str) -> None:
    labs = ws.app.state.labs
    if labs is None or labs.viser_port is None or not PRESET_RE.match(preset) or not SID_RE.match(sid):
        await ws.close(code=1008)
        return
    if not origin_allowed(ws.headers) or not session_bound(sid, browser_of(ws.cookies)):
        await ws.close(code=1008)  # before accept: the browser sees 403
        return
    # the page URL's ?lang= is not in the websocket URL: the landing page's choice (cookie), else the browser's
    lang = ws.cookies.get("maglev_lang")
    if lang not in ("pt", "en"):
        lang = lang_from_header(ws.headers.get("accept-language"))
    settings = ws.app.state.settings
    cookie = ws.cookies.get(STEP_COOKIE)
    overrides = None
    if cookie:  # a worksheet step's lab: its settings, from the labs folder (may wait for them to load)
        overrides = await run_in_threadpool(step_settings, settings, cookie, preset, browser_of(ws.cookies))
    if overrides is None:  # a free lab ("Laboratórios livres"): any settings, its design panel for any of them
        overrides = await run_in_threadpool(free_lab_settings, ws, settings, preset)
    try:
        await run_in_threadpool(labs.prepare, sid, preset, lang, overrides, browser_of(ws.cookies),
                                client_address(ws))
    except (LabRestarting, OSError, EOFError, TimeoutError):  # its worker died a moment ago: the browser tries again
        await ws.close(code=1013)
        return
    url = labs.upstream_url(preset, sid, lang)
    await relay(ws, url, max_rate=settings.ws_max_messages, max_message=settings.ws_max_message)
