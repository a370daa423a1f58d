"""The view knows the manager only through ViewHost (app/live/panels/context.py): every call a view or one
of its panels makes on its manager is declared there, and the manager has each of them."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

from app.live.manager import LabManager
from app.live.panels.context import ViewHost

LIVE = Path(__file__).resolve().parent.parent / "app" / "live"


def _asked() -> set[str]:
    """Every ``<x>.manager.<name>`` the view and its panels use (``self.manager``, ``ctx.manager``,
    ``self.ctx.manager``) and every ``manager.<name>`` of a local named ``manager``, read from the syntax tree."""
    asked: set[str] = set()
    for path in [LIVE / "view.py", *sorted((LIVE / "panels").glob("*.py"))]:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.Attribute):
                continue
            owner = node.value
            if (isinstance(owner, ast.Attribute) and owner.attr == "manager") or \
                    (isinstance(owner, ast.Name) and owner.id == "manager"):
                asked.add(node.attr)
    return asked


def test_a_view_asks_its_manager_only_what_view_host_declares():
    asked = _asked()
    declared = {n for n, v in vars(ViewHost).items() if callable(v) and not n.startswith("_")} | set(ViewHost.__annotations__)
    assert {"design_soon", "rebuild_views", "measure_period"} <= asked  # the walk finds the panels' calls
    assert asked <= declared, sorted(asked - declared)
    init = inspect.getsource(LabManager.__init__)
    for name in declared:
        assert hasattr(LabManager, name) or f"self.{name} =" in init, name


def test_the_panels_are_typed_with_view_host():
    """The view and every panel reach the manager through the context, typed ViewHost (not LabManager)."""
    import typing

    from app.live.panels.context import ViewContext
    from app.live.view import LabView

    assert typing.get_type_hints(ViewContext.__init__)["manager"] is ViewHost
    assert typing.get_type_hints(LabView.__init__)["manager"] is ViewHost


def test_the_panels_never_import_the_view():
    """No import circle: a panel imports the context (and other panels), never app/live/view.py."""
    for path in sorted((LIVE / "panels").glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | \
            {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert "app.live.view" not in names and "app.live.manager" not in names, path.name
