"""What ``labs check`` points out about a worksheet's teaching, without failing it: answers a student
obtains without the work.

* :func:`prediction_warnings`: a prediction (``predicts = "qid"``) whose expected value the measurement's
  tolerance accepts (the student types the prediction again and is marked right: pabst-4 ``espectro`` took
  the predicted 425 Hz against the 416,7 Hz measured), and questions that read as predictions but name no
  measurement;
* :func:`shown_warnings`: a number shown before a question (the texts, earlier questions' prompts, hints,
  explanations and choice labels, the question's own prompt) that equals its expected answer within its
  tolerance;
* :func:`design_route_warnings`: a question whose answer ``POST /api/design`` returns for the question's
  configuration (the design report and its paper check), and whether a student is kept from it there.

Every message is in the worksheet's language (``pt [en: en]`` on a Portuguese one: :func:`~maglev.labs.messages.say`).
"""

from __future__ import annotations

import json
import math
import re
from typing import Any, Iterator

from maglev.config import ConfigError, load_config
from maglev.jsonable import jsonable
from maglev.labs.compute.sources import cached_design
from maglev.labs.messages import is_portuguese, say


# ------------------------------------------------------------------------------------------
# numbers as a student reads them
# ------------------------------------------------------------------------------------------
_PREFIX = {"": 1.0, "k": 1e3, "M": 1e6, "G": 1e9, "m": 1e-3, "µ": 1e-6, "μ": 1e-6, "u": 1e-6, "n": 1e-9}
#: units a number may carry in a text (with a prefix of _PREFIX): another one than the question's makes the
#: number another quantity (0,02 m is no answer in Hz)
_UNITS = ("Hz", "s", "A", "V", "m", "g", "N", "W", "H", "Ω", "ohm", "%", "dB", "rad", "rad/s", "V/A", "A/s",
          "V/s", "m/s", "m/s²", "m/s^2", "min", "h", "J", "T", "F", "bit", "bits", "amostras", "samples", "°",
          "graus", "degrees", "ms", "mm", "mA", "mV", "kHz", "µs", "μs")
# a number: digits with separators (1.364,5 / 1,364.5 / 0,170 / 2{,}5237 / 1\,364), a power of ten after it
_NUM = re.compile(r"(?<![\w^_{.\-/\\])([-−]?)(\d+(?:(?:[.,]|\{,\}|\{\.\})\d+)*)"
                  r"(?:\s*(?:\\times|×|\\cdot|·)\s*10\s*\^?\s*\{?\s*([-−⁻]?[\d⁰¹²³⁴⁵⁶⁷⁸⁹]+)\s*\}?)?")
_SUP = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻−", "0123456789--")
_UNIT_AFTER = re.compile(r"(?:\s|\$|\\[,;: ]|~|\u00a0|\u202f)*(?:\\(?:mathrm|text|rm|,)\s*\{\s*([^}]*?)\s*\}"
                         r"|([A-Za-zµμΩ°%][A-Za-z0-9µμΩ°/²^]*))")
#: the rest of a list of numbers whose unit comes after the last one ("0,035, 0,19 e 0,11 mm", "20 to 60 mm")
_LIST_TAIL = re.compile(r"(?:\s*(?:,|;|\be\b|\band\b|\bou\b|\bor\b|\ba\b|\bto\b|–|-)\s*[-−]?\d+(?:(?:[.,]|\{,\})\d+)*)+")
#: a number that names something (an equation, a figure, a section, a step): never a value
_NAMING = re.compile(r"(?<!\w)(?:eqs?\.?|equa(?:ção|ções|tion|tions)|figs?\.?|figuras?|figures?|tabelas?|tables?|"
                     r"se(?:ção|ções)|sections?|§|cap(?:ítulo)?\.?|chapter|roteiros?|worksheets?|etapas?|steps?|"
                     r"passos?|p(?:ágina|age)s?|p\.|teorema|theorem|lema|lemma|discretiza(?:ção|tion)|"
                     r"d|regra|rule|linha|line|vers(?:ão|ion)|ref\.?)\s*(?:\(|\[)?\s*$", re.IGNORECASE)
