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

from maglev.jsonable import jsonable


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


#: a text of the paper check: one string that reads the same in both languages (symbols, equations), or
#: ``(English, pt-BR)``
Text = str | tuple[str, str]

_WHERE_PT = (("section ", "seção "), ("Figure ", "Figura "), ("Figures ", "Figuras "), ("Table ", "Tabela "),
             ("Theorem ", "Teorema "), (" vs ", " × "))


def _both(text: Text) -> tuple[str, str]:
    return (text, text) if isinstance(text, str) else text


def where_pt(where: str) -> str:
    """A source location in pt-BR ("section 3.2.1" -> "seção 3.2.1", "Figure 14" -> "Figura 14")."""
    for en, pt in _WHERE_PT:
        where = where.replace(en, pt)
    return where


def pt_number(x: float, spec: str) -> str:
    """``format(x, spec)`` with the decimal comma of pt-BR (for a number inside a Portuguese note)."""
    return format(x, spec).replace(".", ",")


@dataclass(frozen=True)
class PaperEntry:
    """One printed number and ours (immutable: a check of the default parameters is computed once).

    Its texts are kept in English (``quantity`` is also the name a worksheet's answer gives it) and in
    pt-BR (``*_pt``); :meth:`text` picks one.
    """

    quantity: str  #: what it is, with its symbol
    paper: str  #: as printed (text, so its precision is kept)
    computed: float  #: what our code computes from the source's own specification
    agrees: bool  #: equal to the printed precision
    unit: str = ""
    where: str = ""  #: equation, section or table of the source
    note: str = ""  #: when it disagrees: which is right and why
    ratio: float | None = None  #: ours / printed, given for simulated results (a table's cells), else None
    quantity_pt: str = ""
    where_pt: str = ""
    note_pt: str = ""

    @classmethod
    def check(cls, quantity: Text, paper: str, computed: float, unit: str = "", where: Text = "", note: Text = "",
              ratio: bool = False) -> "PaperEntry":
        """An entry; ``ratio = True`` also keeps ours / printed (for cells of a simulated table)."""
        ok = agrees_to_print(paper, computed)
        value = printed_value(paper)[0]
        return cls.make(quantity, paper, float(computed), ok, unit, where, "" if ok else note,
                        float(computed) / value if ratio and value != 0 else None)

    @classmethod
    def make(cls, quantity: Text, paper: str, computed: float, agrees: bool, unit: str = "", where: Text = "",
             note: Text = "", ratio: float | None = None) -> "PaperEntry":
        """An entry whose agreement is decided by the caller (a condition, not a printed number)."""
        (q, q_pt), (w, w_pt), (n, n_pt) = _both(quantity), _both(where), _both(note)
        return cls(quantity=q, paper=paper, computed=computed, agrees=agrees, unit=unit, where=w, note=n,
                   ratio=ratio, quantity_pt=q_pt, where_pt=where_pt(w) if w_pt == w else w_pt, note_pt=n_pt)

    def text(self, name: str, lang: str = "pt") -> str:
        """``quantity``, ``where`` or ``note`` in ``lang``."""
        return getattr(self, f"{name}_pt") if lang == "pt" else getattr(self, name)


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
    problems_pt: list[str] = field(default_factory=list)  #: the same lines in Portuguese, in order

    def problem(self, en: str, pt: str) -> None:
        """A problem of this design, in English and in Portuguese (the lab shows the student's language)."""
        self.problems.append(en)
        self.problems_pt.append(pt)

    def to_json(self) -> dict:
        d = asdict(self)
        d["paper_check"] = [asdict(e) for e in self.paper_check]
        return jsonable(d)
