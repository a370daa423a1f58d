"""A worksheet's page: the values its templates (``app/templates/worksheet*.html``) show, built from the worksheet
(:meth:`maglev.labs.Worksheet.to_json`), the student's own state and the visibility window. Nothing here
escapes by hand: the templates escape every value but the MathML and the icons, which are :class:`Markup`."""

from __future__ import annotations

import json
import time

from app.routes.templating import Markup, render
from app.routes.worksheet_texts import T, WINDOW_T, due_text, num, unit_text
from app.worksheet_render import render_plain, render_reproduction, render_text
from maglev.config import preset_title

#: the page's marks as inline SVG: ⏰ 💡 ⏳ are emoji that a school PC without an emoji font draws as empty boxes
#: (Debian's fonts-dejavu has ✔ ✘ ✎, not these); currentColor, so each takes its text's colour
_SVG = "<svg class='icon' viewBox='0 0 16 16' width='1em' height='1em' aria-hidden='true' focusable='false'>{}</svg>"
ICONS = {
    "late": _SVG.format("<circle cx='8' cy='8.5' r='6' fill='none' stroke='currentColor' stroke-width='1.6'/>"
                        "<path d='M8 5v3.7l2.6 1.6' fill='none' stroke='currentColor' stroke-width='1.6' stroke-linecap='round'/>"),
    "hint": _SVG.format("<path d='M8 1.5a4.5 4.5 0 0 0-2.6 8.2c.4.3.6.8.6 1.3v.5h4v-.5c0-.5.2-1 .6-1.3A4.5 4.5 0 0 0 8 1.5z'"
                        " fill='none' stroke='currentColor' stroke-width='1.4'/><path d='M6.2 13.5h3.6M6.7 15h2.6'"
                        " stroke='currentColor' stroke-width='1.4' stroke-linecap='round'/>"),
    "queued": _SVG.format("<path d='M4 1.5h8M4 14.5h8M5 1.5c0 4 6 4 6 6.5s-6 2.5-6 6.5M11 1.5c0 4-6 4-6 6.5s6 2.5 6 6.5'"
                          " fill='none' stroke='currentColor' stroke-width='1.4' stroke-linecap='round'/>"),
}
_ICONS_HTML = {k: Markup(v) for k, v in ICONS.items()}


def html_lang(lang: str) -> str:
    return "pt-BR" if lang == "pt" else "en"


def _readout(q: dict, meas: dict | None, lang: str) -> dict | None:
    """Where to read a measured answer: the Measurements panel's line by its label, and the window."""
    from maglev.controls import format_number
    from maglev.measurements import READOUT_BY_KEY

    if q["kind"] != "measure":
        return None
    r = READOUT_BY_KEY.get((meas or {}).get("readout") or q.get("readout") or "")
    win = ""
    if meas:
        t0, t1 = (format_number(v, lang, 4) for v in meas["window"])
        win = " " + T("window", lang).format(t0=t0, t1=t1)
    return {"key": r.key if r else "", "name": r.label(lang) if r is not None else q.get("readout") or "", "win": win}


def _mine(q: dict, mine: dict | None, lang: str) -> dict | None:
    """The student's own state of a question: late, and a hand grade with its comment."""
    if not mine:
        return None
    g = mine.get("grade")
    grade = None
    if q["kind"] == "text" and g is not None:
        grade = {"answer_id": int(g["answer_id"]), "points": num(g["points"], lang),
                 "max_points": num(g["max_points"], lang), "stale": g["answer_id"] != mine.get("id"),
                 "comment": g.get("comment") or ""}
    return {"grade": grade, "pending": q["kind"] == "text" and g is None, "late": bool(mine.get("late"))}


def resume_step(steps: list[dict], mine: dict | None) -> int:
    """Index of the step of the student's latest answer (answers' ids grow), 0 without one."""
    ids = [st["id"] for st in steps]
    latest = max(((a.get("id") or 0, step) for (step, _q), a in (mine or {}).items() if step in ids), default=None)
    return ids.index(latest[1]) if latest else 0


def worth_text(q: dict, used: int, lang: str) -> str | None:
    """"vale 0,5 pt nesta tentativa": what a right answer at the next try earns, for a question whose points fall
    with the tries (None otherwise, with a single try, where it never changes, or once the tries are used up).
    ``q``: the question as :meth:`Worksheet.to_json` gives it; ``used``: the wrong tries so far."""
    from maglev.labs.core import scaled_points

    scale, limit = q.get("points_per_attempt"), q.get("attempts")
    if scale is None or limit == 1 or (limit is not None and used >= limit):
        return None
    return T("worth", lang).format(p=num(round(scaled_points(q["points"], scale, used + 1), 2), lang))  # 0,67