_JOINED = re.compile(r"(?<=\d)(?:\\,|\u00a0|\u202f|\u2009)(?=\d{3}(?!\d))")  # 1\,364 / 1 364 (thin spaces)


def _value_of(token: str, lang: str) -> tuple[float, bool] | None:
    """``1.364,5`` (pt) / ``1,364.5`` (en) / ``0,170`` (pt) / ``0.170`` (en) -> (value, written without
    decimals); a section number (3.2.1): None."""
    t = token.replace("{,}", ",").replace("{.}", ".")
    dec, grp = (",", ".") if lang == "pt" else (".", ",")
    if t.count(dec) > 1:
        return None  # a list or a section number (3,2,1 / 3.2.1)
    head, _, frac = t.partition(dec)
    if grp in head:
        groups = head.split(grp)
        if not (1 <= len(groups[0]) <= 3 and all(len(g) == 3 for g in groups[1:])):
            if len(groups) == 2 and not frac:
                head, frac = groups  # a decimal point in a Portuguese formula (1.2): read as written
            else:
                return None
        else:
            head = "".join(groups)
    try:
        return float(f"{head}.{frac}" if frac else head), not frac
    except ValueError:
        return None


def shown_numbers(text: str, lang: str) -> Iterator[tuple[int, float, str, bool, str]]:
    """``(offset, value, unit, integer, written)`` of each number a text shows (``unit`` the one written after
    it, or ''; ``integer``: written without decimals or a power of ten; ``written``: as the text has it);
    numbers that name an equation, a figure, a section or a step (``eq. 36``, ``Figura 21``, ``3.2.1``) are
    left out. (Offsets are those of the text with thin spaces between digit groups removed.)"""
    text = _JOINED.sub("", text)
    for m in _NUM.finditer(text):
        if _NAMING.search(text[max(0, m.start() - 24):m.start()]):
            continue
        got = _value_of(m.group(2), lang)
        if got is None:
            continue
        v, whole = got
        integer = m.group(3) is None and whole
        if m.group(3):
            try:
                v *= 10.0 ** int(m.group(3).translate(_SUP))
            except (ValueError, OverflowError):
                continue
        if m.group(1):
            v = -v
        u = _UNIT_AFTER.match(text, m.end())
        unit = (u.group(1) or u.group(2) or "").strip() if u else ""
        if not _split_unit(unit):  # a list's unit after its last number
            tail = _LIST_TAIL.match(text, m.end())
            if tail:
                lu = _UNIT_AFTER.match(text, tail.end())
                lunit = (lu.group(1) or lu.group(2) or "").strip() if lu else ""
                if _split_unit(lunit):
                    unit = lunit
        written = text[m.start():u.end() if u and _split_unit(unit) else m.end()]
        yield m.start(), v, unit, integer, written.strip()


def _split_unit(u: str) -> tuple[float, str] | None:
    """``kHz`` -> (1e3, 'Hz'): a known unit with its prefix; None for an ordinary word."""
    u = u.strip().rstrip(".,;:)")
    if u in _UNITS and u not in ("ms", "mm", "mA", "mV", "kHz", "µs", "μs", "min"):
        return 1.0, u
    if u == "min":
        return 60.0, "s"
    for p, f in _PREFIX.items():
        if p and u.startswith(p) and u[len(p):] in _UNITS:
            return f, u[len(p):]
    return None


def in_unit(value: float, unit: str, q_unit: str) -> float | None:
    """A number written with ``unit`` in the question's unit ``q_unit`` (2 kHz -> 2000 Hz), the number itself
    when it carries no unit, None when its unit is another quantity's."""
    if not unit:
        return value
    got = _split_unit(unit)
    if got is None:
        return value  # a word after the number ("2 vezes"), no unit
    if not q_unit:
        return None  # a quantity with a unit is not the answer of a question without one
    want = _split_unit(q_unit)
    if want is None or got[1] != want[1]:
        return None
    return value * got[0] / want[0]


def _tol(q, expected: float) -> float:
    return q.rel_tol * abs(expected) + q.abs_tolerance


