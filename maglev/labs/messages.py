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
import typing
from typing import Any, Iterable

from pydantic import BaseModel

from maglev.texts import LANGS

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
    "pergunta 'passo/ie': answer.desing"); ``("steps", 1, "open")`` -> ("step 'b': open", "etapa 2 'b': open");
    outside the steps, the dotted key.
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
        return (f"step '{sid}'" + (f": {tail}" if tail else ""),
                f"etapa {loc[1] + 1} '{sid}'" + (f": {tail}" if tail else ""))
    name = ".".join(str(p) for p in loc) or "header"
    return name, name if name != "header" else "cabeçalho"


ANSWER_SOURCES = ("design", "paper_check", "simulate", "compute")


def _model_at(root: type[BaseModel], loc: tuple):
    """The pydantic model under ``root`` (the worksheet header's) that holds the last key of ``loc`` (or None)."""
    model = root
    for part in loc[:-1]:
        if isinstance(part, int):
            continue
        f = model.model_fields.get(part) if model is not None else None
        if f is None:
            return None
        nxt = None
        for t in _types(f.annotation):
            if isinstance(t, type) and issubclass(t, BaseModel):
                nxt = t
                break
        if nxt is None:
            return None
        model = nxt
    return model


def _types(ann) -> list:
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


def schema_problem(parsed, e: dict, portuguese: bool, root: type[BaseModel]) -> str:
    """One pydantic error of the worksheet header (validated as ``root``) as one line a teacher reads."""
    loc = clean_loc(e["loc"])
    header = parsed.header
    en_name, pt_name = where_name(header, loc)
    msg = e["msg"].removeprefix("Value error, ")
    t = e["type"]
    if t == "extra_forbidden":
        key = str(loc[-1])
        model = _model_at(root, loc)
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
    if t == "value_error":  # the schema's own refusals carry their Portuguese (schema.Refusal)
        err = (e.get("ctx") or {}).get("error")
        return say(f"{en_name}: {msg}", f"{pt_name}: {getattr(err, 'pt', None) or pt_words(msg)}", portuguese)
    return say(f"{en_name}: {msg}", f"{pt_name}: {pt_words(msg)}", portuguese)


#: pydantic's and maglev.config's English phrases, in Portuguese: a message keeps its English in
#: brackets, these make its Portuguese half Portuguese ("input should be less than or equal to 10")
_PT_WORDS = (
    (r"[Ii]nput should be less than or equal to ", "deve ser menor ou igual a "),
    (r"[Ii]nput should be greater than or equal to ", "deve ser maior ou igual a "),
    (r"[Ii]nput should be less than ", "deve ser menor que "),
    (r"[Ii]nput should be greater than ", "deve ser maior que "),
    (r"[Ii]nput should be a valid number, unable to parse string as a number", "deve ser um número"),
    (r"[Ii]nput should be a finite number", "deve ser um número finito"),
    (r"[Ii]nput should be a valid number", "deve ser um número"),
    (r"[Ii]nput should be a valid integer[^;(]*", "deve ser um número inteiro"),
    (r"[Ii]nput should be a valid boolean[^;(]*", "deve ser true ou false"),
    (r"[Ii]nput should be a valid string", "deve ser um texto entre aspas"),
    (r"[Ii]nput should be a valid list", "deve ser uma lista [ ... ]"),
    (r"[Ii]nput should be a valid dictionary( or instance of \w+)?", "deve ser uma tabela { ... }"),
    (r"[Ii]nput should be a valid datetime[^;(]*", "deve ser data e hora com o fuso (2026-12-20T23:59:00-03:00)"),
    (r"[Ii]nput should be ", "deve ser "),
    (r"List should have at least (\d+) items? after validation, not (\d+)",
     r"a lista precisa de pelo menos \1 item(ns), tem \2"),
    (r"List should have at most (\d+) items? after validation, not (\d+)",
     r"a lista aceita no máximo \1 item(ns), tem \2"),
    (r"String should have at most (\d+) characters?", r"o texto aceita no máximo \1 caracteres"),
    (r"\bunknown field\b", "campo desconhecido"),
    (r"\bmust be a finite number\b", "deve ser um número finito"),
    (r"\(got ", "(recebido "),
    (r"; allowed: (.*?) and ", r"; permitido: \1 e "),
    (r"; allowed: ", "; permitido: "),
)


