"""The core (maglev/) runs without the service's packages (the ``web`` extra of pyproject.toml): a
teacher's notebook or a CI job can ``pip install maglev-lab`` for the physics, the designs, the engine
and the worksheets' answers. A child Python in which FastAPI, uvicorn, viser, websockets, SQLAlchemy,
the Markdown/MathML renderers and pydantic-settings cannot be imported does all of it; ``serve`` then
says what to install, in one line: through the service's own command (``app.cli``, registered by the
entry-point group ``maglev_lab.commands``) and where no package registers it (the core's stand-in)."""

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
import maglev, tomllib
from importlib.metadata import EntryPoint
import maglev.cli as cli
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
code = main(["serve"])  # no command registered (cli.entry_points as installed may predate the group): stand-in
assert code == 2, code
table = tomllib.load(open("pyproject.toml", "rb"))["project"]["entry-points"][cli.COMMANDS_GROUP]
cli.entry_points = lambda group: [EntryPoint(n, v, group) for n, v in table.items()] if group == cli.COMMANDS_GROUP else []
code = main(["serve", "--port", "8123"])  # app.cli's serve: its import of app.server fails on the web packages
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


def test_the_service_registers_its_commands_by_entry_point(monkeypatch):
    """``serve``, ``lti``, ``backup`` come from pyproject.toml's ``maglev_lab.commands`` (app/cli.py); the core
    names none of app's modules. ``serve --host --port --labs`` keeps its options, shared with ``python -m
    app.server``."""
    import maglev.cli as cli
    from importlib.metadata import EntryPoint

    import app.cli

    table = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["entry-points"]
    eps = [EntryPoint(n, v, cli.COMMANDS_GROUP) for n, v in table[cli.COMMANDS_GROUP].items()]
    monkeypatch.setattr(cli, "entry_points", lambda group: eps if group == cli.COMMANDS_GROUP else [])
    ap = cli.build_parser()
    args = ap.parse_args(["serve", "--host", "0.0.0.0", "--port", "8123", "--labs", "some/labs"])
    assert (args.func, args.host, args.port, args.labs) == (app.cli.cmd_serve, "0.0.0.0", 8123, "some/labs")
    assert ap.parse_args(["lti", "rotate-key"]).func is app.cli.cmd_lti
    assert ap.parse_args(["backup", "dest", "--database", "sqlite://"]).func is app.cli.cmd_backup
    assert set(cli.EXTRA_COMMANDS) == set(table[cli.COMMANDS_GROUP])
    assert set(WEB) <= app.cli.WEB_PACKAGES


def test_without_the_service_its_commands_say_what_to_install(monkeypatch, capsys):
    import maglev.cli as cli

    monkeypatch.setattr(cli, "entry_points", lambda group: [])
    for argv in (["serve", "--host", "h", "--port", "1"], ["lti", "rotate-key"], ["backup", "d"]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "pip install 'maglev-lab[web]'" in err[0], err