def _num(v: float, pt: bool) -> str:
    s = f"{v:.5g}"
    return s.replace(".", ",") if pt else s


# ------------------------------------------------------------------------------------------
# the questions in the order a student meets them
# ------------------------------------------------------------------------------------------
def _ordered(ws):
    for si, s in enumerate(ws.header.steps):
        for qi, q in enumerate(s.questions):
            yield si, s, qi, q


def _numeric(ws, step: str, q) -> float | None:
    """The question's reference expected number (number, measure), else None."""
    if q.kind not in ("number", "measure"):
        return None
    cq = ws.questions.get((step, q.id))
    if cq is None or cq.error or isinstance(cq.expected, bool) or not isinstance(cq.expected, (int, float)):
        return None
    e = float(cq.expected)
    return e if math.isfinite(e) else None


# ------------------------------------------------------------------------------------------
# a. predictions the measurement accepts
# ------------------------------------------------------------------------------------------
_PREDICT_ID = re.compile(r"(?:-previst[oa]s?$|prever|previsao|predict)")
_PREDICT_TEXT_PT = re.compile(r"\b(?:preveja|prever|prevê|previsão|antes de rodar|antes de medir)\b", re.IGNORECASE)
_PREDICT_TEXT_EN = re.compile(r"\b(?:predict|prediction|before you run|before running)\b", re.IGNORECASE)


def prediction_warnings(ws) -> list[str]:
    P = ws.parsed
    pt = is_portuguese(P.header)
    out = []
    order = list(_ordered(ws))
    by_ref = {f"{s.id}/{q.id}": (si, s, qi, q) for si, s, qi, q in order}
    predicted = {q.predicts if "/" in q.predicts else f"{s.id}/{q.predicts}"
                 for _, s, _, q in order if q.predicts is not None}
    for n, (si, s, qi, q) in enumerate(order):
        where = P.where(("steps", si, "questions", qi))
        if q.predicts is not None:
            target = q.predicts if "/" in q.predicts else f"{s.id}/{q.predicts}"
            if target not in by_ref:
                continue  # the schema refuses it (Header._unique)
            tsi, ts, tqi, tq = by_ref[target]
            p, m = _numeric(ws, s.id, q) if q.kind == "number" else None, _numeric(ws, ts.id, tq)
            if p is None or m is None:
                continue
            if abs(p - m) <= _tol(tq, m):
                tol = f"{tq.rel_tol * 100:g} %" + (f" + {_num(tq.abs_tolerance, pt)}" if tq.abs_tolerance else "")
                out.append(f"{where}: " + say(
                    f"question '{s.id}/{q.id}' predicts '{target}', but the measurement's tolerance ({tol}) accepts"
                    f" the prediction: predicted {_num(p, False)}, measured {_num(m, False)} {tq.unit}".rstrip()
                    + "; a student who types the prediction again is marked right: narrow the tolerance below"
                    f" {abs(p - m) / abs(m) * 100 if m else 0:.2g} %, or ask for the difference",
                    f"a pergunta '{s.id}/{q.id}' prevê '{target}', mas a tolerância da medição ({tol}) aceita a"
                    f" previsão: previsto {_num(p, True)}, medido {_num(m, True)} {tq.unit}".rstrip()
                    + "; quem digita de novo a previsão é dado como certo: estreite a tolerância para menos de"
                    f" {abs(p - m) / abs(m) * 100 if m else 0:.2g} %".replace(".", ",") + ", ou peça a diferença",
                    pt))
            continue
        ref = f"{s.id}/{q.id}"
        if q.kind != "number" or ref in predicted:
            continue
        looks = bool(_PREDICT_ID.search(q.id) or _PREDICT_TEXT_PT.search(q.prompt.pt)
                     or _PREDICT_TEXT_EN.search(q.prompt.en))
        if not looks:
            continue
        # the measurement it most likely predicts: its id without the suffix, later in the worksheet
        base = re.sub(r"-?(?:previst[oa]s?|prever|previsao|predict(?:ed|ion)?)$", "", q.id)
        names = [base] + [f"{base}-{t}" for t in ("medido", "medida", "lab", "simulado", "sim", "measured")]
        guess = next((f"{ts.id}/{tq.id}" for tsi, ts, tqi, tq in order[n + 1:]
                      if tq.id in names and tq.id != q.id and tq.kind in ("number", "measure")), None)
        tail_en = f" (predicts = '{guess}'?)" if guess else ""
        out.append(f"{where}: " + say(
            f"question '{ref}' reads as a prediction but names no measurement: add predicts = '...'{tail_en}, so"
            " that labs check can compare the measurement's tolerance with the predicted value",
            f"a pergunta '{ref}' parece uma previsão, mas não diz o que a mede: acrescente predicts = '...'"
            f"{tail_en}, para que o labs check compare a tolerância da medição com o valor previsto", pt))
        if guess is not None:
            tsi, ts, tqi, tq = by_ref[guess]
            p, m = _numeric(ws, s.id, q), _numeric(ws, ts.id, tq)
            if p is not None and m is not None and abs(p - m) <= _tol(tq, m):
                out.append(f"{where}: " + say(
                    f"and '{guess}' accepts its value: predicted {_num(p, False)}, measured {_num(m, False)}"
                    f" (tolerance {tq.rel_tol * 100:g} %)",
                    f"e '{guess}' aceita o seu valor: previsto {_num(p, True)}, medido {_num(m, True)}"
                    f" (tolerância {tq.rel_tol * 100:g} %)".replace(".", ","), pt))
    return out


