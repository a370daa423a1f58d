"""Loading worksheets, computing their expected answers, checking a student's answer, watching a folder."""

from __future__ import annotations

import hashlib
import logging
import math
import re
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from maglev.config import Config, ConfigError, config_value, list_presets, load_config
from maglev.controls import any_control, control_for, controls_for, format_number
from maglev.controls import parse_number  # noqa: F401 - maglev.labs exports it
from maglev.engine.base import make_model
from maglev.labs import compute as C
from maglev.labs import lint  # answers a student obtains without the work
from maglev.labs.assets import asset_problems
from maglev.labs.controller import check_criteria, criterion_label, grade
from maglev.labs.messages import answer_pt, did_you_mean, is_portuguese, pt_words, say, where_name
from maglev.labs.schema import Header, LabError, Parsed, Question, split_file, validate_header
from maglev.measurements import READOUT_BY_KEY, default_window, known, readout_of
from maglev.memo import Memo
from maglev.texts import LANGS, Texts

# ------------------------------------------------------------------------------------------
# text helpers
# ------------------------------------------------------------------------------------------
_MATH_RE = re.compile(r"(?<!\\)\$\$(.+?)(?<!\\)\$\$|(?<!\\)\$(?!\$)(.+?)(?<!\\)\$", re.S)


def math_segments(text: str) -> list[dict]:
    """Split Markdown into ``{"kind": "text" | "math_inline" | "math_display", "value": ...}`` pieces.

    The LaTeX is returned exactly as written (without its ``$`` delimiters), for a server-side
    converter such as ``latex2mathml``; ``\\$`` is a literal dollar sign.
    """
    out: list[dict] = []
    pos = 0
    for m in _MATH_RE.finditer(text):
        if m.start() > pos:
            out.append({"kind": "text", "value": text[pos:m.start()]})
        if m.group(1) is not None:
            out.append({"kind": "math_display", "value": m.group(1).strip()})
        else:
            out.append({"kind": "math_inline", "value": m.group(2)})
        pos = m.end()
    if pos < len(text):
        out.append({"kind": "text", "value": text[pos:]})
    return out


def _dollar_problem(text: str) -> tuple[str, str] | None:
    """(English, Portuguese) of an unclosed equation in a text, or None."""
    bare = text.replace("\\$", "")
    n2 = bare.count("$$")
    if n2 % 2:
        return "has an unclosed $$ ... $$ equation", "tem uma equação $$ ... $$ sem fechamento"
    if bare.replace("$$", "").count("$") % 2:
        return "has an unclosed $ ... $ equation", "tem uma equação $ ... $ sem fechamento"
    return None


_CTRL = {"\x08": "\\b", "\x0c": "\\f", "\r": "\\r", "\t": "\\t", "\x07": "\\a"}


def _escape_problem(text: str) -> tuple[str, str] | None:
    """(English, Portuguese) of a LaTeX command eaten by a double-quoted TOML string, or None."""
    for ch, esc in _CTRL.items():
        if ch in text:
            tq = "'" * 3
            return (f"contains a control character ({esc}...): a LaTeX command like \\frac or \\beta was written in a"
                    f" double-quoted TOML string; write the text in single quotes '...' or {tq}...{tq}",
                    f"contém um caractere de controle ({esc}...): um comando LaTeX como \\frac ou \\beta foi escrito"
                    f" num texto TOML entre aspas duplas; escreva o texto entre aspas simples '...' ou {tq}...{tq}")
    return None


# ------------------------------------------------------------------------------------------
# feedback
# ------------------------------------------------------------------------------------------
@dataclass
class Feedback:
    """The check of one answer. ``to_json(reveal)`` omits the expected value unless revealed or correct."""

    question: str
    kind: str
    correct: bool
    given: Any
    expected: Any
    relative_error: float | None = None  #: (given - expected) / |expected|, numbers only
    direction: str | None = None  #: "high", "low" or None (numbers); the student's value against the expected
    factor: float | None = None  #: when off by a round factor (1000, 2 pi, 100 ...): that factor
    message: str = ""
    hint: str | None = None
    explain: str | None = None
    points: float = 0.0
    valid: bool = True  #: False when the answer could not be read (not a number, unknown choice)

    def to_json(self, reveal: bool = False) -> dict:
        d = dict(self.__dict__)
        if not (reveal or self.correct):
            d.pop("expected")
        return d

    def to_student(self) -> dict:
        """What the student sees: no expected value (unless correct), and neither ``relative_error`` nor
        ``factor``: with them the expected value was given / (1 + relative_error), a correct second
        attempt with full points. The message says a direction and a coarse band, never the expected value."""
        d = self.to_json(reveal=False)
        d.pop("relative_error", None)
        d.pop("factor", None)
        return d


_FACTORS = [(1000.0, "1000"), (1e6, "10⁶"), (100.0, "100"), (10.0, "10"), (2 * math.pi, "2π"), (2.0, "2"),
            (math.sqrt(2), "√2")]

_MSG = Texts({
    "ok": ("Correto.",
           "Correct."),
    "ok_near": ("Correto (dentro da tolerância de {tol}).",
                "Correct (within the tolerance of {tol})."),
    "high_1": ("Seu valor está um pouco alto.",
               "Your value is a little high."),
    "high_2": ("Seu valor está alto.",
               "Your value is high."),
    "high_3": ("Seu valor está muito alto.",
               "Your value is much too high."),
    "low_1": ("Seu valor está um pouco baixo.",
              "Your value is a little low."),
    "low_2": ("Seu valor está baixo.",
              "Your value is low."),
    "low_3": ("Seu valor está muito baixo.",
              "Your value is much too low."),
    "sign_size": (" O sinal está trocado, e em módulo o valor está {band}.",
                  " The sign is wrong, and its magnitude is {band}."),
    "band": (["um pouco alto", "alto", "muito alto", "um pouco baixo", "baixo", "muito baixo"],
             ["a little high", "high", "much too high", "a little low", "low", "much too low"]),
    "sign": (" O sinal está trocado.",
             " The sign is wrong."),
    "tol": (" (tolerância: {tol})",
            " (tolerance: {tol})"),
    "choice_no": ("Não é esta a alternativa.",
                  "That is not the right option."),
    "choice_bad": ("Alternativa desconhecida: {g}. Alternativas: {ids}.",
                   "Unknown option: {g}. Options: {ids}."),
    "text_pending": ("Resposta recebida: aguardando a correção do professor.",
                     "Answer received: awaiting the instructor's grading."),
    "nan": ("Não foi possível ler um número: {e}",
            "Could not read a number: {e}"),
})


def _band(v: float, e: float) -> int:
    """0, 1, 2: within 10 %, up to a factor 2, beyond (magnitudes)."""
    a, b = abs(v), abs(e)
    if b == 0:
        return 2
    if abs(a - b) <= 0.1 * b:
        return 0
    return 1 if 0.5 * b <= a <= 2 * b else 2




# ------------------------------------------------------------------------------------------
# worksheets
# ------------------------------------------------------------------------------------------
@dataclass
class ComputedQuestion:
    """A question with its expected answer and the configuration it was computed on."""

    step: str
    q: Question
    expected: Any = None  #: float (number, measure) or choice id (choice)
    option_values: dict = field(default_factory=dict)  #: choice with pick: id -> value
    overrides: dict = field(default_factory=dict)  #: the reference configuration's overrides over the preset
    error: str | None = None  #: why the expected answer could not be computed


