"""The Docker image's install and start commands, run in a fresh virtual environment (no Docker here).

It reads the Dockerfile, copies what the image COPYs, runs its RUN steps (``pip install .`` and the
cache warm-up) in a new venv, then its CMD (``maglev-lab serve --host 0.0.0.0``) on a free loopback
port (``--host 127.0.0.1`` in place of 0.0.0.0: tests talk to 127.0.0.1 only), polls the same
``/healthz`` as the HEALTHCHECK, and stops it.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import free_port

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
    d = parse_dockerfile(DOCKERFILE.read_text())
    assert d["from"].startswith("python:3.11-slim")
    assert d["user"] and d["user"] != "root"
    assert d["cmd"] == ["maglev-lab", "serve", "--host", "0.0.0.0"]
    assert d["expose"] == ["8000"]
    assert "/healthz" in d["healthcheck"]
    assert any("pip install ." in cmd for _, cmd in d["run"])
    assert any("app.warm" in cmd for user, cmd in d["run"] if user == d["user"])  # warmed as the runtime user


@pytest.mark.slow
def test_image_commands_in_a_fresh_venv(tmp_path):
    d = parse_dockerfile(DOCKERFILE.read_text())
    src = tmp_path / "opt"
    src.mkdir()
    for spec in d["copy"]:
        *items, dest = spec
        for item in items:
            p = ROOT / item
            target = src / (dest if dest not in ("./", ".") else "") / (p.name if dest in ("./", ".") else "")
            if p.is_dir():
                shutil.copytree(p, src / dest.rstrip("/").removeprefix("./"), ignore=shutil.ignore_patterns("__pycache__"))
            else:
                shutil.copy2(p, target if dest in ("./", ".") else src / dest)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    home = tmp_path / "home"
    home.mkdir()
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHON", "MAGLEV_"))}
    env.update(d["env"])
    env.update({"PATH": f"{venv / 'bin'}:{env.get('PATH', '')}", "HOME": str(home),
                "NUMBA_CACHE_DIR": str(home / ".numba_cache"), "MAGLEV_LABS": str(src / "labs")})
    for user, cmd in d["run"]:
        if cmd.startswith("useradd"):
            continue  # the image's user; here we already are one process owner
        cwd = src if user is None else home
        r = subprocess.run(cmd, shell=True, cwd=cwd, env=env, capture_output=True, text=True, timeout=1500)
        assert r.returncode == 0, f"RUN {cmd}\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    port = free_port()
    cmd = [c if c != "0.0.0.0" else "127.0.0.1" for c in d["cmd"]] + ["--port", str(port)]
    proc = subprocess.Popen(cmd, cwd=home, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        health = None
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=2)
                if r.status_code == 200:
                    health = r.json()
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.5)
        assert health is not None and health["status"] == "ok", proc.stdout.read() if proc.poll() is not None else ""
        assert httpx.get(f"http://127.0.0.1:{port}/lab/pabst-pid", follow_redirects=True).status_code == 200
        r = httpx.post(f"http://127.0.0.1:{port}/api/simulate", json={"preset": "pabst-pid", "duration": 0.05})
        assert r.status_code == 200 and r.json()["status"] == "tracking"
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode is not None