# ------------------------------------------------------------------------------------------
# b. a text that answers a later question
# ------------------------------------------------------------------------------------------
def _texts_of_question(ws, si: int, qi: int, q, own: bool) -> list[tuple[str, int, str, str]]:
    """``(lang, line, what, text)`` a student reads of a question: its prompt; for an earlier question
    (``own`` False) also its hints, explanation and choice labels."""
    P = ws.parsed
    loc = ("steps", si, "questions", qi)
    out = [(lang, P.line_of(loc + ("prompt", lang)), "prompt", q.prompt.get(lang)) for lang in ("pt", "en")]
    if own:
        return out
    if q.hints:
        for lang in ("pt", "en"):
            for h in q.hints.get(lang):
                out.append((lang, P.line_of(loc + ("hints", lang)), "hint", h))
    if q.explain:
        out += [(lang, P.line_of(loc + ("explain", lang)), "explain", q.explain.get(lang)) for lang in ("pt", "en")]
    for ci, c in enumerate(q.choices):
        out += [(lang, P.line_of(loc + ("choices", ci, "label", lang)), "choice", c.label.get(lang))
                for lang in ("pt", "en")]
    return out


def _section(ws, sid: str, lang: str) -> tuple[int, str] | None:
    text = ws.text(sid, lang)
    if not text:
        return None
    return ws.parsed.section_lines.get((sid, lang), 1) + 1, text  # the text starts after its marker line


_WHAT = {"text": ("the text of step '{s}'", "o texto da etapa '{s}'"),
         "intro": ("the introduction", "a introdução"),
         "summary": ("the summary", "o resumo"),
         "do": ("the to-do list of step '{s}'", "a lista do que fazer da etapa '{s}'"),
         "prompt": ("the prompt of '{s}/{q}'", "o enunciado de '{s}/{q}'"),
         "hint": ("a hint of '{s}/{q}'", "uma dica de '{s}/{q}'"),
         "explain": ("the explanation of '{s}/{q}'", "a explicação de '{s}/{q}'"),
         "choice": ("an option of '{s}/{q}'", "uma alternativa de '{s}/{q}'")}


