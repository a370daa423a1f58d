"""The live view's websocket: the same path as the lab page, relayed to viser's internal port."""

from __future__ import annotations

import json
from urllib.parse import quote

from fastapi import APIRouter, WebSocket

from app.live.i18n import lang_from_header
from app.live.manager import PRESET_RE, SID_RE
from app.live.relay import relay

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
    overrides = getattr(ws.app.state, "lab_overrides", {}).get(sid)  # a worksheet step's settings (new session)
    if overrides:
        url += "&set=" + quote(json.dumps(overrides, separators=(",", ":")))
    await relay(ws, url, max_rate=ws.app.state.settings.ws_max_messages)
