"""The core (maglev/) runs without the service's packages (the ``web`` extra of pyproject.toml): a
teacher's notebook or a CI job can ``pip install maglev-lab`` for the physics, the designs, the engine
and the worksheets' answers. A child Python in which FastAPI, uvicorn, viser, websockets, SQLAlchemy,
the Markdown/MathML renderers and pydantic-settings cannot be imported does all of it; ``serve`` then
says what to install, in one line."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# the web extra's packages (app/ itself is installed with the core: it is one distribution; its imports fail)
WEB = ("fastapi", "starlette", "uvicorn", "viser", "websockets", "sqlalchemy", "latex2mathml", "markdown_it",
       "pydantic_settings", "fastapi_offline")

CHILD = r"""
import importlib.abc, sys
WEB = set(sys.argv[1].split(","))
class NoWeb(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in WEB:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, NoWeb())
import maglev
from maglev.cli import main
res = maglev.simulate("pabst-pid", duration=0.05)
assert res.metrics["samples"] > 0
rep = maglev.design_report(maglev.load_config("pabst-pid"))
assert rep.gains["inner"]["kp"] > 0
from maglev.labs import load_worksheet
ws = load_worksheet(sys.argv[2])
e = ws.expected("equilibrio", "ie")
assert ws.check("equilibrio", "ie", e).correct
assert main(["labs", "check", sys.argv[2]]) == 0
code = main(["serve"])
assert code == 2, code
loaded = sorted(m for m in sys.modules if m.split(".")[0] in WEB)
assert not loaded, loaded
print("CORE-OK")
"""


def test_the_core_needs_no_web_package():
    sheet = ROOT / "labs" / "pabst-1-malha-aberta.md"
    r = subprocess.run([sys.executable, "-c", CHILD, ",".join(WEB), str(sheet)], capture_output=True, text=True,
                       timeout=600, cwd=ROOT)
    assert r.returncode == 0 and "CORE-OK" in r.stdout, r.stdout[-2000:] + r.stderr[-3000:]
    assert "pip install 'maglev-lab[web]'" in r.stderr  # serve's one line
    assert "Traceback" not in r.stderr


def test_pyproject_keeps_the_service_in_its_extra():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    core = {d.split(">")[0].split("=")[0].split("[")[0].split("<")[0].strip().lower() for d in meta["dependencies"]}
    assert core == {"numpy", "scipy", "numba", "control", "cvxpy-base", "clarabel", "pydantic"}
    web = " ".join(meta["optional-dependencies"]["web"])
    for pkg in ("fastapi", "uvicorn", "viser", "websockets", "sqlalchemy", "latex2mathml", "markdown-it-py"):
        assert pkg in web