def shown_warnings(ws) -> list[str]:
    """Numbers shown before a question that answer it (within its tolerance, in its unit)."""
    P = ws.parsed
    pt = is_portuguese(P.header)
    shown: list[tuple[str, int, str, str, str, str]] = []  # (lang, line, what, step, question, text)
    for lang in ("pt", "en"):
        got = _section(ws, "intro", lang)
        if got:
            shown.append((lang, got[0], "intro", "", "", got[1]))
    if ws.header.summary:
        shown += [(lang, P.line_of(("summary", lang)), "summary", "", "", ws.header.summary.get(lang))
                  for lang in ("pt", "en")]
    out, seen = [], set()
    for si, s in enumerate(ws.header.steps):
        for lang in ("pt", "en"):
            got = _section(ws, s.id, lang)
            if got:
                shown.append((lang, got[0], "text", s.id, "", got[1]))
        if s.do:
            shown += [(lang, P.line_of(("steps", si, "do", lang)), "do", s.id, "", d)
                      for lang in ("pt", "en") for d in s.do.get(lang)]
        for qi, q in enumerate(s.questions):
            e = _numeric(ws, s.id, q)
            if e is not None:
                own = [(lang, line, what, s.id, q.id, t) for lang, line, what, t in _texts_of_question(ws, si, qi, q, True)]
                for lang, line, what, ws_, wq, text in shown + own:
                    hit = _answering(text, lang, e, q)
                    if hit is None:
                        continue
                    off, v, written = hit
                    at = line + text[:off].count("\n")
                    key = (s.id, q.id, at)
                    if key in seen:
                        continue
                    seen.add(key)
                    en_w, pt_w = (w.format(s=ws_, q=wq) for w in _WHAT[what])
                    out.append(f"{P.path}:{at}: " + say(
                        f"{en_w} shows {written} ({lang}) before question '{s.id}/{q.id}' asks for it: its expected"
                        f" answer is {_num(e, False)} {q.unit}".rstrip() + f" (tolerance {q.rel_tol * 100:g} %);"
                        " move the number after the question (its explanation, a later step) or ask for another",
                        f"{pt_w} mostra {written} ({lang}) antes de a pergunta '{s.id}/{q.id}' pedi-lo: a resposta"
                        f" esperada é {_num(e, True)} {q.unit}".rstrip()
                        + f" (tolerância {q.rel_tol * 100:g} %);".replace(".", ",")
                        + " passe o número para depois da pergunta (a explicação dela, uma etapa seguinte) ou peça"
                        " outra coisa", pt))
            shown += [(lang, line, what, s.id, q.id, t) for lang, line, what, t in _texts_of_question(ws, si, qi, q, False)]
    return out


def _answering(text: str, lang: str, expected: float, q) -> tuple[int, float, str] | None:
    """The first number of ``text`` that is the question's answer within its tolerance: (offset, value, as
    written). Small integers (0 to 10) and years (1900-2099) written without the question's unit are left
    out: a step count, "2 polos", "Pabst (2018)" answer nothing."""
    tol = _tol(q, expected)
    for off, v, unit, integer, written in shown_numbers(text, lang):
        val = in_unit(v, unit, q.unit)
        if val is None or val == 0 and expected != 0:
            continue
        with_unit = bool(unit) and q.unit and _split_unit(unit) is not None
        if integer and not with_unit and (abs(v) <= 10 or 1900 <= v <= 2099):
            continue
        if abs(val - expected) <= tol:
            return off, val, written
    return None


# ------------------------------------------------------------------------------------------
# c. answers POST /api/design returns
# ------------------------------------------------------------------------------------------
#: a list of more numbers than this is a curve (a Bode plot's 200 frequencies and magnitudes): with a 10 %
#: tolerance some point of it is within any answer's, and a student reads no answer off a curve's samples
CURVE = 12
#: paper-check fields that compare, not quantities (``ratio`` = computed / printed)
_COMPARING = ("ratio", "agrees", "error", "rel_error")


def _report_numbers(data: Any, path: str = "") -> Iterator[tuple[str, float]]:
    """Every number of a design report's JSON with its path (``poles.inner_discrete_z.0.re``), and a
    complex pole's modulus (``|poles.inner_discrete_z.0|``); curves (:data:`CURVE`) and comparisons left out."""
    if isinstance(data, dict):
        if set(data) >= {"re", "im"} and all(isinstance(data[k], (int, float)) for k in ("re", "im")):
            yield f"|{path}|", abs(complex(data["re"], data["im"]))
        for k, v in data.items():
            if k not in _COMPARING:
                yield from _report_numbers(v, f"{path}.{k}" if path else str(k))
    elif isinstance(data, (list, tuple)):
        if len(data) > CURVE and all(isinstance(v, (int, float)) for v in data):
            return
        for i, v in enumerate(data):
            yield from _report_numbers(v, f"{path}.{i}")
    elif isinstance(data, (int, float)) and not isinstance(data, bool):
        f = float(data)
        if math.isfinite(f):
            yield path, f


