"""Design reports and the paper check: each printed number beside the number our code computes.

A source's printed number "agrees" when our value, rounded to the precision the source printed
(its significant digits), is the printed number. Where it does not, the entry says which one is
right and why, so the lab can show both.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, field
from typing import Any


def printed_value(text: str) -> tuple[float, int]:
    """Parse a number as printed in the sources ("1,5915e-3", "637.14", "4,7772 x 10^8").

    Returns the value and its number of significant digits.
    """
    t = text.strip().replace(" ", "").replace("×", "x")
    t = re.sub(r"x10\^?\{?(-?\d+)\}?", r"e\1", t)
    t = t.replace(",", ".")
    mant = t.split("e")[0].lstrip("+-")
    digits = mant.replace(".", "").lstrip("0")
    return float(t), max(len(digits), 1)


def agrees_to_print(paper: str, computed: float) -> bool:
    """True if ``computed`` rounded to the significant digits of ``paper`` equals the printed value."""
    value, sig = printed_value(paper)
    if computed == 0 or value == 0:
        return computed == value
    exp = math.floor(math.log10(abs(value)))
    scale = 10.0 ** (exp - sig + 1)
    return abs(round(computed / scale) - round(value / scale)) < 0.5


@dataclass(frozen=True)
class PaperEntry:
    """One printed number and ours (immutable: a check of the default parameters is computed once)."""

    quantity: str  #: what it is, with its symbol
    paper: str  #: as printed (text, so its precision is kept)
    computed: float  #: what our code computes from the source's own specification
    agrees: bool  #: equal to the printed precision
    unit: str = ""
    where: str = ""  #: equation, section or table of the source
    note: str = ""  #: when it disagrees: which is right and why
    ratio: float | None = None  #: ours / printed, given for simulated results (a table's cells), else None

    @classmethod
    def check(cls, quantity: str, paper: str, computed: float, unit: str = "", where: str = "", note: str = "",
              ratio: bool = False) -> "PaperEntry":
        """An entry; ``ratio = True`` also keeps ours / printed (for cells of a simulated table)."""
        ok = agrees_to_print(paper, computed)
        value = printed_value(paper)[0]
        return cls(quantity=quantity, paper=paper, computed=float(computed), agrees=ok, unit=unit, where=where,
                   note="" if ok else note, ratio=float(computed) / value if ratio and value != 0 else None)


def _jsonable(value: Any) -> Any:
    if isinstance(value, complex):
        return {"re": float(value.real), "im": float(value.imag)}
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, float) or hasattr(value, "dtype") and getattr(value, "ndim", 1) == 0:
        f = float(value)
        return f if math.isfinite(f) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass
class DesignReport:
    """Gains, closed-loop poles and the paper check of one configuration's controller."""

    architecture: str
    gains: dict[str, Any] = field(default_factory=dict)
    poles: dict[str, list[complex]] = field(default_factory=dict)
    paper_check: list[PaperEntry] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)  #: overshoot, settling time, bandwidth ...
    notes: list[str] = field(default_factory=list)
    realizable: bool = True
    problems: list[str] = field(default_factory=list)

    def to_json(self) -> dict:
        d = asdict(self)
        d["paper_check"] = [asdict(e) for e in self.paper_check]
        return _jsonable(d)
