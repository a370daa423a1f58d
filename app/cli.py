"""The service's subcommands of ``maglev-lab``: ``serve``, ``lti rotate-key``, ``backup``.

The core's CLI (:mod:`maglev.cli`) imports nothing of ``app``: it finds these through the entry-point group
``maglev_lab.commands`` of pyproject.toml, each entry a function that adds its subparser to the
``add_subparsers()`` action it is given. This module imports no web package at its top, so the core's CLI can
list the commands on a machine without the ``web`` extra; running one there prints one line naming the
extra (:func:`_needs_web`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

#: the top-level modules of pyproject.toml's "web" extra
WEB_PACKAGES = frozenset({"fastapi", "starlette", "uvicorn", "viser", "websockets", "sqlalchemy", "latex2mathml",
                          "markdown_it", "pydantic_settings", "fastapi_offline", "pylti1p3", "prometheus_client",
                          "jinja2"})


def _needs_web(command: str, exc: ModuleNotFoundError) -> int:
    """The core installed alone: the service is the "web" extra. Another missing module is a real error."""
    if (exc.name or "").split(".")[0] not in WEB_PACKAGES:
        raise exc
    print(f"{command}: the live lab needs the service's packages ({exc.name} is not installed): "
          "pip install 'maglev-lab[web]'", file=sys.stderr)
    return 2


# -- serve -------------------------------------------------------------------------------------------------
def serve_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``maglev-lab serve`` and of ``python -m app.server`` (one list for both)."""
    p.add_argument("--host", default=None)
    p.add_argument("--port", type=int, default=None)
    p.add_argument("--labs", default=None, help="folder of lab worksheets")
    return p


def cmd_serve(args) -> int:
    try:  # the web packages are imported here, not at the module's top (see the docstring)
        from app.server import serve
    except ModuleNotFoundError as exc:
        return _needs_web("serve", exc)
    serve(host=args.host, port=args.port, labs=args.labs)
    return 0


def add_serve(sub) -> None:
    serve_arguments(sub.add_parser("serve", help="serve the live lab")).set_defaults(func=cmd_serve)


# -- lti ---------------------------------------------------------------------------------------------------
def cmd_lti(args) -> int:
    """``lti rotate-key``: a new active key for the tool; the previous one stays on /lti/jwks for a week."""
    try:
        from app.lti.keys import ToolKeys
        from app.lti.store import RETIRED_KEPT, LtiStore
        from app.progress import make_engine
        from app.settings import Settings
    except ModuleNotFoundError as exc:
        return _needs_web("lti", exc)

    url = args.database or Settings().database_url
    keys = ToolKeys(LtiStore(make_engine(url)))
    old = keys.active().kid
    new = keys.rotate().kid
    print(f"new active key {new}; {old} retired, still published {RETIRED_KEPT / 86400:.0f} days."
          " A running lab reads it at its next start.")
    return 0


def add_lti(sub) -> None:
    p = sub.add_parser("lti", help="the LTI 1.3 tool's keys (docs/lms.md)")
    lti = p.add_subparsers(dest="lti_command", required=True)
    q = lti.add_parser("rotate-key", help="a new signing key; the old one stays published a week")
    q.add_argument("--database", default=None, help="the progress database URL (default: MAGLEV_DATABASE_URL)")
    p.set_defaults(func=cmd_lti)


# -- backup ------------------------------------------------------------------------------------------------
def cmd_backup(args) -> int:
    """``backup DIR``: the database (SQLite's online backup), its key and the answer spool, while serving."""
    try:
        from app.backup import BackupError, backup
        from app.settings import Settings
    except ModuleNotFoundError as exc:
        return _needs_web("backup", exc)

    settings = Settings()
    try:
        written = backup(args.database or settings.database_url, Path(args.dest), settings.answer_spool)
    except (BackupError, OSError) as exc:
        print(f"maglev-lab backup: {exc}", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    return 0


def add_backup(sub) -> None:
    p = sub.add_parser("backup", help="copy the answers database, its key and the answer spool into a folder"
                       " (while the lab runs; docs/deploy.md)")
    p.add_argument("dest", help="folder for the copies (made if missing)")
    p.add_argument("--database", default=None, help="the progress database URL (default: MAGLEV_DATABASE_URL)")
    p.set_defaults(func=cmd_backup)


def main(argv: list[str] | None = None) -> int:
    """``maglev-lab`` with the service's commands added here, not found through installed metadata: what the
    image runs (its code is on PYTHONPATH, not pip-installed, so no entry point is registered there)."""
    from maglev.cli import main as core_main

    return core_main(argv, extra=(add_serve, add_lti, add_backup))


if __name__ == "__main__":
    sys.exit(main())
