"""Signals as CSV or JSON: one format for the REST API and a live session's export."""

from __future__ import annotations

import io
import json
import math
from typing import Any, Iterable

import numpy as np

from maglev.jsonable import jsonable  # noqa: F401 (the exports' cleaner, imported from here by the app)


def finite_list(a: np.ndarray) -> list[float | None]:
    """Floats for JSON; a non-finite sample becomes null (never NaN in JSON)."""
    arr = np.asarray(a, dtype=float)
    out = arr.tolist()
    if not np.all(np.isfinite(arr)):
        out = [v if math.isfinite(v) else None for v in out]
    return out


def signals_csv(signals: dict[str, np.ndarray], names: Iterable[str] | None = None,
                units: dict[str, str] | None = None, lang: str = "en", comments: Iterable[str] = ()) -> str:
    """Leading ``# `` comment lines, a header of ``name [unit]``, then one row per sample (``%.9g``).

    ``lang = "pt"`` writes as a pt-BR spreadsheet reads: ``;`` between fields and a decimal comma;
    English uses ``,`` and a decimal point.
    """
    names = list(names or signals.keys())
    units = units or {}
    sep = ";" if lang == "pt" else ","
    buf = io.StringIO()
    for line in comments:
        buf.write("# " + line.replace("\n", " ") + "\n")
    buf.write(sep.join(f"{n} [{units[n]}]" if units.get(n) else n for n in names) + "\n")
    if names:
        cols = np.column_stack([np.asarray(signals[n], dtype=float) for n in names])
        if lang == "pt":
            body = io.StringIO()
            np.savetxt(body, cols, fmt="%.9g", delimiter=sep)
            buf.write(body.getvalue().replace(".", ","))
        else:
            np.savetxt(buf, cols, fmt="%.9g", delimiter=sep)
    return buf.getvalue()


def signals_json(signals: dict[str, np.ndarray], names: Iterable[str] | None = None, **extra: Any) -> str:
    names = list(names or signals.keys())
    doc = dict(extra)
    doc["signals"] = {n: finite_list(signals[n]) for n in names}
    return json.dumps(jsonable(doc))
