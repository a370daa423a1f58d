"""The two facts about viser 1.1.1 the live lab relies on beyond its public API, kept in one place.

1. The bundled client page (one self-contained ``index.html``): we serve it under our own path.
2. The websocket request path of a client: our relay connects to viser's internal loopback port with
   ``/maglev/<preset>/<session id>?lang=..`` so that ``on_client_connect`` can tell which lab session
   the new client belongs to. viser keeps each live connection (``websockets`` ``ServerConnection``)
   in ``WebsockServer._live_connections``; its ``request.path`` is the path we asked for.
   ``tests/test_app_live.py`` checks this still holds when viser is upgraded.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import viser

SUBPROTOCOL = f"viser-v{viser.__version__}"


def client_page_path() -> Path:
    return Path(viser.__file__).resolve().parent / "client" / "build" / "index.html"


@lru_cache(maxsize=1)
def client_page() -> bytes:
    return client_page_path().read_bytes()


def request_path(server: "viser.ViserServer", client: "viser.ClientHandle") -> str | None:
    """The path (with query) of the websocket request that made ``client``, or None if unknown."""
    ws_server = getattr(server, "_websock_server", None)
    live = getattr(ws_server, "_live_connections", None)
    if not isinstance(live, dict):
        return None
    conn = live.get(client.client_id)
    request = getattr(conn, "request", None)
    return getattr(request, "path", None)
