"""``labs check`` messages a teacher reads: one line per mistake, named by step and question, with
"did you mean" for keys, readouts, computations and answer sources, in Portuguese where the worksheet is.

A worksheet is *Portuguese* when its header gives a text in Portuguese (``title.pt``, ``prompt.pt``...;
every shipped worksheet does): its messages then read ``<português> [en: <English>]`` on one line, the
Portuguese first for a Brazilian teacher, the English kept for a colleague (and for search). A worksheet
with no ``.pt`` text gets the English alone.
"""

from __future__ import annotations

import difflib
import re
from typing import Any, Iterable

_PT_RE = re.compile(r"(?m)^\s*[\w.\"-]*\.pt\s*=|\bpt\s*=")


def is_portuguese(header_or_text: Any) -> bool:
    """Does the worksheet (its header dictionary, or its raw text) write in Portuguese?"""
    if isinstance(header_or_text, str):
        return bool(_PT_RE.search(header_or_text))
    if isinstance(header_or_text, dict):
        title = header_or_text.get("title")
        if isinstance(title, dict) and "pt" in title:
            return True
        return any(isinstance(s, dict) and isinstance(s.get("title"), dict) and "pt" in s["title"]
                   for s in header_or_text.get("steps", []) or [])
    return False


def say(en: str, pt: str, portuguese: bool) -> str:
    """One line in the worksheet's language: ``pt [en: en]`` for a Portuguese worksheet, else ``en``."""
    return f"{pt} [en: {en}]" if portuguese else en


def did_you_mean(word: Any, choices: Iterable[str], show_all: int = 40) -> tuple[str, str]:
    """The (English, Portuguese) tails of a message about an unknown ``word`` among ``choices``:
    ``; did you mean 'x'?`` for a close choice (``difflib``; case and '_' slips too: 'Pex' -> 'P_ex'),
    else ``; valid: a, b, c``."""
    choices = sorted(dict.fromkeys(str(c) for c in choices))
    word = str(word)
    close = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    if not close:
        norm = {c.lower().replace("_", "").replace("-", ""): c for c in choices}
        key = word.lower().replace("_", "").replace("-", "")
        hit = norm.get(key) or next(iter(difflib.get_close_matches(key, list(norm), n=1, cutoff=0.6)), None)
        close = [norm.get(hit, hit)] if hit else []
    if close:
        return f"; did you mean '{close[0]}'?", f"; você quis dizer '{close[0]}'?"
    shown = ", ".join(choices[:show_all]) + (", ..." if len(choices) > show_all else "")
    return f"; valid: {shown}", f"; válidos: {shown}"


def where_name(header: dict, loc: tuple) -> tuple[str, str]:
    """A location as a teacher names it: ``question 'step/q': answer.desing`` / ``pergunta 'step/q': ...``.

    ``("steps", 0, "questions", 1, "answer", "desing")`` -> ("question 'passo/ie': answer.desing",
    "pergunta 'passo/ie': answer.desing"); outside the steps, the dotted key.
    """
    loc = tuple(loc)
    steps = header.get("steps") if isinstance(header, dict) else None
    if len(loc) >= 2 and loc[0] == "steps" and isinstance(loc[1], int) and isinstance(steps, list) and loc[1] < len(steps):
        s = steps[loc[1]] if isinstance(steps[loc[1]], dict) else {}
        sid = s.get("id", f"#{loc[1] + 1}")
        rest = loc[2:]
        qs = s.get("questions")
        if len(rest) >= 2 and rest[0] == "questions" and isinstance(rest[1], int) and isinstance(qs, list) and rest[1] < len(qs):
            q = qs[rest[1]] if isinstance(qs[rest[1]], dict) else {}
            qid = q.get("id", f"#{rest[1] + 1}")
            tail = ".".join(str(p) for p in rest[2:])
            return (f"question '{sid}/{qid}'" + (f": {tail}" if tail else ""),
                    f"pergunta '{sid}/{qid}'" + (f": {tail}" if tail else ""))
        tail = ".".join(str(p) for p in rest)
        return f"step '{sid}'" + (f": {tail}" if tail else ""), f"passo '{sid}'" + (f": {tail}" if tail else "")
    name = ".".join(str(p) for p in loc) or "header"
    return name, name if name != "header" else "cabeçalho"


ANSWER_SOURCES = ("design", "paper_check", "simulate", "compute")


def _model_at(loc: tuple):
    """The pydantic model of the worksheet schema that holds the last key of ``loc`` (or None)."""
    from maglev.labs import schema as S

    model = S.Header
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        f = model.model_fields.get(part) if model is not None else None
        if f is None:
            return None
        nxt = None
        for t in _types(f.annotation):
            if isinstance(t, type) and issubclass(t, S._M):
                nxt = t
                break
        if nxt is None:
            return None
        model = nxt
    return model


def _types(ann) -> list:
    import typing

    args = typing.get_args(ann)
    if not args:
        return [ann]
    out = []
    for a in args:
        out += _types(a)
    return out


_TAG_RE = re.compile(r"^(function-.*|constrained-.*|str|int|float|bool|[A-Z]\w*|.*\[.*)$")


def clean_loc(loc) -> tuple:
    """A pydantic error location without validator and union-member tags (``function-after[...]``,
    ``constrained-str``, ``Text``): the keys of the file only."""
    return tuple(p for p in loc if not (isinstance(p, str) and _TAG_RE.match(p)))


