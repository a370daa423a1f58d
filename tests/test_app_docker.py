"""The Dockerfile's shape, read as text (fast; no engine needed).

The image itself is built and run in tests/test_image.py (``pytest -m image``). This file used to run
the Dockerfile's RUN steps in a fresh venv on the host, when no engine could build it; those steps now
install into the image's /usr/local and prune it, which is not for a host.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCKERFILE = ROOT / "Dockerfile"


def parse_dockerfile(text: str) -> dict:
    lines, cur = [], ""
    for raw in text.splitlines():
        if raw.strip().startswith("#"):
            continue
        cur += raw.rstrip("\\").strip() + " " if raw.rstrip().endswith("\\") else raw.strip()
        if not raw.rstrip().endswith("\\"):
            if cur:
                lines.append(cur)
            cur = ""
    out = {"from": None, "copy": [], "run": [], "cmd": None, "user": None, "expose": [], "healthcheck": None, "env": {}}
    for line in lines:
        word, _, rest = line.partition(" ")
        word = word.upper()
        if word == "FROM":
            out["from"] = rest
        elif word == "COPY":
            out["copy"].append(rest.split())
        elif word == "RUN":
            out["run"].append((out["user"], rest))
        elif word == "USER":
            out["user"] = rest
        elif word == "CMD":
            out["cmd"] = json.loads(rest)
        elif word == "EXPOSE":
            out["expose"] += rest.split()
        elif word == "HEALTHCHECK":
            out["healthcheck"] = rest
        elif word == "ENV":
            for tok in shlex.split(rest):
                if "=" in tok:
                    k, v = tok.split("=", 1)
                    out["env"][k] = v
    return out


def test_dockerfile_shape():
    text = DOCKERFILE.read_text()
    d = parse_dockerfile(text)
    assert d["from"].startswith("python:3.11-slim")
    assert d["user"] and d["user"].split(":")[0] not in ("root", "0")
    assert d["cmd"] == ["maglev-lab", "serve", "--host", "0.0.0.0"]
    assert d["expose"] == ["8000"]
    assert d["healthcheck"].endswith('CMD ["python", "-m", "app.healthcheck"]')  # asks /healthz (tests/test_tls.py)
    assert any("--require-hashes -r /opt/maglev/requirements.lock" in cmd for _, cmd in d["run"])
    # layers: the lock, then maglev/ and its kernels, then app/, then the worksheets (a service edit
    # rebuilds seconds, not the 936 MB pip layer and the kernels)
    order = [spec[0] for spec in d["copy"]]
    assert order == ["requirements.lock", "maglev", "app/__init__.py", "app", "labs"]
    warm = next(i for i, (_, cmd) in enumerate(d["run"]) if "app.warm" in cmd)
    assert warm < next(i for i, (_, cmd) in enumerate(d["run"]) if "compileall" in cmd)
    # answers on the volume by default; the kernels baked where NUMBA_CACHE_DIR says
    assert d["env"]["MAGLEV_DATABASE_URL"].startswith("sqlite:////data/")
    assert d["env"]["MAGLEV_ANSWER_SPOOL"].startswith("/data/")
    assert d["env"]["NUMBA_CACHE_DIR"] == "/opt/maglev/numba-cache"
    assert "VOLUME /data" in text


def test_warm_needs_only_the_simulation_core():
    # the image runs app.warm before app/ is copied (with maglev/ alone): it must not import the service
    src = (ROOT / "app" / "warm.py").read_text()
    assert not re.search(r"^\s*(from app|import app)", src, re.M)