def tries_text(allowed: int, used: int, lang: str) -> str:
    """"3 tentativas" before the first, "restam 2 de 3" after, "nenhuma tentativa restante" at the end."""
    if used <= 0:
        return T("tries_1" if allowed == 1 else "tries_n", lang).format(n=allowed)
    left = max(allowed - used, 0)
    if left == 0:
        return T("tries_none", lang).format(n=allowed)
    return T("tries_left_1" if left == 1 else "tries_left", lang).format(left=left, n=allowed)


def _own(q: dict, lang: str) -> str:
    """A question answered for a setting the student chooses (its ``own``): which, and within what."""
    from maglev.controls import any_control, format_number, label_of

    items = []
    for key, (lo, hi) in (q.get("own") or {}).items():
        c = any_control(key)
        shown = (lambda x: c.shown(x, lang)) if c is not None else (lambda x: format_number(x, lang))
        items.append(T("own_item", lang).format(label=label_of(key, lang), lo=shown(lo), hi=shown(hi)))
    return T("own", lang).format(items="; ".join(items)) if items else ""


def _question(step: str, q: dict, lang: str, meas: dict | None = None, mine: dict | None = None) -> dict:
    t = T.of(lang)
    n = int(q.get("max_length") or 4000)
    worth = None if (mine or {}).get("correct") else worth_text(q, int((mine or {}).get("wrong") or 0), lang)
    return {
        "step": step, "id": q["id"], "kind": q["kind"], "name": f"a-{step}-{q['id']}",
        "prompt": Markup(render_text(q["prompt"])),
        "points": num(q["points"], lang) if q["kind"] == "text" else None,
        # the author's limit, before the first try; the page's script updates it
        "attempts": int(q["attempts"]) if q.get("attempts") else None,
        "tries": tries_text(int(q["attempts"]), int((mine or {}).get("attempt") or 0), lang) if q.get("attempts") else "",
        "worth": worth,  # what a right answer earns now, before answering; the page's script updates it
        "readout": _readout(q, meas, lang), "own": _own(q, lang),
        # free text graded by hand: the student's own text put back
        "max_length": n, "placeholder": t["chars"].format(n=n), "text": (mine or {}).get("answer") or "",
        "criteria": q.get("criteria") or [], "starter": q.get("starter") or "",
        "choices": [{"id": c["id"], "label": Markup(render_text(c["label"], inline=True))} for c in q.get("choices") or []],
        "unit": unit_text(q["unit"]) if q.get("unit") else "",
        "n_hints": q.get("n_hints") or 0, "mine": _mine(q, mine, lang),
    }


def reproduction_html(ws, step: str, lang: str) -> Markup:
    try:
        return Markup(render_reproduction(ws.reproduce(step), lang))
    except Exception as exc:  # noqa: BLE001 - shown, not fatal
        return render("worksheet_error.html", message=str(exc))


def _step(ws, n: int, s: dict, lang: str, mine: dict | None = None) -> dict:
    from maglev.controls import setting_text

    try:
        cfg = ws.config(s["id"])
    except Exception:  # noqa: BLE001 - a step whose settings do not build: its labels without the plant
        cfg = None
    repro = None
    if s.get("reproduce"):  # the source's table holds this step's answers: shown once they are answered
        repro = "later" if s["questions"] else reproduction_html(ws, s["id"], lang)
    return {"id": s["id"], "n": n, "title": s["title"] or s["id"], "text": Markup(render_text(s["text"])),
            "do": [Markup(render_plain(d)) for d in s.get("do") or []],
            "sets": [setting_text(k, v, lang, cfg) for k, v in s["set"].items()], "repro": repro,
            "questions": [_question(s["id"], q, lang, ws.measurement(s["id"], q["id"]),
                                    (mine or {}).get((s["id"], q["id"]))) for q in s["questions"]]}


def student_box(lang: str, who: dict | None, wid: str) -> Markup:
    """The student's box: the name (or the form to give it: open mode), the personal code, "Já tenho um código",
    "Sair" and its warning; ``who`` as app.routes.worksheets._who makes it (None: open mode, nothing known)."""
    from app.identity import T as IT

    who = who or {}
    lti = who.get("mode") == "lti"
    roster = who.get("mode") == "roster" or lti  # a gated class: no typed name
    name, code = who.get("name") or "", who.get("code")
    note = ""
    if who.get("note") == "idle":
        note = IT("left_idle", lang, n=num(who.get("idle_minutes") or 0, lang))
    elif who.get("note") == "1":
        note = IT("left", lang)
    return render("worksheet_student.html", t=T.of(lang), it=IT.of(lang), lti=lti, roster=roster,
                  mode=who.get("mode") if roster else "open", known=bool(name) and (not roster or who.get("listed")),
                  locked=bool(who.get("locked")), name=name, code=code, note=note,
                  # the LMS's students come back through it, a launch is the way in: no code to note
                  show_code=not who.get("lms") and not lti, next=f"/worksheet/{wid}?lang={lang}")


