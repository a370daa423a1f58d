"""The route's dependencies, typed: ``settings: SettingsDep`` rather than ``settings=Depends(get_app_settings)``,
so a route's signature says what it gets and the editor and the type checker know it. Each reads one thing the
app made at its start (``app.state``); a route reads the app's state through these, not ``request.app.state``.

The live lab is a :class:`LiveLab`: what the routes ask of it, which both :class:`app.live.manager.LabManager`
(the sessions in this process) and :class:`app.live.workers.LabRouter` (in worker processes) provide
(tests/test_deps.py checks both); None when the app runs without the live lab (``create_app(live_lab=False)``).
"""

from __future__ import annotations

from types import ModuleType
from typing import Annotated, Any, Protocol, runtime_checkable

from fastapi import Depends, Request

from app.compute import ComputeQueue
from app.dependencies import get_app_settings, get_engine, get_lab_manager, get_progress
from app.progress import ProgressStore
from app.settings import Settings


@runtime_checkable
class LiveLab(Protocol):
    """The live sessions as the routes use them (a worksheet's answer measured in, or read from, the student's
    own session; its concealed values revealed)."""

    def session_state(self, sid: str) -> dict | None: ...

    def session_measure(self, sid: str, what: str, window, f_min: float = 0.0, wanted: dict | None = None): ...

    def session_reveal(self, sid: str) -> bool: ...

    def stats(self) -> dict: ...


def get_live_lab(request: Request) -> LiveLab | None:
    return get_lab_manager(request)


def get_compute(request: Request) -> ComputeQueue:
    """The queue of the long computations (a law graded, a student's own expected answer: app/compute.py)."""
    return request.app.state.compute


def get_lti(request: Request):
    """The LTI 1.3 service (app/lti/): its platforms and store."""
    return request.app.state.lti


SettingsDep = Annotated[Settings, Depends(get_app_settings)]
ProgressDep = Annotated[ProgressStore, Depends(get_progress)]
LiveLabDep = Annotated[LiveLab | None, Depends(get_live_lab)]
ComputeDep = Annotated[ComputeQueue, Depends(get_compute)]
#: the simulation core: the ``maglev`` package, or a test's stand-in with the same functions
EngineDep = Annotated[ModuleType | Any, Depends(get_engine)]


def _require_teacher(request: Request) -> set[str] | None:
    from app.routes.instructor import require_teacher

    return require_teacher(request)


#: the lab's instructor (None: they see every student) or an LMS course's (the set of its students); 401, 403 or
#: 429 otherwise, as app.routes.instructor.require_teacher says (pt then en where it speaks)
InstructorDep = Annotated[set[str] | None, Depends(_require_teacher)]
