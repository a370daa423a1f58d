"""Lab worksheets: Markdown files with a TOML header whose answers are computed by the engine.

The API the web service builds on (see ``docs/authoring.md`` for the file format)::

    from maglev import labs
    lib = labs.LabLibrary("labs")            # a folder; refresh() reloads changed files only
    ws = lib.get("pabst-1-open-loop")        # a Worksheet (both languages)
    page = ws.to_json("pt")                  # texts (Markdown + LaTeX segments), steps, questions, controls
    fb = ws.check("unstable", "time", "0,12", lang="pt", attempt=1)   # Feedback
    fb.to_json()                             # correct, relative_error, direction, message, hint ...
    ws.reproduce("unstable")                 # a source figure/table computed by the engine
    ws.config("unstable")                    # the step's reference maglev.Config (for a live session)

Authoring: :func:`labs_check` and :func:`labs_new` (the ``maglev-lab labs`` commands).
"""

from maglev.labs.authoring import check_worksheets, labs_check, labs_new
from maglev.labs.compute import COMPUTATIONS, REPRODUCTIONS, AnswerError, clear_caches
from maglev.labs.core import (Feedback, LabLibrary, Worksheet, folder_signature, load_worksheet, math_segments,
                              parse_number)
from maglev.labs.schema import LabError

__all__ = ["COMPUTATIONS", "REPRODUCTIONS", "AnswerError", "Feedback", "LabError", "LabLibrary", "Worksheet",
           "check_worksheets", "clear_caches", "folder_signature", "labs_check", "labs_new", "load_worksheet",
           "math_segments", "parse_number"]