_NUMBERS: dict[str, list[tuple[str, float]]] = {}  #: config JSON -> its report's numbers (a check's worksheets share them)


def _report_numbers_of(cfg) -> list[tuple[str, float]]:
    """The numbers ``POST /api/design`` returns for ``cfg`` (app/live/session.py run_design: the design report's
    JSON), from the design cache; kept per configuration (the JSON of a cascade report costs ~0.1 s)."""
    key = cfg.model_dump_json()
    got = _NUMBERS.get(key)
    if got is None:
        if len(_NUMBERS) > 256:
            _NUMBERS.clear()
        got = _NUMBERS[key] = list(_report_numbers(jsonable(cached_design(cfg).to_json())))
    return got


def design_route_warnings(ws) -> list[str]:
    """Questions whose expected number ``POST /api/design`` returns, for the question's own configuration."""
    P = ws.parsed
    pt = is_portuguese(P.header)
    conceals = ws.header.conceals()
    out = []
    for si, s, qi, q in _ordered(ws):
        e = _numeric(ws, s.id, q)
        if e is None or (float(e).is_integer() and abs(e) <= 10):
            continue  # a count or a small integer: found anywhere in a report, proves nothing
        cq = ws.questions[(s.id, q.id)]
        try:
            numbers = _report_numbers_of(load_config(ws.preset, overrides=cq.overrides or ws.overrides(s.id)))
        except (ConfigError, ValueError, KeyError, ArithmeticError):
            continue
        scale = q.spec.scale if q.spec is not None else 1.0
        tol = _tol(q, e)
        if q.spec is None or not (q.spec.design or q.spec.paper_check):
            # a run's or a computation's answer: the report holds it only by coincidence within a measure's 10-15 %
            # (on labs/, 0,42847 s matched L = 0,4 H); what it returns of it is a number within 0,5 %
            tol = min(tol, 0.005 * abs(e))
        hit = None
        for path, v in numbers:
            for f in ((scale, 1.0) if scale != 1.0 else (1.0,)):  # the report's own unit, or the question's
                if abs(v * f - e) <= tol:
                    hit = (path, v)
                    break
            if hit:
                break
        if hit is None:
            continue
        body = json.dumps({"preset": ws.preset, "overrides": dict(cq.overrides or {})}, ensure_ascii=False)
        if conceals:
            st_en = "withheld from students while this worksheet is open (it conceals design values)"
            st_pt = "negado aos alunos enquanto este roteiro estiver aberto (ele oculta valores do projeto)"
        elif q.lab == "read":
            st_en, st_pt = ("students can read it there (lab = 'read')",
                            "os alunos podem lê-lo lá (lab = 'read')")
        else:
            st_en = ("students can read it there (no question of this worksheet conceals; another open worksheet"
                     " that does withholds it)")
            st_pt = ("os alunos podem lê-lo lá (nenhuma pergunta deste roteiro oculta; outro roteiro aberto que"
                     " oculte o nega)")
        out.append(f"{P.where(('steps', si, 'questions', qi))}: " + say(
            f"question '{s.id}/{q.id}' (expected {_num(e, False)} {q.unit}".rstrip() + f"): POST /api/design {body}"
            f" returns it at {hit[0]} = {_num(hit[1], False)}; {st_en}",
            f"pergunta '{s.id}/{q.id}' (esperado {_num(e, True)} {q.unit}".rstrip() + f"): POST /api/design {body}"
            f" a devolve em {hit[0]} = {_num(hit[1], True)}; {st_pt}", pt))
    return out


def warnings(ws) -> list[str]:
    """Every lint of this module (``labs check`` lists them; none fails a worksheet)."""
    return prediction_warnings(ws) + shown_warnings(ws) + design_route_warnings(ws)
