"""``python -m app.healthcheck``: the image's HEALTHCHECK. Exit 0 when this container's ``/healthz`` answers
200, else 1; over https when the service serves it itself (``MAGLEV_TLS_CERT``), http otherwise.

The standard library only: the engine runs it every 30 s, and it starts in ~40 ms. The certificate is
not checked: it names the school's host, and this asks 127.0.0.1, inside the container.
"""

from __future__ import annotations

import os
import ssl
import sys
import urllib.request


def url(env=os.environ) -> str:
    scheme = "https" if env.get("MAGLEV_TLS_CERT") else "http"
    return f"{scheme}://127.0.0.1:{env.get('MAGLEV_PORT', '8000')}/healthz"


def main() -> int:
    context = ssl._create_unverified_context()  # loopback inside the container (see the module's docstring)
    try:
        with urllib.request.urlopen(url(), timeout=4, context=context) as r:
            return 0 if r.status == 200 else 1
    except OSError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
