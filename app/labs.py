"""The labs folder of this service and its worksheets: one :class:`~maglev.labs.LabLibrary` per folder and
process (it reloads changed files), and the compute jobs that grade against it in the bounded queue
(:mod:`app.compute`). The routes (:mod:`app.routes.worksheets`, :mod:`app.routes.instructor`) and the
compute processes read the worksheets here, so that none of them imports another's routes.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any


def labs_folder(settings) -> Path | None:
    if settings.labs is not None:
        p = Path(settings.labs)
        return p if p.is_dir() else None
    p = Path.cwd() / "labs"
    return p if p.is_dir() else None


_LIBS: dict[str, Any] = {}
_LIBS_LOCK = threading.Lock()


def library(settings):
    """The worksheets of the labs folder (one LabLibrary per folder and process; it reloads changed files)."""
    folder = labs_folder(settings)
    if folder is None:
        return None
    key = str(Path(folder).resolve())
    with _LIBS_LOCK:
        lib = _LIBS.get(key)
        if lib is None:
            from maglev.labs import LabLibrary

            lib = _LIBS[key] = LabLibrary(folder)
    return lib


def warm(settings) -> None:
    """Load the worksheets (their answers are computed by the engine: seconds) before the first student."""
    lib = library(settings)
    if lib is not None:
        threading.Thread(target=lib.refresh, name="worksheets-warm", daemon=True).start()


def get_worksheet(settings, ws_id: str):
    lib = library(settings)
    if lib is None:
        return None
    try:
        return lib.get(ws_id)
    except KeyError:
        pass
    for ws in lib.list():  # also by file name (the landing page links files)
        if ws.path.stem == ws_id:
            return ws
    return None


def grade_job(folder: str, ws_id: str, step: str, question: str, law: str, lang: str, attempt: int,
              student: str | None = None):
    """Entry point in a compute process: a controller question's law run and graded (a Feedback).

    A law is compiled (~0.1-0.3 s) and run (the question's duration, <= 5 s simulated): a student's
    submission costs what a ``POST /api/simulate`` does, so it waits in the same bounded, niced queue
    and never in the public process's threads beside the live lab.
    """
    from app.settings import Settings

    ws = library(Settings(labs=folder)).get(ws_id)  # the student's own plant where the worksheet varies it
    return ws.check(step, question, law, lang=lang, attempt=attempt, values=ws.values_for(student))


def expected_job(folder: str, ws_id: str, step: str, question: str, extra: dict, values: dict) -> Any:
    """Entry point in a compute process: a question's expected answer for a student's own values (a
    worksheet's ``vary``) and chosen settings (its ``own``): a run of the engine for a ``simulate`` answer,
    which a student could ask for again and again by moving the setting, so in the bounded queue too."""
    from app.settings import Settings

    return library(Settings(labs=folder)).get(ws_id).expected(step, question, extra, values)