def pt_words(msg: str) -> str:
    """A message of pydantic or of :mod:`maglev.config` with its stock English phrases in Portuguese."""
    for pat, rep in _PT_WORDS:
        msg = re.sub(pat, rep, msg)
    return msg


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
    at = apostrophe_column(head_lines[hline - 1]) if 0 < hline <= len(head_lines) else None
    if at is not None:  # Portuguese is full of them: 'a bola d'água' ends at "d'"
        tq = "'" * 3
        return f"{path}:{line}: " + say(
            f"the header is not valid TOML: column {at}: an apostrophe closed the text: use {tq}...{tq} or"
            f' double quotes "..." (with LaTeX backslashes, {tq}...{tq})',
            f"o cabeçalho não é TOML válido: coluna {at}: um apóstrofo fechou o texto: use {tq}...{tq} ou aspas"
            f' duplas "..." (com barras invertidas de LaTeX, {tq}...{tq})', portuguese)
    en = pt = None
    for needle, e_txt, p_txt in _TOML_PLAIN:
        if needle.lower() in bare.lower():
            en, pt = e_txt, p_txt
            break
    if en is None:
        en, pt = f"not valid TOML ({bare})", f"TOML inválido ({bare})"
    return f"{path}:{line}: " + say(f"the header is not valid TOML: {en}",
                                    f"o cabeçalho não é TOML válido: {pt}", portuguese)


def apostrophe_column(line: str) -> int | None:
    """The column (1-based) of an apostrophe that closed a single-quoted TOML text too early: a quote
    between two letters (``d'água``) that ends a '...' text. None when the line has no such quote."""
    i, n = 0, len(line)
    while i < n:
        ch = line[i]
        if ch == "#":
            return None
        if line.startswith("'''", i) or line.startswith('"""', i):
            return None  # a multi-line string: an apostrophe is allowed inside
        if ch == '"':
            j = i + 1
            while j < n and line[j] != '"':
                j += 2 if line[j] == "\\" else 1
            i = j + 1
            continue
        if ch == "'":
            j = line.find("'", i + 1)
            if j < 0:
                return None
            if j > i + 1 and line[j - 1].isalpha() and j + 1 < n and line[j + 1].isalpha():
                return j + 1
            i = j + 1
            continue
        i += 1
    return None


#: why an expected answer cannot be computed (maglev/labs/compute), in Portuguese: the usual ones
_ANSWER_PT = (
    (r"the sampled current loop is not stable here \(max \|z\| >= 1\)",
     "a malha de corrente amostrada não é estável aqui (max |z| >= 1)"),
    (r"'([^']*)' not found \(known here: ", r"'\1' não existe (existem aqui: "),
    (r"'([^']*)' is a value, not a section", r"'\1' é um valor, não uma seção"),
    (r"design: '([^']*)' is neither in gains nor in figures of the (\w+) design",
     r"design: '\1' não está nos ganhos nem nas figuras do projeto \2"),
    (r"paper_check: no entry '([^']*)' \(entries: ", r"paper_check: não há a entrada '\1' (entradas: "),
    (r"simulate: unknown statistic '([^']*)'; allowed: ", r"simulate: estatística desconhecida '\1'; permitidas: "),
    (r"unknown signal '([^']*)'; signals of this run: ", r"sinal desconhecido '\1'; sinais desta corrida: "),
    (r"simulate: the window (.*) holds no samples of a (.*) s run",
     r"simulate: a janela \1 não tem amostras de uma corrida de \2 s"),
    (r"compute: unknown computation '([^']*)'; registered: ", r"compute: cálculo desconhecido '\1'; registrados: "),
    (r"the computed value is (.*) \(not finite\): the configuration does not give this quantity",
     r"o valor calculado é \1 (não finito): a configuração não dá esta grandeza"),
    (r"the computed value is empty \(null\): the configuration does not give this quantity",
     "o valor calculado é vazio (null): a configuração não dá esta grandeza"),
    (r"args\.(\w+) = '([^']*)': '([^']*)' is not a setting of the configuration",
     r"args.\1 = '\2': '\3' não é um ajuste da configuração"),
    (r"this computation needs the Pabst plant \(plant\.model = 'pabst'\), not '([^']*)'",
     r"este cálculo precisa da planta de Pabst (plant.model = 'pabst'), não '\1'"),
    (r"the loop must be unstable at f_lo = (\S+) Hz and stable at f_hi = (\S+) Hz",
     r"a malha deve ser instável em f_lo = \1 Hz e estável em f_hi = \2 Hz"),
    (r"the sphere never touches the coil nor leaves the range in this run",
     "a esfera não toca a bobina nem sai da faixa nesta corrida"),
    (r"the response has not settled in the window (\[[^\]]*\]) s", r"a resposta não acomodou na janela \1 s"),
    (r"the answer gives '([^']*)', which is not a choice id \(", r"a resposta dá '\1', que não é o id de uma alternativa ("),
    (r"a (\w+) question needs a number; the answer gives ", r"uma pergunta \1 precisa de um número; a resposta dá "),
    (r"pick = '(\w+)' needs exactly one true option; the values are ",
     r"pick = '\1' precisa de exatamente uma alternativa verdadeira; os valores são "),
    (r"pick = '(\w+)': options '([^']*)' and '([^']*)' tie at ", r"pick = '\1': as alternativas '\2' e '\3' empatam em "),
    (r"no (\w+) loop in this design", r"não há malha \1 neste projeto"),
)


def answer_pt(msg: str) -> str:
    """Why an expected answer cannot be computed, in Portuguese where the reason is a usual one."""
    for pat, rep in _ANSWER_PT:
        msg = re.sub(pat, rep, msg)
    return pt_words(msg)