def schema_problem(parsed, e: dict, portuguese: bool) -> str:
    """One pydantic error of the worksheet header as one line a teacher reads."""
    from maglev.labs.schema import LANGS

    loc = clean_loc(e["loc"])
    header = parsed.header
    en_name, pt_name = where_name(header, loc)
    msg = e["msg"].removeprefix("Value error, ")
    t = e["type"]
    if t == "extra_forbidden":
        key = str(loc[-1])
        model = _model_at(loc)
        fields = [k for k in (model.model_fields if model is not None else {})]
        ctx_en, ctx_pt = where_name(header, loc[:-1])
        if model is not None and model.__name__ == "AnswerSpec" and key not in fields:
            close = difflib.get_close_matches(key, ANSWER_SOURCES, n=1, cutoff=0.6)
            tail_en = (f"; did you mean '{close[0]}'?" if close else "")
            tail_pt = (f"; você quis dizer '{close[0]}'?" if close else "")
            if not close:
                en, pt = did_you_mean(key, fields)
                tail_en, tail_pt = en, pt
            return say(f"{ctx_en}: '{key}' is not a field of an answer{tail_en} (an answer names one source:"
                       f" {', '.join(ANSWER_SOURCES)})",
                       f"{ctx_pt}: '{key}' não é um campo de resposta{tail_pt} (a resposta diz uma fonte:"
                       f" {', '.join(ANSWER_SOURCES)})", portuguese)
        if key in LANGS or model is None:
            tail_en = tail_pt = ""
        else:
            tail_en, tail_pt = did_you_mean(key, fields)
        where_en = f"{ctx_en}: " if loc[:-1] else ""
        where_pt = f"{ctx_pt}: " if loc[:-1] else ""
        return say(f"{where_en}unknown field '{key}'{tail_en}", f"{where_pt}campo desconhecido '{key}'{tail_pt}",
                   portuguese)
    if t == "missing":
        if loc and loc[-1] in LANGS:
            return say(f"{en_name}: missing (a translation: every text needs .pt and .en)",
                       f"{pt_name}: falta (uma tradução: todo texto precisa de .pt e .en)", portuguese)
        return say(f"{en_name}: missing", f"{pt_name}: falta este campo", portuguese)
    if t == "literal_error":
        expected = re.findall(r"'([^']*)'", e.get("ctx", {}).get("expected", ""))
        got = e.get("input")
        en, pt = did_you_mean(got, expected) if isinstance(got, str) else ("", "")
        opts = ", ".join(expected)
        return say(f"{en_name}: '{got}' is not one of {opts}{en if 'did you' in en else ''}",
                   f"{pt_name}: '{got}' não é um de {opts}{pt if 'quis dizer' in pt else ''}", portuguese)
    if t == "string_too_short":
        return say(f"{en_name}: is empty", f"{pt_name}: está vazio", portuguese)
    if t == "string_pattern_mismatch":
        return say(f"{en_name}: '{e.get('input')}': use lower-case letters, digits, '-' and '_' (e.g. meu-passo)",
                   f"{pt_name}: '{e.get('input')}': use letras minúsculas, números, '-' e '_' (ex.: meu-passo)",
                   portuguese)
    return say(f"{en_name}: {msg}", f"{pt_name}: {msg}", portuguese)


_TOML_PLAIN = (
    ("Illegal character '\\n'", "a text (between quotes) is not closed on its line",
     "um texto (entre aspas) não foi fechado na sua linha"),
    ("Unterminated string", "a text (between quotes) is not closed",
     "um texto (entre aspas) não foi fechado"),
    ("Cannot overwrite a value", "a key is given twice", "uma chave aparece duas vezes"),
    ("Cannot declare", "a table or key is given twice", "uma tabela ou chave aparece duas vezes"),
    ("escape", "a backslash in double quotes is a TOML code (LaTeX: write the text in single quotes"
     " '...' or '''...''')", "uma barra invertida entre aspas duplas é um código do TOML (LaTeX: escreva o"
     " texto entre aspas simples '...' ou '''...''')"),
    ("Invalid value", "the value after '=' is not a number, a text in quotes, true/false, [a list] or { a table }",
     "o valor depois do '=' não é um número, um texto entre aspas, true/false, [uma lista] ou { uma tabela }"),
    ("Expected '=' after a key", "a key without '= value' (or a space inside a key: quote it, \"a b\")",
     "uma chave sem '= valor' (ou um espaço dentro da chave: use aspas, \"a b\")"),
    ("Invalid statement", "this line is not 'key = value' nor a [table]",
     "esta linha não é 'chave = valor' nem uma [tabela]"),
    ("Unclosed array", "a list '[' is not closed by ']'", "uma lista '[' não foi fechada por ']'"),
    ("Unclosed inline table", "a table '{' is not closed by '}' on its line",
     "uma tabela '{' não foi fechada por '}' na sua linha"),
)


def toml_problem(path: str, head_lines: list[str], exc: Exception, portuguese: bool) -> str:
    """A TOML syntax error at one file line, in plain words (the parser's own text as a last resort)."""
    msg = str(exc)
    m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
    hline = int(m.group(1)) if m else 1
    col = int(m.group(2)) if m else 1
    bare = re.sub(r"\s*\(at (line \d+, column \d+|end of document)\)", "", msg)
    # the parser reports an unclosed string at the start of the next line: name the line the string is on
    if hline > 1 and col == 1 and "\\n" in bare and hline - 2 < len(head_lines):
        hline -= 1
    line = hline + 1  # the header starts on the file's line 2
    en = pt = None
    for needle, e_txt, p_txt in _TOML_PLAIN:
        if needle.lower() in bare.lower():
            en, pt = e_txt, p_txt
            break
    if en is None:
        en, pt = f"not valid TOML ({bare})", f"TOML inválido ({bare})"
    return f"{path}:{line}: " + say(f"the header is not valid TOML: {en}",
                                    f"o cabeçalho não é TOML válido: {pt}", portuguese)