class Worksheet:
    """A loaded worksheet: header, texts, computed answers; one object serves both languages."""

    def __init__(self, path: Path, parsed: Parsed, header: Header, digest: str):
        self.path = path
        self.parsed = parsed
        self.header = header
        self.digest = digest
        self.questions: dict[tuple[str, str], ComputedQuestion] = {}
        self.problems: list[str] = []  #: load problems that do not stop the worksheet (check reports them)
        self._reproduced: dict[str, dict] = {}
        self._lock = threading.Lock()

        # expected answers for a student's own values (vary, own): a simulation each, kept per values;
        # 2048 ~ a class of 40 x 50 questions, each entry a number
        self._for_values: Memo[Any] = Memo(2048)
        self._reference: Config | None = None

    # -- identity ----------------------------------------------------------------------------
    @property
    def id(self) -> str:
        return self.header.id

    @property
    def preset(self) -> str:
        return self.header.preset

    def text(self, section: str, lang: str) -> str:
        return self.parsed.sections.get((section, lang), "")

    # -- configurations ------------------------------------------------------------------------
    def overrides(self, step: str | None = None, extra: dict | None = None, values: dict | None = None) -> dict:
        """Dotted overrides over the preset: the worksheet's ``set``, a student's ``values`` (:meth:`values_for`),
        the step's ``set``, then ``extra``."""
        ov = dict(self.header.set)
        ov.update(values or {})
        if step is not None:
            ov.update(self.step(step).set)
        ov.update(extra or {})
        return ov

    def config(self, step: str | None = None, extra: dict | None = None, values: dict | None = None) -> Config:
        """The reference configuration (of a step, with extra overrides): a validated :class:`Config`."""
        return load_config(self.preset, overrides=self.overrides(step, extra, values))

    # -- values per student (vary) ---------------------------------------------------------------
    def reference_value(self, key: str) -> Any:
        """A setting's value without variation: the preset's, after the worksheet's ``set``."""
        if self._reference is None:  # a worksheet does not change once loaded: its configuration is made once
            self._reference = self.config()
        return config_value(self._reference, key)

    def values_for(self, student: str | None) -> dict:
        """The student's own values of the header's ``vary`` (``{}`` without one, or without a student).

        A fixed draw per student and worksheet: SHA-256 of (worksheet id, student id, key) as a uniform
        number, so every replica and every restart gives the same student the same values. Student ids
        are the service's random signed ids (app/security.py): a client cannot name the id, so cannot choose
        a draw; clearing the cookies makes a new student (new values, none of the old answers).
        """
        if not self.header.vary or not student:
            return {}
        out = {}
        for key, var in self.header.vary.items():
            h = hashlib.sha256(f"{self.id}\0{student}\0{key}".encode()).digest()
            out[key] = var.pick(int.from_bytes(h[:8], "big") / 2.0**64, self.reference_value(key))
        return out

    def values_text(self, values: dict, lang: str) -> list[str]:
        """A student's values as they read them: ``Massa da esfera m: 22,1 g`` (the control's label, else the
        variation's ``name``), in the header's order."""
        out = []
        for key, var in self.header.vary.items():
            if key not in values:
                continue
            v = values[key]
            c = any_control(key)
            if var.name is not None:
                shown = (format_number(float(v) * var.factor, lang, 4) + (f" {var.unit}" if var.unit else "")
                         if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v))
                out.append(f"{var.name.get(lang)}: {shown}")
            elif c is not None:
                out.append(f"{c.label(lang)}: {c.shown(v, lang)}")
            else:
                out.append(f"{key}: {v}")
        return out

    def step(self, step_id: str):
        for s in self.header.steps:
            if s.id == step_id:
                return s
        raise KeyError(f"worksheet {self.id}: no step '{step_id}'")

    def conceals(self, step: str | None) -> bool:
        """True when a question of the step asks for a value its lab's design panel would show."""
        return step is not None and self.step(step).conceals()

    def unmarked(self) -> list[str]:
        """Questions whose answer the lab's design panel shows, marked neither 'read' nor 'conceal'."""
        pt = is_portuguese(self.parsed.header)
        out = []
        for si, s in enumerate(self.header.steps):
            for qi, q in enumerate(s.questions):
                a = q.spec
                if q.kind == "number" and a is not None and (a.design or a.paper_check) and q.lab is None:
                    out.append(f"{self.parsed.where(('steps', si, 'questions', qi))}: " + say(
                        f"question '{s.id}/{q.id}': the lab's design panel shows this value; mark it lab = 'read'"
                        " or lab = 'conceal'",
                        f"pergunta '{s.id}/{q.id}': o painel Projeto do laboratório mostra este valor; marque"
                        " lab = 'read' ou lab = 'conceal'", pt))
        return out

    def warnings(self, now: float | None = None) -> list[str]:
        """What ``labs check`` points out without failing: unmarked design values (:meth:`unmarked`), a deadline
        already past, a setting outside its control's range, an answer asked in a prefixed unit without the scale,
        and :mod:`maglev.labs.lint`'s: a prediction the measurement accepts, a number shown before the question
        it answers, an answer ``POST /api/design`` returns."""
        P, h = self.parsed, self.header
        pt = is_portuguese(P.header)
        out = self.unmarked()
        if h.due is not None and h.due.timestamp() < (time.time() if now is None else now):
            off = h.due.utcoffset()
            mins = int(off.total_seconds() // 60) if off is not None else 0
            zone = f"UTC{'+' if mins >= 0 else '−'}{abs(mins) // 60:02d}:{abs(mins) % 60:02d}"
            out.append(f"{P.where(('due',))}: " + say(
                f"the deadline (due = {h.due:%Y-%m-%d %H:%M}, {zone}) has already passed: every answer will be"
                " marked late; for a new class, set a date ahead",
                f"o prazo (due = {h.due:%d/%m/%Y %H:%M}, {zone}) já passou: toda resposta será marcada como"
                " atrasada; para uma turma nova, ponha uma data futura", pt))
        out += _range_warnings(self, pt) + _unit_warnings(self, pt)

        out += lint.warnings(self)
        return out

    def open_controls(self, step: str | None = None) -> list[str]:
        """Controls the student may move (the worksheet's, less the step's ``close``, plus the step's ``open``);
        everything else is locked."""
        out = list(self.header.open)
        if step is not None:
            s = self.step(step)
            out = [k for k in out if k not in s.close] + [k for k in s.open if k not in out]
        return out

    # -- answers -------------------------------------------------------------------------------
    def compute_answers(self) -> None:
        pt = is_portuguese(self.parsed.header)
        for s in self.header.steps:
            for i, q in enumerate(s.questions):
                cq = ComputedQuestion(step=s.id, q=q)
                si = self.header.steps.index(s)
                if q.kind == "text":  # graded by hand in /instructor: no expected answer
                    self.questions[(s.id, q.id)] = cq
                    continue
                if q.kind == "controller":  # graded by running the student's law: nothing to compute now
                    try:
                        found = check_criteria(self, s.id, q)
                    except (ConfigError, KeyError, ValueError) as exc:
                        msg = "; ".join(exc.problems) if isinstance(exc, ConfigError) else str(exc)
                        found = [(msg, answer_pt(msg))]
                    for en, ptt in found:
                        loc = ('steps', si, 'questions', i) + (("solution",) if en.startswith("solution") or
                                                                en.startswith("the solution") else ())
                        self.problems.append(f"{self.parsed.where(loc)}: " + say(
                            f"question '{s.id}/{q.id}': {en}", f"pergunta '{s.id}/{q.id}': {ptt}", pt))
                    self.questions[(s.id, q.id)] = cq
                    continue
                if q.fixed is not None:  # a choice question's right choice, as the author wrote it
                    cq.expected = q.fixed
                    self.questions[(s.id, q.id)] = cq
                    continue
                # own: the reference answer at a setting the student can choose (the step's may be outside)
                inside = {k: min(max(self.reference_at(s.id, k), lo), hi) for k, (lo, hi) in q.own.items()
                          if isinstance(self.reference_at(s.id, k), (int, float))
                          and not lo <= self.reference_at(s.id, k) <= hi}
                try:
                    if q.kind == "choice" and q.pick is not None:
                        vals = {}
                        for c in q.choices:
                            vals[c.id] = self._value(s.id, c.value, cq, inside)
                        cq.option_values = vals
                        cq.expected = _pick(q.pick, vals)
                    else:
                        val = self._value(s.id, q.spec, cq, inside)
                        if q.kind == "choice":
                            cq.expected = _choice_id(q, val)
                        else:
                            if isinstance(val, (bool, str)):
                                raise C.AnswerError(f"a {q.kind} question needs a number; the answer gives {val!r}")
                            cq.expected = float(val)
                except (C.AnswerError, ConfigError, KeyError, ValueError, ZeroDivisionError) as exc:
                    msg = "; ".join(exc.problems) if isinstance(exc, ConfigError) else str(exc)
                    cq.error = msg
                    at = "".join(f" at {k} = {v:g}" for k, v in inside.items())
                    at_pt = "".join(f" com {k} = {v:g}" for k, v in inside.items())
                    self.problems.append(f"{self.parsed.where(('steps', si, 'questions', i, 'answer'))}: " + say(
                        f"question '{s.id}/{q.id}': the expected answer cannot be computed{at}: {msg}",
                        f"pergunta '{s.id}/{q.id}': a resposta esperada não pode ser calculada{at_pt}: {answer_pt(msg)}",
                        pt))
                self.questions[(s.id, q.id)] = cq

    def reference_at(self, step_id: str, key: str) -> Any:
        """A setting's value in a step's reference configuration (None where the key is no setting)."""
        try:
            return config_value(self.config(step_id), key)
        except (KeyError, ConfigError):
            return None

    def _value(self, step_id: str, spec, cq: ComputedQuestion, inside: dict | None = None):
        extra = {**(inside or {}), **spec.set}
        cfg = self.config(step_id, extra)
        cq.overrides = self.overrides(step_id, extra)
        return C.evaluate(spec, cfg, self.header.duration)

    def expected(self, step: str, question: str, extra: dict | None = None, values: dict | None = None) -> Any:
        """The expected answer: the reference one, or recomputed (and kept) for a student's ``values``
        (:meth:`values_for`) and ``extra`` overrides (the settings the student chose: a question's ``own``)."""
        cq = self.questions[(step, question)]
        if cq.q.kind in ("controller", "text"):
            return None  # a law is graded by its run, against criteria: there is no one expected answer
        if not extra and not values:
            if cq.error:
                raise C.AnswerError(cq.error)
            return cq.expected
        got = self._for_values.get(self._values_key(step, question, extra, values),
                                   lambda: self._compute_for(cq.q, step, extra or {}, values or {}))
        if isinstance(got, C.AnswerError):
            raise got
        return got

    @staticmethod
    def _values_key(step: str, question: str, extra: dict | None, values: dict | None) -> tuple:
        return step, question, tuple(sorted((extra or {}).items())), tuple(sorted((values or {}).items()))

    def expected_at_hand(self, step: str, question: str, extra: dict | None = None, values: dict | None = None) -> bool:
        """Is the expected answer for these values known without computing (the reference one, or kept; a text
        or controller question has none to compute)?"""
        if self.questions[(step, question)].q.kind in ("text", "controller"):
            return True
        return not extra and not values or self._values_key(step, question, extra, values) in self._for_values

    def keep_expected(self, step: str, question: str, extra: dict | None, values: dict | None, value: Any) -> None:
        """Keep an expected answer computed elsewhere (a compute process) for these values."""
        self._for_values.get(self._values_key(step, question, extra, values), lambda: value)

    def _compute_for(self, q: Question, step: str, extra: dict, values: dict) -> Any:
        """A question's expected answer on the step's configuration with ``values`` and ``extra`` (an
        :class:`AnswerError` returned, not raised, so that it is kept like a value)."""
        if q.fixed is not None:
            return q.fixed
        try:
            if q.kind == "choice" and q.pick is not None:
                vals = {c.id: C.evaluate(c.value, self.config(step, {**c.value.set, **extra}, values),
                                         self.header.duration) for c in q.choices}
                return _pick(q.pick, vals)
            val = C.evaluate(q.spec, self.config(step, {**q.spec.set, **extra}, values), self.header.duration)
            if q.kind == "choice":
                return _choice_id(q, val)
            if isinstance(val, (bool, str)):
                raise C.AnswerError(f"a {q.kind} question needs a number; the answer gives {val!r}")
            return float(val)
        except (C.AnswerError, ConfigError, KeyError, ValueError, ZeroDivisionError) as exc:
            return exc if isinstance(exc, C.AnswerError) else C.AnswerError(
                "; ".join(exc.problems) if isinstance(exc, ConfigError) else str(exc))

    def check(self, step: str, question: str, answer: Any, lang: str = "pt", attempt: int = 1,
              extra: dict | None = None, expected: Any = None, values: dict | None = None,
              tries: int | None = None) -> Feedback:
        """Check a student's answer (a number or text for number/measure; a choice id for choice).

        ``attempt`` (1, 2, ...) selects the hint shown after a wrong answer; ``tries`` (1 + the wrong tries
        before, as the ``attempts`` limit counts them; default ``attempt``) the points of a right one
        (:meth:`points_for`); ``values`` (the student's draw, :meth:`values_for`) and ``extra`` overrides (the
        settings the student chose, a question's ``own``) make the expected value that of the student's own
        configuration.
        """
        lang = "en" if lang == "en" else "pt"
        cq = self.questions.get((step, question))
        if cq is None:
            raise KeyError(f"worksheet {self.id}: no question '{step}/{question}'")
        q = cq.q
        if expected is None:  # else given: a measurement on the student's own session
            expected = self.expected(step, question, extra, values)
        hint = None
        if q.hints is not None:
            hs = q.hints.get(lang)
            hint = hs[min(max(attempt, 1), len(hs)) - 1] if hs else None
        explain = q.explain.get(lang) if q.explain else None
        worth = self.points_for(q, tries or attempt)  # a right answer's points at this try
        if q.kind == "text":  # stored for the instructor, who grades it by hand: neither right nor wrong yet
            return Feedback(question, q.kind, False, str(answer), None, message=_MSG("text_pending", lang))
        if q.kind == "controller":
            passed, lines, summary = grade(self, step, q, str(answer), lang, values)
            if passed is None:  # refused by the language: not an attempt at the criteria
                return Feedback(question, q.kind, False, answer, None, valid=False, message="\n".join(lines))
            return Feedback(question, q.kind, passed, answer, None, message="\n".join([summary, *lines]),
                            hint=None if passed else hint, explain=explain if passed else None,
                            points=worth if passed else 0.0)
        if q.kind == "choice":
            ids = [c.id for c in q.choices]
            g = str(answer).strip()
            if g not in ids:
                return Feedback(question, q.kind, False, g, expected, valid=False,
                                message=_MSG("choice_bad", lang).format(g=g, ids=", ".join(ids)))
            ok = g == expected
            return Feedback(question, q.kind, ok, g, expected, message=_MSG("ok" if ok else "choice_no", lang),
                            hint=None if ok else hint, explain=explain if ok else None, points=worth if ok else 0.0)
        try:
            v = parse_number(answer)
        except ValueError as exc:
            return Feedback(question, q.kind, False, answer, expected, valid=False,
                            message=_MSG("nan", lang).format(e=getattr(exc, lang, exc)))  # the student's language only
        e = float(expected)
        tol = q.rel_tol * abs(e) + q.abs_tolerance
        ok = abs(v - e) <= tol
        rel = (v - e) / abs(e) if e != 0 else None
        direction = None if abs(v - e) <= tol else ("high" if v > e else "low")

        tol_txt = f"{format_number(q.rel_tol * 100, lang, 6)} %" + (
            f" + {format_number(q.abs_tolerance, lang, 6)} {q.unit}" if q.abs_tolerance else "")
        if ok:
            msg = _MSG("ok_near" if v != e else "ok", lang).format(tol=tol_txt)
            return Feedback(question, q.kind, True, v, e, rel, None, None, msg, None, explain, worth)
        # The student reads a direction and a band, never a number to divide by. The "sign is wrong" hint stays: it carries
        # no number, and is given only when the magnitude is right (the student did the work) or with the
        # magnitude's band. The "differs by a factor of about 1000: check the units" hint went: with the
        # factor named, given / 1000 is the expected value within any tolerance under 2 %, and even an
        # unnamed "round factor" narrows it to a handful of candidates. ``factor`` is kept on the object
        # (the instructor's side), never in the message.
        factor = None
        if e == 0:
            msg = _MSG("high_3" if v > e else "low_3", lang)
        elif v != 0 and (v > 0) != (e > 0):
            if abs(abs(v) - abs(e)) <= tol:
                msg = _MSG("sign", lang).strip()
            else:
                k = _band(v, e) + (0 if abs(v) > abs(e) else 3)
                msg = _MSG("sign_size", lang).strip().format(band=_MSG("band", lang)[k])
        else:
            msg = _MSG(f"{direction}_{_band(v, e) + 1}", lang)
        # a round factor (a unit or formula slip) is plausible where the student computes a number, not where
        # they read one off the lab (a measurement 28 % off is no slip of sqrt(2))
        if e != 0 and msg != _MSG("sign", lang).strip() and q.kind == "number":
            ratio = abs(v / e) if v != 0 else 0.0
            for f, _name in _FACTORS:
                for r in (f, 1 / f):
                    if ratio and abs(ratio / r - 1) < max(2 * q.rel_tol, 0.02):
                        factor = r
                        break
                if factor:
                    break
        if e != 0:
            msg += _MSG("tol", lang).format(tol=tol_txt)
        return Feedback(question, q.kind, False, v, e, rel, direction, factor, msg, hint, None, 0.0)

    def attempts_allowed(self, q: Question) -> int | None:
        """Wrong tries allowed on a question (submissions for a text question): its own, else the worksheet's;
        a choice between two options (sim/não) one, where the author set none: its second try is no answer
        of the student's but the other option."""
        if q.attempts is not None or self.header.attempts is not None:
            return q.attempts if q.attempts is not None else self.header.attempts
        return 1 if q.kind == "choice" and len(q.choices) == 2 else None

    def points_scale(self, q: Question) -> list[float] | None:
        """The fractions of a question's points for a right answer at try 1, 2, ... (the last holds on), None for
        full points at any try: its own ``points_per_attempt``, else the worksheet's; where the author set
        none, a choice's fall linearly to 0 after (options - 1) wrong tries ([1, 0.5, 0] for three options), so
        that going through the options blindly earns half the points on average, whatever their number; a
        number's answer is not one of a few options, so it keeps full points unless the author sets a scale
        (or ``attempts``) against bisection on the feedback. A text question is graded by hand (None)."""
        if q.kind == "text":
            return None
        scale = q.points_per_attempt if q.points_per_attempt is not None else self.header.points_per_attempt
        if scale is None and q.kind == "choice":
            n = len(q.choices)
            scale = [1 - k / (n - 1) for k in range(n)]
        return None if scale is None or all(f == 1 for f in scale) else list(scale)

    def points_for(self, q: Question, tries: int) -> float:
        """The points of a right answer at try ``tries`` (1, 2, ...): the question's, times its scale's fraction."""
        return scaled_points(q.points, self.points_scale(q), tries)

    # -- measurements in the student's own session -------------------------------------------
    def measurement(self, step: str, question: str, values: dict | None = None, extra: dict | None = None) -> dict | None:
        """What a measure question reads in the lab: ``{"what", "window", "f_min", "readout", "wanted"}``.

        ``what`` is the measurement (:mod:`maglev.measurements`) the answer names, ``window`` the
        time window [t0, t1] s it is taken over (the answer's, else the run figure's own), ``wanted``
        the settings the student's session must run with (the step's and the answer's). None for a
        question whose answer is not a measurement of a run.
        """
        cq = self.questions.get((step, question))
        if cq is None or cq.q.kind != "measure" or cq.q.spec is None:
            return None
        spec = cq.q.spec
        what = spec.simulate if spec.simulate is not None else spec.compute
        if what is None or not known(what):
            return None
        cfg = self.config(step, {**spec.set, **(extra or {})}, values)
        duration = spec.duration or self.header.duration or cfg.duration
        if spec.window:
            window = (spec.window[0], spec.window[1] if len(spec.window) > 1 else duration)
        else:
            window = default_window(what, duration, cfg.metrics.t_start)
        r = readout_of(what, spec.f_min)
        return {"what": what, "window": [float(window[0]), float(window[1])], "f_min": spec.f_min,
                "scale": spec.scale, "readout": r.key if r is not None else None,
                "wanted": self.overrides(step, {**spec.set, **(extra or {})}, values)}

    # -- reproductions ---------------------------------------------------------------------------
    def reproduce(self, step: str) -> dict | None:
        """The figure/table a step reproduces from the engine (computed on first use, then kept)."""
        s = self.step(step)
        if s.reproduce is None:
            return None
        with self._lock:
            if step not in self._reproduced:
                self._reproduced[step] = C.reproduce(s.reproduce, self.config(step))
            return self._reproduced[step]

    # -- for the browser -------------------------------------------------------------------------
    def to_json(self, lang: str = "pt", answers: bool = False) -> dict:
        """Everything the web page needs in one language; expected answers only with ``answers=True``.

        Texts are Markdown with LaTeX intact; ``*_segments`` split them into text and math pieces.
        """
        lang = "en" if lang == "en" else "pt"
        h = self.header

        def txt(t):
            return {"markdown": t, "segments": math_segments(t)}

        steps = []
        for s in h.steps:
            qs = []
            for q in s.questions:
                cq = self.questions.get((s.id, q.id))
                item = {"id": q.id, "kind": q.kind, "prompt": txt(q.prompt.get(lang)), "unit": q.unit,
                        "tolerance": q.rel_tol, "abs_tolerance": q.abs_tolerance, "readout": q.readout,
                        "points": q.points, "n_hints": len(q.hints.get(lang)) if q.hints else 0,
                        "choices": [{"id": c.id, "label": txt(c.label.get(lang))} for c in q.choices]}
                if q.kind == "controller":
                    item.update(output=q.output, starter=q.starter,
                                criteria=[criterion_label(c, lang) for c in q.criteria])
                if q.kind == "text":
                    item["max_length"] = q.max_length
                item["attempts"] = self.attempts_allowed(q)
                item["points_per_attempt"] = self.points_scale(q)
                if q.own:
                    item["own"] = {k: list(v) for k, v in q.own.items()}
                if answers and q.kind == "controller":
                    item["solution"] = q.solution_text()
                if answers and cq is not None:
                    item["expected"] = cq.expected
                    item["error"] = cq.error
                    item["overrides"] = cq.overrides
                qs.append(item)
            steps.append({"id": s.id, "title": s.title.get(lang), "text": txt(self.text(s.id, lang)),
                          "do": s.do.get(lang) if s.do else [], "set": s.set,
                          "open": self.open_controls(s.id), "reproduce": s.reproduce,
                          "reproduce_title": C.REPRODUCTION_TITLES.get(s.reproduce, {}).get(lang) if s.reproduce else None,
                          "questions": qs})
        return {"id": h.id, "lang": lang, "title": h.title.get(lang), "source": h.source, "section": h.section if isinstance(h.section, str) else h.section.get(lang),
                "preset": h.preset, "open": list(h.open), "locked": list(h.locked), "set": dict(h.set),
                "summary": h.summary.get(lang) if h.summary else None,
                "due": h.due.isoformat() if h.due else None,
                "vary": sorted(h.vary),
                "intro": txt(self.text("intro", lang)), "steps": steps, "digest": self.digest,
                "file": self.path.name}


def scaled_points(points: float, scale: list[float] | None, tries: int) -> float:
    """``points`` times the fraction of ``scale`` (None: full points) for try ``tries``; the last holds on."""
    if scale is None:
        return points
    return round(points * scale[min(max(tries, 1), len(scale)) - 1], 6)  # a third of a point: 0.333333


def _pick(how: str, vals: dict) -> str:
    if how == "true":
        good = [k for k, v in vals.items() if bool(v)]
        if len(good) != 1:
            raise C.AnswerError(f"pick = 'true' needs exactly one true option; the values are {vals}")
        return good[0]
    for k, v in vals.items():
        if isinstance(v, (bool, str)):
            raise C.AnswerError(f"pick = '{how}' needs numbers; option '{k}' gives {v!r}")
    ordered = sorted(vals.items(), key=lambda kv: kv[1], reverse=(how == "max"))
    if len(ordered) > 1 and ordered[0][1] == ordered[1][1]:
        raise C.AnswerError(f"pick = '{how}': options '{ordered[0][0]}' and '{ordered[1][0]}' tie at {ordered[0][1]:g}")
    return ordered[0][0]


def _choice_id(q: Question, val: Any) -> str:
    ids = [c.id for c in q.choices]
    if isinstance(val, bool):
        for yes, no in (("yes", "no"), ("sim", "nao"), ("true", "false")):
            if yes in ids and no in ids:
                return yes if val else no
        raise C.AnswerError(f"the answer is true/false: the choices must be 'yes' and 'no' (got {', '.join(ids)})")
    if isinstance(val, str):
        if val not in ids:
            raise C.AnswerError(f"the answer gives '{val}', which is not a choice id ({', '.join(ids)})")
        return val
    raise C.AnswerError(f"a choice answer must give a choice id or true/false, not {val!r}")


# ------------------------------------------------------------------------------------------
# loading
# ------------------------------------------------------------------------------------------
REFERENCE = ("; the lists of presets, controls, readouts and computations: maglev-lab labs reference",
             "; as listas de presets, controles, leituras e cálculos: maglev-lab labs reference")


def _config_keys_problems(ws: Worksheet) -> list[str]:
    """Presets, controls and starting values that do not exist or do not validate, with their lines."""
    P = ws.parsed
    h = ws.header
    pt = is_portuguese(P.header)
    out = []
    if h.preset not in list_presets():
        en, ptt = did_you_mean(h.preset, list_presets())
        if "did you" in en:
            en, ptt = en + f" (allowed: {', '.join(list_presets())})", ptt + f" (permitidos: {', '.join(list_presets())})"
        out.append(f"{P.where(('preset',))}: " + say(f"preset: unknown preset '{h.preset}'{en}{REFERENCE[0]}",
                                                     f"preset: preset desconhecido '{h.preset}'{ptt}{REFERENCE[1]}", pt))
        return out
    base = load_config(h.preset).model_dump(mode="json")

    def exists(key: str) -> bool:
        cur: Any = base
        for part in key.split("."):
            if not isinstance(cur, dict) or part not in cur:
                return False
            cur = cur[part]
        return not isinstance(cur, dict)

    leaves = _leaves(base)

    def unknown_key(loc, where_en, where_pt, k, what_en="a field of the configuration",
                    what_pt="um campo da configuração"):
        en, ptt = did_you_mean(k, leaves)
        out.append(f"{P.where(loc)}: " + say(f"{where_en}'{k}' is not {what_en}{en}",
                                             f"{where_pt}'{k}' não é {what_pt}{ptt}", pt))

    def check_keys(keys, loc, what, what_pt=None):
        for j, k in enumerate(keys):
            if not exists(k):
                unknown_key(loc + (j,), f"{what}: ", f"{what_pt or what}: ", k, "a control of the configuration",
                            "um controle da configuração")

    def drop_reported(problems, bad):  # one line per mistake: the key is already reported above
        return [p for p in problems if p.split(":")[0].strip() not in bad]

    check_keys(h.open, ("open",), "open")
    check_keys(h.locked, ("locked",), "locked")
    bad = [k for k in h.set if not exists(k)]
    for k in bad:
        unknown_key(("set", k), "set: ", "set: ", k)
    try:
        load_config(h.preset, overrides=h.set)
    except ConfigError as exc:
        for prob in drop_reported(exc.problems, bad):
            key = prob.split(":")[0]
            out.append(f"{P.where(('set', key))}: " + say(f"set: {prob}", f"set: {pt_words(prob)}", pt))
        return out
    for si, s in enumerate(h.steps):
        sen, spt = where_name(P.header, ("steps", si))
        check_keys(s.open, ("steps", si, "open"), f"{sen}: open", f"{spt}: open")
        check_keys(s.close, ("steps", si, "close"), f"{sen}: close", f"{spt}: close")
        for j, k in enumerate(s.close):
            if exists(k) and k not in h.open:
                out.append(f"{P.where(('steps', si, 'close', j))}: " + say(
                    f"{sen}: close: '{k}' is not in the header's open: there is nothing to close"
                    + (" (this step opens it too)" if k in s.open else ""),
                    f"{spt}: close: '{k}' não está em open do cabeçalho: não há o que fechar"
                    + (" (e esta etapa também o abre)" if k in s.open else ""), pt))
        bad = [k for k in s.set if not exists(k)]
        for k in bad:
            unknown_key(("steps", si, "set", k), f"{sen}: set: ", f"{spt}: set: ", k)
        try:
            ws.config(s.id)
        except ConfigError as exc:
            out += [f"{P.where(('steps', si, 'set'))}: " + say(f"{sen}: {p}", f"{spt}: {pt_words(p)}", pt)
                    for p in drop_reported(exc.problems, bad)]
        for qi, q in enumerate(s.questions):
            ids = [c.id for c in q.choices]
            if q.fixed is not None and q.fixed not in ids:
                qen, qpt = where_name(P.header, ("steps", si, "questions", qi))
                en, ptt = did_you_mean(q.fixed, ids)
                out.append(f"{P.where(('steps', si, 'questions', qi, 'answer'))}: " + say(
                    f"{qen}: answer: '{q.fixed}' is not the id of a choice{en}",
                    f"{qpt}: answer: '{q.fixed}' não é o id de uma alternativa{ptt}", pt))
            specs = [("answer", q.spec)] + [(f"choices.{c.id}.value", c.value) for c in q.choices]
            qen, qpt = where_name(P.header, ("steps", si, "questions", qi))
            for name, spec in specs:
                if spec is None:
                    continue
                for k in spec.set:
                    if not exists(k):
                        unknown_key(("steps", si, "questions", qi, "answer"), f"{qen}: {name}.set: ",
                                    f"{qpt}: {name}.set: ", k)
                if spec.compute is not None and spec.compute not in C.COMPUTATIONS:
                    en, ptt = did_you_mean(spec.compute, C.COMPUTATIONS, show_all=len(C.COMPUTATIONS))
                    out.append(f"{P.where(('steps', si, 'questions', qi, 'answer'))}: "
                               + say(f"{qen}: {name}: unknown computation '{spec.compute}'{en}",
                                     f"{qpt}: {name}: cálculo desconhecido '{spec.compute}'{ptt}", pt))
        if s.reproduce is not None and s.reproduce not in C.REPRODUCTIONS:
            en, ptt = did_you_mean(s.reproduce, C.REPRODUCTIONS)
            out.append(f"{P.where(('steps', si, 'reproduce'))}: " + say(
                f"{sen}: reproduce: unknown figure or table '{s.reproduce}'{en}",
                f"{spt}: reproduce: figura ou tabela desconhecida '{s.reproduce}'{ptt}", pt))
    return out


def _vary_problems(ws: Worksheet) -> list[str]:
    """The header's ``vary`` and the questions' ``own``: keys that exist, values the configuration accepts at
    every extreme, a name the student reads, and no other place that would set or free a varied value."""
    P, h = ws.parsed, ws.header
    pt = is_portuguese(P.header)
    out: list[str] = []
    ref = ws.config()
    elsewhere = {("open",): h.open}
    for si, s in enumerate(h.steps):
        elsewhere[("steps", si, "open")] = s.open
        elsewhere[("steps", si, "set")] = list(s.set)
        for qi, q in enumerate(s.questions):
            specs = [q.spec] + [c.value for c in q.choices]
            elsewhere[("steps", si, "questions", qi)] = [k for sp in specs if sp is not None for k in sp.set] + list(q.own)
    for key, var in h.vary.items():
        loc = ("vary", key)
        try:
            reference = config_value(ref, key)
        except KeyError:
            en, ptt = did_you_mean(key, _leaves(ref.model_dump(mode="json")))
            out.append(f"{P.where(loc)}: " + say(f"vary: '{key}' is not a field of the configuration{en}",
                                                 f"vary: '{key}' não é um campo da configuração{ptt}", pt))
            continue
        if var.among is None and (isinstance(reference, bool) or not isinstance(reference, (int, float))):
            out.append(f"{P.where(loc)}: " + say(f"vary: '{key}' is not a number (it is {reference!r}): use among = [...]",
                                                 f"vary: '{key}' não é um número (vale {reference!r}): use among = [...]", pt))
            continue
        if var.scale is not None and not reference:
            out.append(f"{P.where(loc)}: " + say(f"vary: '{key}' is 0 here: scale multiplies it; use range = [lo, hi]",
                                                 f"vary: '{key}' vale 0 aqui: scale o multiplica; use range = [lo, hi]", pt))
            continue
        for corner in var.corners(reference):
            try:
                load_config(ws.preset, overrides={**h.set, key: corner})
            except ConfigError as exc:
                out.append(f"{P.where(loc)}: " + say(f"vary: a student could get {key} = {corner!r}, which the configuration"
                                                     f" refuses: {'; '.join(exc.problems)}",
                                                     f"vary: um aluno pode receber {key} = {corner!r}, que a configuração"
                                                     f" recusa: {'; '.join(exc.problems)}", pt))
                break
        if var.name is None and any_control(key) is None:
            out.append(f"{P.where(loc)}: " + say(
                f"vary: the lab has no control for '{key}': name it as the student reads it, name.pt = '...',"
                " name.en = '...' (and unit = '...', factor = ... for the unit shown)",
                f"vary: o laboratório não tem controle para '{key}': dê o nome que o aluno lê, name.pt = '...',"
                " name.en = '...' (e unit = '...', factor = ... para a unidade mostrada)", pt))
        for where, keys in elsewhere.items():
            if key in keys:
                out.append(f"{P.where(where)}: " + say(
                    f"'{key}' varies per student (vary): it is fixed for each student, so it cannot also be opened"
                    " or set here", f"'{key}' varia por aluno (vary): é fixo para cada aluno, e não pode também ser"
                    " aberto ou definido aqui", pt))
    for si, s in enumerate(h.steps):
        for qi, q in enumerate(s.questions):
            for key, (lo, hi) in q.own.items():
                loc = ("steps", si, "questions", qi, "own")
                name = f"question '{s.id}/{q.id}': own: '{key}'"
                name_pt = f"pergunta '{s.id}/{q.id}': own: '{key}'"
                if key not in ws.open_controls(s.id):
                    out.append(f"{P.where(loc)}: " + say(
                        f"{name} is not open in this step: the student could not choose it (add it to open)",
                        f"{name_pt} não está aberto nesta etapa: o aluno não poderia escolhê-lo (inclua em open)", pt))
                    continue
                for v in (lo, hi):
                    try:
                        ws.config(s.id, {key: v})
                    except ConfigError as exc:
                        out.append(f"{P.where(loc)}: " + say(f"{name}: {v:g} is refused: {'; '.join(exc.problems)}",
                                                             f"{name_pt}: {v:g} é recusado: {'; '.join(exc.problems)}", pt))
                        break
    return out


def _range_warnings(ws: Worksheet, pt: bool) -> list[str]:
    """Settings (the header's and the steps' ``set``) outside the range their control offers in the lab:
    ``"sampling.f0" = 2.0`` meant 2 kHz, a slip the configuration accepts and the student cannot reproduce."""
    P, h = ws.parsed, ws.header
    out = []
    places = [(("set",), h.set, None)] + [(("steps", si, "set"), s.set, s.id) for si, s in enumerate(h.steps)]
    for loc, values, step in places:
        try:
            cfg = ws.config(step)
        except ConfigError:
            continue
        for key, v in values.items():
            c = control_for(cfg, key)
            if c is None or isinstance(v, bool) or not isinstance(v, (int, float)) or c.kind not in ("slider", "number"):
                continue
            lo, hi = c.range(cfg)
            shown = float(v) * c.scale
            if (lo is None or shown >= lo * (1 - 1e-9)) and (hi is None or shown <= hi * (1 + 1e-9)):
                continue
            rng_pt = f"{format_number(lo, 'pt') if lo is not None else '−∞'} a {format_number(hi, 'pt') if hi is not None else '∞'} {c.unit}".strip()
            rng_en = f"{format_number(lo, 'en') if lo is not None else '-inf'} to {format_number(hi, 'en') if hi is not None else 'inf'} {c.unit}".strip()
            en_where, pt_where = where_name(P.header, loc)
            far = (lo is not None and lo > 0 and 0 <= shown < lo / 10) or (hi is not None and hi > 0 and shown > 10 * hi)
            why_en = (f": a unit slip? (the value is in SI units; the lab shows it x {c.scale:g})" if far else
                      ": a student who moves the control cannot come back to it")
            why_pt = (f": um erro de unidade? (o valor vai em unidades SI; o laboratório o mostra x {c.scale:g})" if far
                      else ": o aluno que mexer no controle não consegue voltar a ele")
            out.append(f"{P.where(loc + (key,))}: " + say(
                f"{en_where}: '{key}' = {format_number(shown, 'en')} {c.unit} is outside the range of the control"
                f" '{c.en}' ({rng_en}){why_en}",
                f"{pt_where}: '{key}' = {format_number(shown, 'pt')} {c.unit} está fora da faixa do controle '{c.pt}'"
                f" ({rng_pt}){why_pt}", pt))
    return out


_PREFIX = {"m": 1e3, "µ": 1e6, "u": 1e6, "μ": 1e6, "n": 1e9, "k": 1e-3, "M": 1e-6}
_UNIT_RE = re.compile(r"^([mµuμnkM])(s|A|V|m|N|W|H|Hz|Ω|F)(²|³|\^2|\^3)?$")


def _unit_warnings(ws: Worksheet, pt: bool) -> list[str]:
    """A number question asked in a prefixed unit (ms, mA, kHz) whose answer has no ``scale``: every source
    gives SI units, so the expected value is 1000 times off what the student computes."""
    P, h = ws.parsed, ws.header
    out = []
    for si, s in enumerate(h.steps):
        for qi, q in enumerate(s.questions):
            spec = q.spec
            m = _UNIT_RE.match((q.unit or "").replace(" ", ""))
            if q.kind != "number" or spec is None or m is None or spec.greater_than is not None or spec.less_than is not None:
                continue
            power = {"²": 2, "^2": 2, "³": 3, "^3": 3}.get(m.group(3) or "", 1)
            want = _PREFIX[m.group(1)] ** power
            if math.isclose(spec.scale, want, rel_tol=1e-9):
                continue
            base = m.group(2) + (m.group(3) or "")
            out.append(f"{P.where(('steps', si, 'questions', qi, 'unit'))}: " + say(
                f"question '{s.id}/{q.id}': the answer is computed in {base} (SI) and asked in {q.unit} with"
                f" scale = {spec.scale:g}: for {q.unit}, scale = {want:g} in the answer",
                f"pergunta '{s.id}/{q.id}': a resposta é calculada em {base} (SI) e pedida em {q.unit} com"
                f" scale = {spec.scale:g}: para {q.unit}, use scale = {want:g} na resposta", pt))
    return out


def _leaves(d: dict, prefix: str = "") -> list[str]:
    """The dotted keys of a configuration's JSON (``plant.mass``, ...)."""
    out = []
    for k, v in d.items():
        out += _leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def _corner_problems(ws: Worksheet) -> list[str]:
    """Every expected answer computed at two corners of what students can get: the header's ``vary`` all at
    its lowest and all at its highest (``among``: its first and its last item), each with the question's ``own``
    range at its ends. A mixed draw is not computed: an answer that breaks only there is met by its student."""
    h = ws.header
    pt = is_portuguese(ws.parsed.header)
    corners: list[dict] = [{}]
    if h.vary:
        ends = {k: v.corners(ws.reference_value(k)) for k, v in h.vary.items()}
        corners = [{k: c[0] for k, c in ends.items()}, {k: c[-1] for k, c in ends.items()}]
    out = []
    for si, s in enumerate(h.steps):
        for qi, q in enumerate(s.questions):
            if q.kind in ("text", "controller") or not (h.vary or q.own):
                continue
            owns = [{}] if not q.own else [{k: r[0] for k, r in q.own.items()}, {k: r[1] for k, r in q.own.items()}]
            for values in corners:
                for extra in owns:
                    try:
                        ws.expected(s.id, q.id, extra, values)
                    except C.AnswerError as exc:
                        at = ", ".join(f"{k} = {v!r}" for k, v in {**values, **extra}.items())
                        out.append(f"{ws.parsed.where(('steps', si, 'questions', qi, 'answer'))}: " + say(
                            f"question '{s.id}/{q.id}': the expected answer cannot be computed at {at}: {exc}",
                            f"pergunta '{s.id}/{q.id}': a resposta esperada não pode ser calculada com {at}: {exc}",
                            pt))
                        break
                else:
                    continue
                break
    return out


_KEY_IN_TEXT_RE = re.compile(r"(?<![\w.\\])([a-z_]+\.[a-z_][a-z0-9_]*)(?![\w(])")
_NUMBER_RE = re.compile(r"(?<![\w^_{])([-−]?\d+(?:(?:[.,]|\{,\})\d+)?)\s*(?:(?:\\times|×|x|\\cdot|·)\s*10\s*\^?\s*\{?\s*([-−⁻]?[\d⁰¹²³⁴⁵⁶⁷⁸⁹]+)\s*\}?)?")
_SUP = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻−", "0123456789--")


def numbers_in(text: str) -> list[float]:
    """The numbers a text shows, read as a student reads them: ``16,211``, ``2{,}5237\\times10^{-2}``, ``1.3×10⁻⁶``."""
    out = []
    for m in _NUMBER_RE.finditer(text):
        mant = m.group(1).replace("{,}", ".").replace(",", ".").replace("−", "-")
        try:
            v = float(mant)
            if m.group(2):
                v *= 10.0 ** int(m.group(2).translate(_SUP))
        except (ValueError, OverflowError):
            continue
        out.append(v)
    return out


def _lab_problems(ws: Worksheet) -> list[str]:
    """What a student could not do through the lab's screen, or would find already answered.

    * every key the worksheet opens has a control in its preset's lab (:mod:`maglev.controls`);
    * texts name controls by their labels, never by raw configuration keys;
    * a measure question names a line of the lab's Measurements panel (:mod:`maglev.measurements`)
      that shows its answer's measurement;
    * a step shows no value, before its questions, that one of its questions asks for (within the
      question's tolerance): its text, its "do" list and the prompts of its questions.
    """
    P, h = ws.parsed, ws.header
    out: list[str] = []
    cfgs = {s.id: ws.config(s.id) for s in h.steps}

    pt = is_portuguese(P.header)

    def has_control(key: str) -> bool:
        return any(control_for(cfg, key) is not None for cfg in cfgs.values())

    def no_control(loc, k, en_where="", pt_where=""):
        keys = {c.key for cfg in cfgs.values() for c in controls_for(cfg)}
        en, ptt = did_you_mean(k, keys)
        if "did you" not in en:
            en = ptt = ""
        others = [name for name in list_presets() if control_for(load_config(name), k) is not None]
        en += f" (the presets whose lab has it: {', '.join(others)})" if others else ""
        ptt += f" (presets cujo laboratório o tem: {', '.join(others)})" if others else ""
        out.append(f"{P.where(loc)}: " + say(
            f"{en_where}open: '{k}' has no control in the lab of preset '{h.preset}': a student could not change it"
            f"{en}; the controls of each preset: maglev-lab labs reference",
            f"{pt_where}open: '{k}' não tem controle no laboratório do preset '{h.preset}': o aluno não poderia"
            f" mudá-lo{ptt}; os controles de cada preset: maglev-lab labs reference", pt))

    for j, k in enumerate(h.open):
        if not has_control(k):
            no_control(("open", j), k)
    for si, s in enumerate(h.steps):
        sen, spt = where_name(P.header, ("steps", si))
        for j, k in enumerate(s.open):
            if not has_control(k):
                no_control(("steps", si, "open", j), k, f"{sen}: ", f"{spt}: ")
    fields = set()

    def walk_fields(model, prefix=""):
        for name, f in model.model_fields.items():
            fields.add(prefix + name)
    walk_fields(Config)
    for si, s in enumerate(h.steps):
        texts = [(("steps", si, "do"), d) for d in (s.do.pt + s.do.en if s.do else [])]
        texts += [(("steps", si, "questions", qi, "prompt"), t) for qi, q in enumerate(s.questions)
                  for t in (q.prompt.pt, q.prompt.en)]
        for loc, text in texts:
            for m in _KEY_IN_TEXT_RE.finditer(text):
                key = m.group(1)
                if key.split(".")[0] in fields and any_control(key) is not None:
                    sen, spt = where_name(P.header, loc)
                    out.append(f"{P.where(loc)}: " + say(
                        f"{sen}: the text names the raw key '{key}'; name the control as the lab shows it:"
                        f" '{any_control(key).pt}' / '{any_control(key).en}'",
                        f"{spt}: o texto usa a chave crua '{key}'; chame o controle como o laboratório o mostra:"
                        f" '{any_control(key).pt}' / '{any_control(key).en}'", pt))
        for qi, q in enumerate(s.questions):
            loc = ("steps", si, "questions", qi)
            if q.readout is not None and q.readout not in READOUT_BY_KEY or q.kind == "measure" and q.readout is None:
                en, ptt = (did_you_mean(q.readout, READOUT_BY_KEY) if q.readout is not None else
                           (f"; valid: {', '.join(READOUT_BY_KEY)}", f"; válidos: {', '.join(READOUT_BY_KEY)}"))
                out.append(f"{P.where(loc + ('readout',))}: " + say(
                    f"question '{s.id}/{q.id}': readout '{q.readout}' is not a line of the lab's Measurements panel{en}",
                    f"pergunta '{s.id}/{q.id}': readout '{q.readout}' não é uma linha do painel Medições do"
                    f" laboratório{ptt}", is_portuguese(P.header)))
                continue
            if q.kind == "measure":
                spec = q.spec
                what = spec.simulate if spec.simulate is not None else spec.compute
                r = readout_of(what or "", spec.f_min)
                if r is None or r.key != q.readout:
                    out.append(f"{P.where(loc + ('answer',))}: " + say(
                        f"question '{s.id}/{q.id}': the answer measures '{what}', which the panel line '{q.readout}'"
                        f" ({READOUT_BY_KEY[q.readout].what}) does not show"
                        + (f"; use readout = '{r.key}'" if r is not None else "; the panel shows no such measurement"),
                        f"pergunta '{s.id}/{q.id}': a resposta mede '{what}', que a linha '{q.readout}' do painel"
                        f" ({READOUT_BY_KEY[q.readout].what}) não mostra"
                        + (f"; use readout = '{r.key}'" if r is not None else "; o painel não mostra esta medição"), pt))
                elif _unit(q.unit) != _unit(r.unit) or not math.isclose(spec.scale, r.scale):
                    out.append(f"{P.where(loc + ('unit',))}: " + say(
                        f"question '{s.id}/{q.id}': the Measurements panel shows '{q.readout}' in {r.unit or 'no unit'}"
                        f" (the SI value x {r.scale:g}); ask for it in that unit: unit = '{r.unit}' and scale ="
                        f" {r.scale:g} in the answer",
                        f"pergunta '{s.id}/{q.id}': o painel Medições mostra '{q.readout}' em {r.unit or 'sem unidade'}"
                        f" (o valor SI x {r.scale:g}); peça nessa unidade: unit = '{r.unit}' e scale = {r.scale:g}"
                        " na resposta", pt))
                elif not set(r.signals) <= set(_signals_of(cfgs[s.id])):
                    out.append(f"{P.where(loc + ('readout',))}: " + say(
                        f"question '{s.id}/{q.id}': the lab of preset '{h.preset}' records no {', '.join(r.signals)}",
                        f"pergunta '{s.id}/{q.id}': o laboratório do preset '{h.preset}' não registra"
                        f" {', '.join(r.signals)}", pt))
    return out


def _unit(u: str) -> str:
    """A unit as written in a worksheet (``m^2``) or on the panel (``m²``): one spelling."""
    return (u or "").replace("^2", "²").replace("^3", "³").replace(" ", "")


def _signals_of(cfg) -> tuple[str, ...]:
    return tuple(make_model(cfg).signals)


def giveaway_problems(ws: Worksheet) -> list[str]:
    """Values a step shows before its questions that one of its questions asks for (after computing)."""
    P, h = ws.parsed, ws.header
    out = []
    for si, s in enumerate(h.steps):
        shown = []
        for lang in LANGS:
            shown.append((P.section_lines.get((s.id, lang), P.line_of(("steps", si))), ws.text(s.id, lang)))
        if s.do:
            shown += [(P.line_of(("steps", si, "do")), d) for d in s.do.pt + s.do.en]
        for qi, q in enumerate(s.questions):
            shown += [(P.line_of(("steps", si, "questions", qi, "prompt")), t) for t in (q.prompt.pt, q.prompt.en)]
        for qi, q in enumerate(s.questions):
            cq = ws.questions.get((s.id, q.id))
            if cq is None or q.kind == "choice" or not isinstance(cq.expected, float) or cq.error:
                continue
            e = cq.expected
            if e == 0 or (float(e).is_integer() and abs(e) < 100):
                continue  # a small count ("3 contacts") is no give-away among a text's numbers
            tol = q.rel_tol * abs(e) + q.abs_tolerance
            for line, text in shown:
                hit = next((v for v in numbers_in(text) if abs(v - e) <= tol and v != 0), None)
                if hit is not None:
                    out.append(f"{P.path}:{line}: " + say(
                        f"step '{s.id}' shows {hit:g} before question '{s.id}/{q.id}' asks for it (expected {e:.5g});"
                        " move it to the question's explanation or a later step",
                        f"a etapa {si + 1} '{s.id}' mostra {hit:g} antes de a pergunta '{s.id}/{q.id}' pedi-lo"
                        f" (esperado {e:.5g}); passe-o para a explicação da pergunta ou para uma etapa seguinte",
                        is_portuguese(P.header)))
                    break
    return out


def _text_problems(ws: Worksheet) -> list[str]:
    P, h = ws.parsed, ws.header
    pt = is_portuguese(P.header)
    out = []
    known = {"intro"} | {s.id for s in h.steps}
    for (sec, lang), line in P.section_lines.items():
        if sec not in known:
            en, ptt = did_you_mean(sec, known)
            out.append(f"{P.path}:{line}: " + say(f"text for '{sec}', which is not a step id{en}",
                                                  f"texto de '{sec}', que não é o id de uma etapa{ptt}", pt))
    for sec in known:
        have = [lg for lg in LANGS if (sec, lg) in P.sections and P.sections[(sec, lg)].strip()]
        if sec == "intro" and not have:
            continue
        for lg in LANGS:
            if lg not in have:
                other = [l2 for l2 in have if l2 != lg]
                where = P.section_lines.get((sec, other[0])) if other else None
                line = where if where else P.line_of(("steps",))
                out.append(f"{P.path}:{line}: " + say(f"missing translation: no text '::: {sec} {lg}'",
                                                      f"falta a tradução: não há texto '::: {sec} {lg}'", pt))
    for (sec, lang), body in P.sections.items():
        prob = _dollar_problem(body)
        if prob:
            out.append(f"{P.path}:{P.section_lines[(sec, lang)]}: " + say(
                f"the text of '{sec}' ({lang}) {prob[0]}", f"o texto de '{sec}' ({lang}) {prob[1]}", pt))
    for loc, text in P.header_texts():
        prob = _escape_problem(text) or _dollar_problem(text)
        if prob:
            en, ptt = where_name(P.header, loc)
            out.append(f"{P.where(loc)}: " + say(f"{en}: {prob[0]}", f"{ptt}: {prob[1]}", pt))
    return out


def load_worksheet(path: str | Path, compute: bool = True) -> Worksheet:
    """Load, validate and (by default) compute the expected answers of one worksheet file.

    Raises :class:`LabError` (``file:line: ...`` problems) when the file cannot be used at all;
    problems that leave the worksheet usable (an answer that cannot be computed) are in
    ``worksheet.problems`` and make ``labs check`` fail.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LabError([f"{path}: cannot be read ({exc.strerror})"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise LabError([f"{path}:{line}: not UTF-8 text; save the file as UTF-8"]) from None
    parsed = split_file(text, str(path))
    header = validate_header(parsed)
    ws = Worksheet(path, parsed, header, hashlib.sha256(raw).hexdigest()[:16])

    problems = _config_keys_problems(ws) + _text_problems(ws) + asset_problems(parsed, path.parent)
    if not problems:
        problems = _vary_problems(ws) + list(dict.fromkeys(_lab_problems(ws)))  # a slip in both languages: one line
    if problems:
        raise LabError(problems)
    if compute:
        ws.compute_answers()
        ws.problems += giveaway_problems(ws) + _corner_problems(ws)
    return ws


# ------------------------------------------------------------------------------------------
# a folder of worksheets, reloaded when it changes
# ------------------------------------------------------------------------------------------
def folder_signature(directory: str | Path) -> str:
    """A fingerprint of the ``*.md`` worksheets in a folder (names, sizes, mtimes): it changes when any does."""
    d = Path(directory)
    h = hashlib.sha256()
    for p in sorted(d.glob("*.md")):
        try:
            st = p.stat()
        except OSError:
            continue
        h.update(f"{p.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


def duplicate_id_problem(ws: Worksheet, first: str | Path) -> str:
    """The line of a worksheet whose ``id`` the file ``first`` (earlier by file name) already has."""
    return f"{ws.parsed.where(('id',))}: " + say(
        f"id '{ws.id}' is also the id of {first}: the service serves only that one (the first by file name)"
        f" and not this file; give this one an id of its own",
        f"o id '{ws.id}' já é o de {first}: o serviço serve só aquele (o primeiro pela ordem dos nomes) e não"
        f" este arquivo; dê a este um id próprio", is_portuguese(ws.parsed.header))


class LabLibrary:
    """The worksheets of one folder for a service: ``refresh()`` reloads only the files that changed.

    >>> lib = LabLibrary("labs"); lib.refresh()
    >>> ws = lib.get("pabst-1-open-loop"); ws.check("unstable", "time", "0.12", lang="en")

    A file that fails to load keeps its error in ``errors`` (file name -> problems) and its previous
    good version, if any, stays served until it is fixed. Two files with one ``id``: the first by file
    name is served, each later one is not and its ``errors`` name both files (:meth:`_shadow`).
    """

    def __init__(self, directory: str | Path, compute: bool = True):
        self.directory = Path(directory)
        self.compute = compute
        self._files: dict[str, tuple[tuple, Worksheet]] = {}  # file name -> (stat key, worksheet)
        self._signature: str | None = None
        self.errors: dict[str, list[str]] = {}  # rebuilt by refresh: its files' problems and the shadowed ids
        self._problems: dict[str, list[str]] = {}  # file name -> problems of its last load
        self._shadowed: dict[str, str] = {}  # file name -> the file of the same id that is served instead
        self._warned_ids: dict[str, str] = {}
        self._warned: dict[str, tuple] = {}  # file name -> the stat key whose problems were logged
        self._lock = threading.RLock()

    def _warn(self, path: Path, key: tuple, problems: list[str], kept: bool) -> None:
        """Log a worksheet's problems once per change of its file (a refresh of an unchanged file is silent)."""
        if self._warned.get(path.name) == key:
            return
        self._warned[path.name] = key
        logging.getLogger("maglev.labs").warning(
            "worksheet %s has %d problem(s)%s: %s", path, len(problems),
            "; its last good version stays served" if kept else "", " | ".join(problems))

    def served(self, name: str) -> bool:
        """Is a version of the file ``name`` served (its last good one, when it now fails)?"""
        with self._lock:
            return name in self._files and name not in self._shadowed

    def changed(self) -> bool:
        """True when the folder's signature differs from the last refresh."""
        return folder_signature(self.directory) != self._signature

    def refresh(self, force: bool = False) -> list[str]:
        """Reload changed, new and removed files; returns the names of the files that were (re)loaded."""
        with self._lock:
            sig = folder_signature(self.directory)
            if sig == self._signature and not force:
                return []
            seen, reloaded = set(), []
            for p in sorted(self.directory.glob("*.md")):
                st = p.stat()
                key = (st.st_size, st.st_mtime_ns)
                seen.add(p.name)
                old = self._files.get(p.name)
                if old is not None and old[0] == key and not force:
                    continue
                try:
                    ws = load_worksheet(p, compute=self.compute)
                except LabError as exc:
                    self._problems[p.name] = exc.problems
                    self._warn(p, key, exc.problems, old is not None)
                    continue
                self._problems.pop(p.name, None)
                if ws.problems:
                    self._problems[p.name] = list(ws.problems)
                    self._warn(p, key, ws.problems, False)
                self._files[p.name] = (key, ws)
                reloaded.append(p.name)
            for name in list(self._files):
                if name not in seen:
                    del self._files[name]
            for name in list(self._problems):
                if name not in seen:
                    del self._problems[name]
            self._shadow()
            self._signature = sig
            return reloaded

    def _shadow(self) -> None:
        """Two files with one id: serve the first by file name, list each later one in ``errors`` naming it.

        Answers are stored by worksheet id, so two worksheets served under one id would mix their
        students' answers and grades; serving neither would take a worksheet away from a class for the
        mistake of a copy (``cp a.md a-v2.md``, the id left as it was). The file-name order is the same in
        every process and replica, and ``labs check`` reports the same pair."""
        first: dict[str, str] = {}
        shadowed: dict[str, str] = {}
        errors = {name: list(probs) for name, probs in self._problems.items()}
        for name, (_, ws) in sorted(self._files.items()):
            if ws.id not in first:
                first[ws.id] = name
                continue
            shadowed[name] = first[ws.id]
            line = duplicate_id_problem(ws, first[ws.id])
            if self._warned_ids.get(name) != first[ws.id]:  # logged once per pair, like _warn
                self._warned_ids[name] = first[ws.id]
                logging.getLogger("maglev.labs").warning("worksheet %s is not served: %s", self.directory / name, line)
            errors.setdefault(name, []).append(line)
        self._shadowed = shadowed
        self._warned_ids = {n: f for n, f in self._warned_ids.items() if n in shadowed}
        self.errors = errors

    def list(self) -> list[Worksheet]:
        """The loaded worksheets, in file-name order (refreshes first if the folder changed)."""
        self.refresh()
        with self._lock:
            return [ws for name, (_, ws) in sorted(self._files.items()) if name not in self._shadowed]

    def get(self, worksheet_id: str) -> Worksheet:
        self.refresh()
        with self._lock:
            for name, (_, ws) in self._files.items():
                if ws.id == worksheet_id and name not in self._shadowed:
                    return ws
        raise KeyError(f"no worksheet '{worksheet_id}' in {self.directory}")
