"""The live view's websocket: the same path as the lab page, relayed to viser's internal port.

A worksheet step's lab (``/worksheet/<id>/lab?step=..``) redirects here with the cookie
``maglev_step`` scoped to this session's path; the step's settings and open controls are looked up
in the labs folder when the websocket comes (any replica has that folder), so the session is made
with them wherever it lands (:func:`app.routes.worksheets.step_settings`). A session that already
exists ignores them (its own settings are kept for a reload).
"""

from __future__ import annotations

import json
from urllib.parse import quote

from fastapi import APIRouter, WebSocket
from fastapi.concurrency import run_in_threadpool

from app.live.i18n import lang_from_header
from app.live.manager import PRESET_RE, SID_RE
from app.live.relay import relay
from app.routes.worksheets import STEP_COOKIE, step_settings

router = APIRouter(tags=["live"])


@router.websocket("/lab/{preset}/{sid}")
async def lab_socket(ws: WebSocket, preset: str, sid: str) -> None:
    labs = ws.app.state.labs
    if labs is None or labs.viser_port is None or not PRESET_RE.match(preset) or not SID_RE.match(sid):
        await ws.close(code=1008)
        return
    # the page URL's ?lang= is not in the websocket URL: the landing page's choice (cookie), else the browser's
    lang = ws.cookies.get("maglev_lang") or lang_from_header(ws.headers.get("accept-language"))
    url = labs.upstream_url(preset, sid, lang)
    cookie = ws.cookies.get(STEP_COOKIE)
    if cookie:  # a worksheet step's lab: its settings, from the labs folder (may wait for them to load)
        overrides = await run_in_threadpool(step_settings, ws.app.state.settings, cookie, preset)
        if overrides:
            url += "&set=" + quote(json.dumps(overrides, separators=(",", ":")))
    await relay(ws, url, max_rate=ws.app.state.settings.ws_max_messages)
