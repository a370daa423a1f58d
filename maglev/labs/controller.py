"""Grading a ``controller`` question: the student's law runs in the step's scenario, each criterion is
checked on that run, and the feedback names the criterion that failed and roughly by how much.

The run is the step's configuration (the worksheet's and the step's settings over the preset) with
the law in place of the digital controller, for the question's ``duration``. Nothing of it depends
on the student's live session: the same text gets the same grade.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import maglev
from maglev.config import ConfigError
from maglev.controls import format_number
from maglev.labs.compute import AnswerError, cached_simulate, run_value
from maglev.labs.messages import answer_pt
from maglev.law import EXAMPLES, LawError, check
from maglev.texts import Texts

_T = Texts({
    "levitates": ("a esfera levita (sem tocar a bobina, sem cair, sem parar)",
                  "the sphere levitates (no contact with the coil, no fall, no stop)"),
    "matches": ("igual ao controlador do experimento em {sig} (tolerância {tol})",
                "the same as the experiment's controller in {sig} (tolerance {tol})"),
    "max": ("{what} ≤ {lim}",
            "{what} ≤ {lim}"),
    "min": ("{what} ≥ {lim}",
            "{what} ≥ {lim}"),
    "between": ("{lo} ≤ {what} ≤ {hi}",
                "{lo} ≤ {what} ≤ {hi}"),
    "got": ("deu {got}",
            "got {got}"),
    "off": ("deu {got}: cerca de {k}× o limite",
            "got {got}: about {k}× the limit"),
    "fell": ("a esfera caiu (fim de curso) em t = {t} s",
             "the sphere fell (end of travel) at t = {t} s"),
    "coil": ("a esfera tocou a bobina em t = {t} s",
             "the sphere touched the coil at t = {t} s"),
    "stopped": ("a lei deu um valor não finito em t = {t} s (divisão por zero? raiz de negativo?)",
                "the law gave a non-finite value at t = {t} s (a division by zero? a square root of a "
                "negative?)"),
    "diverged": ("a simulação divergiu em t = {t} s",
                 "the simulation diverged at t = {t} s"),
    "differs": ("difere em {sig} por {d} do maior valor (permitido {tol})",
                "differs in {sig} by {d} of its largest value (allowed {tol})"),
    "all_ok": ("Correto: a sua lei passa em todos os critérios.",
               "Correct: your law passes every criterion."),
    "some_bad": ("Ainda não: {n} de {m} critérios falharam.",
                 "Not yet: {n} of {m} criteria failed."),
})


def _t(key: str, lang: str, **fmt) -> str:
    return _T(key, lang).format(**fmt)


def _pct(v: float, lang: str) -> str:
    return f"{format_number(100 * v, lang, 2)} %"


@dataclass
class Verdict:
    ok: bool
    label: str  #: the criterion in words
    detail: str = ""  #: what the run gave, when it failed

    def line(self) -> str:
        return f"{'✓' if self.ok else '✗'} {self.label}" + (f" — {self.detail}" if self.detail else "")


#: the words for a run metric a criterion names (an author may give its own ``name``)
_NAMES = {
    "saturated_fraction": ("fração das amostras com a tensão saturada", "fraction of the samples with the voltage saturated"),
    "P_ex": ("potência do erro de posição P_ex [m²]", "position error power P_ex [m²]"),
    "P_ei": ("potência do erro de corrente P_ei [A²]", "current error power P_ei [A²]"),
    "P_ea": ("potência da tensão induzida P_ea [V²]", "induced voltage power P_ea [V²]"),
    "contacts": ("toques na bobina", "contacts with the coil"),
}


def criterion_label(c, lang: str) -> str:
    if c.levitates:
        return _t("levitates", lang)
    if c.matches:
        return _t("matches", lang, sig=", ".join(c.signals), tol=format_number(c.tolerance, lang, 3))
    what = c.name.get(lang) if c.name is not None else c.simulate
    if c.name is None and c.simulate in _NAMES:
        what = _NAMES[c.simulate][lang == "en"]
    lim = {k: format_number(v, lang, 4) for k, v in (("max", c.max), ("min", c.min)) if v is not None}
    if len(lim) == 2:
        return _t("between", lang, what=what, lo=lim["min"], hi=lim["max"])
    k = next(iter(lim))
    return _t(k, lang, what=what, lim=lim[k])


def _first_event(run, kind: str) -> float | None:
    return next((e["t"] for e in run.events if e["kind"] == kind), None)


def judge(c, run, built_in, lang: str) -> Verdict:
    """One criterion on the law's run (``built_in``: the step's own controller's run, for ``matches``)."""
    label = criterion_label(c, lang)
    fmt = lambda v: format_number(v, lang, 3)  # noqa: E731
    if c.levitates:
        for kind, key in (("law_not_finite", "stopped"), ("diverged", "diverged"), ("contact", "coil"),
                          ("fell", "fell")):
            t = _first_event(run, kind)
            if t is not None:
                return Verdict(False, label, _t(key, lang, t=fmt(t)))
        return Verdict(True, label)
    if c.matches:
        worst, where = 0.0, c.signals[0]
        for sig in c.signals:
            a, b = built_in.signals[sig], run.signals[sig]
            n = min(len(a), len(b))
            scale = max(float(np.max(np.abs(a))), 1e-300)
            d = float(np.max(np.abs(a[:n] - b[:n]))) / scale if n == len(a) else math.inf
            if d > worst:
                worst, where = d, sig
        ok = worst <= c.tolerance
        return Verdict(ok, label, "" if ok else _t("differs", lang, sig=where, d=_pct(worst, lang) if math.isfinite(worst)
                                                    else "∞", tol=format_number(c.tolerance, lang, 3)))
    try:
        got = float(run_value(run, c.simulate, c.window, c.f_min))
    except AnswerError:
        got = math.nan
    if not math.isfinite(got):
        return Verdict(False, label, _t("got", lang, got="—"))
    if c.max is not None and got > c.max:
        k = got / c.max if c.max > 0 and got > 0 else None
        return Verdict(False, label, _t("off", lang, got=fmt(got), k=fmt(k)) if k and k < 1e6 else _t("got", lang, got=fmt(got)))
    if c.min is not None and got < c.min:
        k = got / c.min if c.min > 0 and got > 0 else None
        return Verdict(False, label, _t("off", lang, got=fmt(got), k=fmt(k)) if k else _t("got", lang, got=fmt(got)))
    return Verdict(True, label)


