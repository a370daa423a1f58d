"""The view knows the manager only through ViewHost (app/live/view.py): every call a
view makes on its manager is declared there, and the manager has each of them."""

from __future__ import annotations

import inspect
import re

import app.live.view as view_module
from app.live.manager import LabManager
from app.live.view import ViewHost


def test_a_view_asks_its_manager_only_what_view_host_declares():
    asked = set(re.findall(r"self\.manager\.(\w+)", inspect.getsource(view_module)))
    declared = {n for n, v in vars(ViewHost).items() if callable(v) and not n.startswith("_")} | set(ViewHost.__annotations__)
    assert asked and asked <= declared, sorted(asked - declared)
    init = inspect.getsource(LabManager.__init__)
    for name in declared:
        assert hasattr(LabManager, name) or f"self.{name} =" in init, name
