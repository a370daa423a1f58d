"""Every table of texts a student or an instructor reads has one shape: ``key -> (pt-BR, English)``.

>>> T = Texts({"hello": ("Olá, {name}", "Hello, {name}")})
>>> T("hello", "pt", name="Ana")
'Olá, Ana'
>>> T.of("en")["hello"]
'Hello, {name}'

A value is a pair of strings (``str.format`` fields allowed) or of lists of strings (one item each, as
the bands of a feedback message). Portuguese comes first: the classrooms this lab is made for.
"""

from __future__ import annotations

from typing import Any

LANGS = ("pt", "en")


class Texts(dict):
    """A translation table: a ``dict`` of ``key -> (pt, en)``, checked when made (both languages, the same
    kind of value), read by ``table(key, lang, **fields)`` or, one language at once, ``table.of(lang)``."""

    def __init__(self, table: dict[str, tuple[Any, Any]]):
        for key, pair in table.items():
            if not (isinstance(pair, tuple) and len(pair) == 2 and type(pair[0]) is type(pair[1]) and all(pair)):
                raise ValueError(f"texts: '{key}' needs a (pt, en) pair of the same kind, both given: {pair!r}")
            if isinstance(pair[0], list) and len(pair[0]) != len(pair[1]):
                raise ValueError(f"texts: '{key}' has {len(pair[0])} items in pt but {len(pair[1])} in en")
        super().__init__(table)

    def __call__(self, key: str, lang: str = "pt", **fields) -> Any:
        """The text of ``key`` in ``lang`` ("en", else pt-BR), its ``{fields}`` filled when given."""
        text = self[key][1 if lang == "en" else 0]
        return text.format(**fields) if fields else text

    def of(self, lang: str) -> dict[str, Any]:
        """Every text in one language, ``{key: text}`` (for a page that reads many)."""
        i = 1 if lang == "en" else 0
        return {k: v[i] for k, v in self.items()}