def grade(ws, step: str, q, source: str, lang: str, values: dict | None = None) -> tuple[bool | None, list[str], str]:
    """(passed, one line per criterion, the summary); ``passed`` is None when the law was refused.
    ``values``: the student's own plant (the worksheet's ``vary``): the law runs on it."""
    try:
        check(source, q.output)
    except LawError as exc:  # the student's own text: no field name in front of its line
        return None, [p.removeprefix("law.source: ") for p in (exc.problems_pt if lang == "pt" else exc.problems)], ""
    cfg = ws.config(step, values=values)
    duration = q.duration or ws.header.duration or cfg.duration
    try:
        run = maglev.simulate(cfg, duration=duration, law=source, law_output=q.output)
    except ConfigError as exc:
        return None, list((exc.problems_pt if lang == "pt" else None) or exc.problems), ""
    built_in = cached_simulate(cfg, duration) if any(c.matches for c in q.criteria) else None
    verdicts = [judge(c, run, built_in, lang) for c in q.criteria]
    bad = sum(not v.ok for v in verdicts)
    summary = _t("all_ok", lang) if not bad else _t("some_bad", lang, n=bad, m=len(verdicts))
    return not bad, [v.line() for v in verdicts], summary


def check_criteria(ws, step: str, q) -> list[tuple[str, str]]:
    """An author's mistakes in a controller question's criteria, found on the step's built-in run:
    (English, Portuguese) pairs."""
    problems = []
    cfg = ws.config(step)
    if cfg.architecture != "cascade":
        return [(f"a controller question runs a law in the cascade architecture; this step's is '{cfg.architecture}'",
                 f"uma pergunta controller roda uma lei na arquitetura cascade; a desta etapa é '{cfg.architecture}'")]
    run = cached_simulate(cfg, q.duration or ws.header.duration or cfg.duration)
    for c in q.criteria:
        if c.simulate is not None:
            try:
                run_value(run, c.simulate, c.window, c.f_min)
            except AnswerError as exc:
                problems.append((f"criterion simulate = '{c.simulate}': {exc}",
                                 f"critério simulate = '{c.simulate}': {answer_pt(str(exc))}"))
        if c.matches:
            missing = [s for s in c.signals if s not in run.signals]
            if missing:
                problems.append((f"criterion matches: unknown signals {', '.join(missing)}; signals: {', '.join(run.signals)}",
                                 f"critério matches: sinais desconhecidos {', '.join(missing)}; sinais:"
                                 f" {', '.join(run.signals)}"))
    if q.solution:
        if q.solution.startswith("shipped:") and not (EXAMPLES / f"{q.solution.removeprefix('shipped:')}.law").is_file():
            laws = ", ".join(sorted(p.stem for p in EXAMPLES.glob("*.law")))
            problems.append((f"solution: no shipped law '{q.solution}' (maglev/laws/: {laws})",
                             f"solution: não há a lei '{q.solution}' (maglev/laws/: {laws})"))
        else:
            passed, lines, _ = grade(ws, step, q, q.solution_text(), "en")
            if not passed:
                _, lines_pt, _ = grade(ws, step, q, q.solution_text(), "pt")
                failed = "; ".join(ln for ln in lines if not ln.startswith("✓"))
                failed_pt = "; ".join(ln for ln in lines_pt if not ln.startswith("✓"))
                problems.append(("solution: the solution does not pass: " + failed,
                                 "solution: a solução não passa: " + failed_pt))
    if q.starter:
        try:
            check(q.starter, q.output)
        except LawError as exc:
            problems.append((f"starter: {'; '.join(exc.problems)}", f"starter: {'; '.join(exc.problems_pt)}"))
    return problems
