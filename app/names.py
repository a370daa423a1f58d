"""Students' display names: one spelling stored, look-alikes told apart.

A name is what the instructor reads beside a student's answers, in ``/instructor`` and the grades' CSV.
The attack run gave two students the "same" name four ways the grid did not flag: a zero-width space
inside it, a double space, a Cyrillic "а" for the Latin "a", and a right-to-left override, which also
turned the short id shown after the name around (``#abc123`` read ``#321cba``).

- :func:`clean_name` (every name the service stores goes through it): control and bidi characters are
  refused (a 422 naming the field, in Portuguese and English, nothing else of the request used);
  invisible format characters (zero-width space/joiners, word joiner, BOM, soft hyphen, ...) removed;
  Unicode NFKC (full-width letters, ligatures, no-break spaces become the plain ones); whitespace runs
  one space, none at either end.
- :func:`name_key`: what "the same name" means in the grid: the cleaned name case-folded, with the
  Cyrillic and Greek letters that look Latin read as Latin. It cleans leniently too (a name stored before
  this existed may hold anything).
- :func:`mixed_scripts`: a word that mixes Latin letters with Cyrillic or Greek ones, flagged in the grid
  (no real name does; a look-alike does).
"""

from __future__ import annotations

import re
import unicodedata

MAX_NAME = 80  #: characters of a cleaned name (NFKC can lengthen one: the check is after it)

# Bidi controls reorder the text after them (also the id the grid prints after the name): refused.
BIDI = frozenset("\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069\u200e\u200f\u061c")
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")

# Letters of other alphabets drawn like Latin ones (Unicode's confusables, the common ones): the grid's
# key reads them as Latin, so "Аna" (Cyrillic А) is "the same name" as "Ana". Display is unchanged.
_LOOKALIKE = str.maketrans({
    # Cyrillic
    "а": "a", "е": "e", "о": "o", "р": "p", "с": "c", "у": "y", "х": "x", "і": "i", "ј": "j", "ѕ": "s",
    "ԁ": "d", "һ": "h", "ԛ": "q", "ԝ": "w", "ӏ": "l", "ё": "ë", "ї": "ï",
    "А": "A", "В": "B", "Е": "E", "К": "K", "М": "M", "Н": "H", "О": "O", "Р": "P", "С": "C", "Т": "T",
    "У": "Y", "Х": "X", "І": "I", "Ј": "J", "Ѕ": "S", "Ԁ": "D", "Ԛ": "Q", "Ԝ": "W", "Ӏ": "I", "Ё": "Ë",
    # Greek
    "ο": "o", "ν": "v", "ι": "i", "κ": "k", "ρ": "p", "α": "a", "τ": "t", "υ": "u",
    "Α": "A", "Β": "B", "Ε": "E", "Ζ": "Z", "Η": "H", "Ι": "I", "Κ": "K", "Μ": "M", "Ν": "N", "Ο": "O",
    "Ρ": "P", "Τ": "T", "Υ": "Y", "Χ": "X",
})


class NameRefused(ValueError):
    """A name the service will not store (its message: Portuguese / English, one line)."""


def _invisible(c: str) -> bool:
    return unicodedata.category(c) == "Cf"  # format characters: zero-width ones, BOM, soft hyphen, tags


def _spaces(v: str) -> str:
    return " ".join(v.split())  # every Unicode whitespace run is one space; none at the ends


def clean_name(v: str) -> str:
    """The one spelling stored for a name a student typed (see the module's text); ValueError to refuse."""
    if _CONTROL.search(v):
        raise NameRefused("o nome não pode ter caracteres de controle (como NUL ou quebra de linha) / "
                         "a name cannot contain control characters (such as NUL or a line break)")
    if any(c in BIDI for c in v):
        raise NameRefused("o nome não pode ter caracteres que invertem a direção do texto (como U+202E);"
                         " digite-o de novo sem copiar e colar / a name cannot contain characters that"
                         " change the text's direction (such as U+202E); type it again without pasting")
    v = _spaces(unicodedata.normalize("NFKC", "".join(c for c in v if not _invisible(c))))
    if not v:
        raise NameRefused("o nome está vazio (só espaços ou caracteres invisíveis) / the name is empty"
                         " (only spaces or invisible characters)")
    if len(v) > MAX_NAME:
        raise NameRefused(f"o nome tem no máximo {MAX_NAME} caracteres / a name is at most {MAX_NAME} characters")
    return v


def name_key(v: str) -> str:
    """Two names with one key are "the same name" for the instructor's grid."""
    v = "".join(c for c in _CONTROL.sub(" ", v) if not _invisible(c))  # bidi controls are Cf too
    return _spaces(unicodedata.normalize("NFKC", v)).translate(_LOOKALIKE).casefold()


def _script(c: str) -> str | None:
    if not c.isalpha():
        return None
    try:
        first = unicodedata.name(c).split(" ", 1)[0]
    except ValueError:
        return None
    return first if first in ("LATIN", "CYRILLIC", "GREEK") else None


def mixed_scripts(v: str) -> bool:
    """Does a word of the name mix Latin letters with Cyrillic or Greek ones?"""
    for word in v.split():
        scripts = {s for s in map(_script, word) if s is not None}
        if "LATIN" in scripts and len(scripts) > 1:
            return True
    return False