def _closes(ws, lang: str) -> dict | None:
    c = ws.header.closes
    if c is None:
        return None
    w = WINDOW_T.of(lang)
    note = w["closes_late"] if ws.header.due is not None and c > ws.header.due else w["closes_note"]
    return {"iso": c.isoformat(), "text": due_text(c, lang), "note": note}


def window_notice(ws, lang: str, teacher: bool = False, now: float | None = None) -> tuple[Markup, bool]:
    """The page's notice of the window (a draft or an unopened worksheet: the teacher's view; closed: the
    date) and whether the page is read-only."""
    h, w = ws.header, WINDOW_T.of(lang)
    now = time.time() if now is None else now
    state = h.state(now)
    if state == "closed":
        return render("worksheet_notice.html", closed=True, message=w["closed"].format(when=due_text(h.closes, lang))), True
    if teacher and state == "draft":
        return render("worksheet_notice.html", closed=False, message=w["teacher_draft"]), False
    if teacher and state == "scheduled":
        return render("worksheet_notice.html", closed=False,
                      message=w["teacher_opens"].format(when=due_text(h.opens, lang))), False
    return Markup(""), False


#: what the page's script (app/static/worksheet.js) reads from ``data-strings``
_SCRIPT_TEXTS = ("no_hint", "need_name", "correct", "wrong", "sent", "attempts", "attempt1", "hello", "change", "queued",
                 "late", "tries_1", "tries_n", "tries_left_1", "tries_left", "tries_none", "pending")
_SCRIPT_IDENTITY_TEXTS = ("need_code", "idle_warn", "locked", "lti_lead")


def worksheet_page(ws, lang: str, mine: dict | None = None, values: dict | None = None, who: dict | None = None,
                   window: tuple[str, bool] = ("", False)) -> str:
    """The page; ``mine``: the student's own state per (step, question) (last answer, late, hand grade);
    ``values``: the student's own values where the worksheet varies them (:meth:`Worksheet.values_for`);
    ``who``: the student's identity as app.routes.worksheets._who tells it (name, code, class mode, idle time);
    ``window``: the visibility window's notice and whether the worksheet is closed (read-only),
    :func:`window_notice`."""
    from app.identity import T as IT, ping_every

    t, it = T.of(lang), IT.of(lang)
    j = ws.to_json(lang)
    due = ws.header.due
    # the lab opens at the student's step: the one of their latest answer (a reload, or another computer), else the
    # first
    k = resume_step(j["steps"], mine)
    idle = int((who or {}).get("idle") or 0)
    strings = json.dumps({**{x: t[x] for x in _SCRIPT_TEXTS}, **{x: it[x] for x in _SCRIPT_IDENTITY_TEXTS},
                          "icons": ICONS}, ensure_ascii=False)
    return render(
        "worksheet.html", t=t, w=WINDOW_T.of(lang), icons=_ICONS_HTML, lang=lang, html_lang=html_lang(lang),
        other="en" if lang == "pt" else "pt", wid=j["id"], title=j["title"], strings=strings, idle=idle,
        ping=int(ping_every(idle)) if idle else 0, lab_word="Laboratório" if lang == "pt" else "Lab",
        meta=" · ".join(str(x) for x in (j.get("source"), j.get("section")) if x), preset=j["preset"],
        preset_title=preset_title(j["preset"], lang), summary=j.get("summary") or "",
        due={"iso": due.isoformat(), "text": due_text(due, lang)} if due is not None else None,
        closes=_closes(ws, lang), notice=Markup(window[0]),  # the hard close, and the window's notice
        values=ws.values_text(values, lang) if values else None, student=student_box(lang, who, j["id"]),
        intro=Markup(render_text(j["intro"])),
        steps=[_step(ws, i + 1, s, lang, mine) for i, s in enumerate(j["steps"])],
        off=Markup(" disabled") if window[1] else "",  # a closed worksheet: its answers' fields (hints still open)
        first=j["steps"][k]["id"] if j["steps"] else "",
        first_title=f"{k + 1} {j['steps'][k]['title'] or ''}" if j["steps"] else "")


def not_open_page_html(ws, lang: str) -> Markup:
    """A draft's page, or a page before ``opens``, as a student sees it: the title and when."""
    h, w = ws.header, WINDOW_T.of(lang)
    msg = w["draft"] if h.draft else w["opens"].format(when=due_text(h.opens, lang))
    return render("worksheet_not_open.html", html_lang=html_lang(lang), lang=lang, title=h.title.get(lang),
                  message=msg, back=w["back"])
