"""The instructor's page and API: class progress per worksheet and the grades as CSV.

All behind the token set at deployment (``MAGLEV_INSTRUCTOR_TOKEN``): sent as ``Authorization:
Bearer <token>``, or once through the login form of ``/instructor``, which sets an HttpOnly cookie
holding a login: a random nonce, its expiry (12 h) and an HMAC of both with the token
(:func:`app.security.new_login`), so each login is its own value and any replica verifies it.
Log-out revokes the nonce (kept until the login would have expired; per process: behind several
replicas a revoked login is refused by the replica that logged it out, and expires in 12 h anyway).
Wrong tokens from one address are slowed down: after ``login_free_failures`` the address waits
1 s, 2 s, 4 s ... up to 300 s, and a try inside the wait gets 429 with Retry-After, unchecked.
Without a configured token these routes answer 403. The token is compared with
:func:`hmac.compare_digest` and never logged.

An LMS course's instructor needs no token: their launch (app/routes/lti.py) sets a course login
(cookie ``maglev_course``: the course, its expiry, an HMAC; 8 h) that opens ``/instructor``, its CSV and JSON,
and the hand grading of that course's students alone (:func:`teacher`, :func:`require_teacher`): the
students whose launch came from that course, or whom its roster lists. The class lists, codes and regrading
stay the token's (every course's students).
"""

from __future__ import annotations

import hmac
import html
import re
import time
from urllib.parse import parse_qs

import sqlalchemy as sa
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.progress import UNAVAILABLE_RESPONSE, StoreUnavailable
from app.deps import InstructorDep, ProgressDep, SettingsDep
from app.dependencies import get_progress
from app.names import mixed_scripts, name_key
from app.routes.worksheets import ICONS  # one drawing of each mark (no emoji font on a school's Linux)
from app.security import Backoff, RevokedLogins, client_address, login_valid, new_login, public_id, retry_after_header
from maglev.texts import Texts

router = APIRouter(tags=["instructor"])

COOKIE = "maglev_instructor"
DISABLED = ("instructor routes are disabled: this service has no instructor token "
            "(set MAGLEV_INSTRUCTOR_TOKEN at deployment)")


def _token(request: Request) -> str | None:
    tok = request.app.state.settings.instructor_token
    value = tok.get_secret_value() if tok is not None else ""
    return value or None


LOGIN_SECONDS = 12 * 3600


def _revoked(request: Request) -> RevokedLogins:
    """This app's logins logged out before their end (app/main.py makes it)."""
    return request.app.state.revoked_logins


def _login_backoff(request: Request) -> Backoff:
    """One per app (its addresses' failures)."""
    st = request.app.state
    b = getattr(st, "login_backoff", None)
    if b is None:
        b = st.login_backoff = Backoff(free=st.settings.login_free_failures)
    return b


def _login_ok(request: Request, cookie: str, token: str) -> bool:
    nonce = login_valid(cookie, token)
    return nonce is not None and nonce not in _revoked(request)


def instructor_state(request: Request) -> str:
    """'ok', 'disabled', 'missing', 'wrong' or 'throttled'. A Bearer token is compared only outside its
    address's back-off, and a wrong one counts in it: one back-off with the login form for every route
    that compares the token (without it, 1253 wrong guesses in 3 s on the HTML routes and never a 429)."""
    token = _token(request)
    if token is None:
        return "disabled"
    auth = request.headers.get("authorization", "")
    if auth:
        backoff, addr = _login_backoff(request), client_address(request)
        if backoff.retry_after(addr) > 0:
            return "throttled"  # not even compared
        scheme, _, given = auth.partition(" ")
        if scheme.lower() == "bearer" and given and hmac.compare_digest(given.strip().encode(), token.encode()):
            return "ok"
        backoff.failed(addr)
        return "wrong"
    cookie = request.cookies.get(COOKIE)
    if cookie:
        return "ok" if _login_ok(request, cookie, token) else "wrong"
    return "missing"


def _throttle_wait(request: Request) -> float:
    return max(1.0, _login_backoff(request).retry_after(client_address(request)))


# -- the instructor of one course, launched from the LMS -----------------------------------------------
COURSE_COOKIE = "maglev_course"
COURSE_SECONDS = 8 * 3600  #: a course login lasts a working day; the next launch from Moodle makes a new one


def course_of(request: Request) -> dict | None:
    """The LMS course (``lti_contexts`` row) whose instructor this browser is, from their launch's cookie."""
    from app.security import course_valid

    cid = course_valid(request.cookies.get(COURSE_COOKIE))
    if cid is None:
        return None
    try:
        return request.app.state.lti.store.context(cid)
    except Exception:  # noqa: BLE001 - the database away: no course login (the page says log in)
        return None


def teacher(request: Request) -> tuple[str, dict | None]:
    """(state, course): the lab's instructor (the token: every student, course None), else the instructor of
    one LMS course (state 'ok', only that course's students), else :func:`instructor_state`'s refusal."""
    state = instructor_state(request)
    if state == "ok" or state == "throttled":
        return state, None
    course = course_of(request)
    return ("ok", course) if course is not None else (state, None)


def course_students(request: Request, course: dict | None) -> set[str] | None:
    """The student ids a course instructor sees (None: all, the token's instructor)."""
    if course is None:
        return None
    return request.app.state.lti.store.course_students(course["id"])


def _raise_for(state: str, request: Request) -> None:
    if state == "throttled":
        wait = _throttle_wait(request)
        raise HTTPException(status_code=429, detail=f"too many wrong tokens: wait {wait:.0f} s",
                            headers=retry_after_header(wait))
    if state == "disabled":
        raise HTTPException(status_code=403, detail=DISABLED)
    if state == "missing":
        raise HTTPException(status_code=401, detail="instructor token required (Authorization: Bearer ...)",
                            headers={"WWW-Authenticate": "Bearer"})
    if state == "wrong":
        raise HTTPException(status_code=403, detail="wrong instructor token")


def require_instructor(request: Request) -> None:
    """The token check of the API routes (the same back-off as the login form and the pages)."""
    _raise_for(instructor_state(request), request)


def require_teacher(request: Request) -> set[str] | None:
    """The lab's instructor (None: every student) or a course's instructor (the set of their students)."""
    state, course = teacher(request)
    _raise_for(state, request)
    return course_students(request, course)


def _only(data: dict, allowed: set[str] | None) -> dict:
    """``progress()``'s worksheets with the students of ``allowed`` alone (None: all)."""
    if allowed is None:
        return data
    sheets = [{**w, "students": [st for st in w["students"] if st["student_id"] in allowed]} for w in data["worksheets"]]
    return {**data, "worksheets": [w for w in sheets if w["students"]]}


def worksheet_dues(settings) -> dict:
    """Worksheet id -> its ``due`` as the file says now (None: no deadline), for every worksheet served: what
    the late marks follow (app.progress.effective_deadline), so moving a due in the file moves them."""
    from app.labs import library

    lib = library(settings)
    return {ws.id: ws.header.due for ws in (lib.list() if lib is not None else [])}


@router.get("/api/instructor/progress", summary="Class progress: per worksheet, who answered what",
            responses=UNAVAILABLE_RESPONSE)
def progress_json(progress: ProgressDep, allowed: InstructorDep, settings: SettingsDep):
    data = _only(progress.progress(worksheet_dues(settings)), allowed)  # a 503 while the database is away (app.progress.StoreUnavailable)
    for w in data["worksheets"]:  # each student by the public id, never the identity
        w["students"] = [{**st, "student_id": public_id(st["student_id"])} for st in w["students"]]
    return data


DEFAULT_ZONE = "America/Sao_Paulo"  #: the Portuguese CSV's times when the browser names no zone


@router.get("/api/instructor/grades.csv", summary="The grades as CSV (one row per student and question)",
            response_class=Response, responses=UNAVAILABLE_RESPONSE)
def grades_csv(request: Request, progress: ProgressDep, allowed: InstructorDep, settings: SettingsDep,
               lang: str = Query("en", pattern="^(pt|en)$", description="pt: ';' and a decimal comma"),
               tz: str = Query(DEFAULT_ZONE, max_length=64, description="pt: the time zone of the times (the page"
                               " sends the browser's, as its grid shows them)")):
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())

    def values_of(worksheet: str, student: str) -> str:
        return " · ".join(_values_of(settings, worksheet, student, lang))
    from app.routes.classlist import worksheet_points

    if lang == "pt":
        body = grades_csv_pt(settings, progress, values_of, lambda w: worksheet_points(settings, w), allowed, tz)
    else:
        body = progress.grades_csv(values_of, lambda w: worksheet_points(settings, w), allowed,
                                   worksheet_dues(settings))
    return Response("\ufeff" + body, media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="maglev-{"notas" if lang == "pt" else "grades"}'
                                                    f'-{stamp}.csv"', "Cache-Control": "no-store"})


#: the Portuguese CSV's columns, in the English CSV's order (app.progress.CSV_COLUMNS); ``{tz}``: the zone
CSV_COLUMNS_PT = ["roteiro", "id do aluno", "nome do aluno", "etapa", "questão", "tentativas", "certa", "pontos",
                  "pontos máximos", "última resposta", "primeira resposta em ({tz})", "última resposta em ({tz})",
                  "atrasada", "corrigida à mão", "comentário", "valores do aluno", "versões do roteiro", "matrícula",
                  "e-mail", "total do aluno no roteiro", "total do roteiro", "título do roteiro", "questão (título)"]
PENDING = "aguardando"  #: a free-text answer not graded yet: neither right nor 0 points


def zone_of(name: str | None):
    """The time zone ``name`` (IANA: America/Sao_Paulo, Europe/Lisbon), else :data:`DEFAULT_ZONE`, as
    (name, tzinfo)."""
    import datetime as dt
    from zoneinfo import ZoneInfo

    for n in (name, DEFAULT_ZONE):
        if n and re.fullmatch(r"[A-Za-z][A-Za-z0-9_+-]*(/[A-Za-z0-9_+-]+){0,2}", n):
            try:
                return n, ZoneInfo(n)
            except (ValueError, OSError, KeyError):
                continue
    return "UTC-03:00", dt.timezone(dt.timedelta(hours=-3))


def _local(t: float | None, zone) -> str:
    """A time as a pt-BR spreadsheet reads it (dd/mm/aaaa hh:mm:ss), in ``zone``."""
    import datetime as dt

    return dt.datetime.fromtimestamp(t, zone).strftime("%d/%m/%Y %H:%M:%S") if t else ""


def _pt_number(text) -> str:
    """A number answer as Portuguese writes it ("0.25" and "0,25" both "0,25"); a text that is no number as typed."""
    from maglev.controls import parse_number

    try:
        v = parse_number(text)
    except (ValueError, TypeError):
        return str(text)
    return f"{v:.12g}".replace(".", ",")


def grades_csv_pt(settings, progress, values_of=None, max_of=None, students: set[str] | None = None,
                  tz: str | None = None) -> str:
    """The grades as a pt-BR spreadsheet reads them: one row per student and question, ``;``
    between fields, a decimal comma (in the points and in a number answer), sim/não, Portuguese column names,
    times in ``tz`` (named in the header), a choice answer by its option's label, and a free-text answer not
    graded yet "aguardando" (neither "não" nor 0 points). The rows of :meth:`ProgressStore.grade_rows` (those
    of the English CSV), in its columns' order, then the worksheet's and the question's titles."""
    import csv
    import io

    from app.labs import get_worksheet
    from app.progress import _csv_safe

    zone_name, zone = zone_of(tz)
    grades = progress.grade_rows(students, max_of, worksheet_dues(settings))
    answered: dict[str, list] = {}
    for g in grades:
        answered.setdefault(g["worksheet"], []).append((g["step"], g["question"], 0.0))
    sheets: dict[str, tuple] = {}
    for wid, qs in answered.items():
        ws = get_worksheet(settings, wid)
        sheets[wid] = (ws, _question_titles(ws, qs, "pt"))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n", delimiter=";")
    w.writerow([c.format(tz=zone_name) for c in CSV_COLUMNS_PT])
    for g in grades:
        ws, titles = sheets[g["worksheet"]]
        info = titles.get((g["step"], g["question"]))
        text = g["kind"] == "text"
        pending = text and not g["hand_graded"]
        if g["kind"] in ("number", "measure"):
            last = _pt_number(g["last_answer"])
        else:
            last = _shown_answer(info, g["kind"], g["last_answer"])
        hand = ""
        if text:
            hand = PENDING if pending else ("sim, e uma resposta nova aguardando" if g["stale"] else "sim")
        w.writerow([_csv_safe(g["worksheet"]), public_id(g["student_id"]), _csv_safe(g["student_name"]),
                    _csv_safe(g["step"]), _csv_safe(g["question"]), g["attempts"],
                    PENDING if pending else ("sim" if g["correct"] else "não"),
                    PENDING if pending else _n(g["points"]), _n(g["max_points"]), _csv_safe(last),
                    _local(g["first_answered"], zone), _local(g["last_answered"], zone),
                    "sim" if g["late"] else "não", hand, _csv_safe(g["comment"]),
                    _csv_safe(values_of(g["worksheet"], g["student_id"]) if values_of else ""),
                    _csv_safe(" ".join(v or "?" for v in g["versions"])),
                    _csv_safe(g["matricula"]), _csv_safe(g["email"]), _n(g["student_total"]), _n(g["worksheet_max"]),
                    _csv_safe(ws.header.title.pt if ws is not None else ""),
                    _csv_safe(f"{info['n']} {info['step']}" if info and ws is not None else "")])
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
def _page(body: str, status: int = 200, headers: dict | None = None, lang: str = "pt") -> HTMLResponse:
    return HTMLResponse(f"""<!doctype html><html lang="{'en' if lang == 'en' else 'pt-BR'}"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>Professor — Maglev Lab</title>
<link rel="stylesheet" href="/static/worksheet.css"><link rel="stylesheet" href="/static/instructor.css"></head><body class="instructor"><main>
<nav class="top"><a href="/">Maglev Lab</a></nav>{body}</main>
<script src="/static/instructor.js" defer></script></body></html>""", status_code=status,
                        headers={"Cache-Control": "no-store", **(headers or {})})


def _login(msg: str = "", status: int = 200) -> HTMLResponse:
    err = f"<p class='error'>{html.escape(msg)}</p>" if msg else ""
    return _page(f"""<h1>Professor · Instructor</h1>{err}
<form method="post" action="/instructor/login" class="login"><label>Token do professor / instructor token
<input type="password" name="token" autocomplete="current-password" required></label>
<button type="submit">Entrar / Log in</button></form>""", status)


#: the class page's words (Portuguese, not "aluno/student"; English with ?lang=en). The
#: regrade box and a repeated name's warning stay in both languages (other pages' tests read them).
PT = Texts({
    "title": ("Progresso da turma", "Class progress"),
    "course": ("Turma do Moodle: {c}", "LMS course: {c}"),
    "course_note": ("Você entrou pelo Moodle como professor(a) deste curso: aqui estão só os alunos dele.",
                    "You came from the LMS as this course's instructor: only its students are here."),
    "csv_pt": ("Notas em CSV (planilha em português)", "Grades as CSV (Portuguese spreadsheet)"),
    "csv_en": ("CSV em inglês", "Grades as CSV (English)"),
    "refresh": ("atualiza sozinha a cada 20 s", "refreshes every 20 s"),
    "other_lang": ("English", "Português"),
    "class_link": ("Turma e códigos pessoais (lista da turma, códigos, unir registros)",
                   "Class list and personal codes (roster, codes, merging records)"),
    "totals": ("notas por aluno em CSV (matrícula, e-mail, total)", "totals per student as CSV (matrícula, e-mail)"),
    "logout": ("sair", "log out"),
    "queued": ("{n} resposta(s) na fila, a caminho do banco de dados.", "{n} answer(s) queued on their way to the"
               " database."),
    "none": ("Nenhuma resposta ainda.", "No answers yet."),
    "regraded": ("{n} resposta(s) corrigida(s) de novo com a versão atual do roteiro.",
                 "{n} answer(s) regraded against the current version of the worksheet."),
    "queue": ("Corrigir as {n} resposta(s) de texto aguardando, uma após a outra",
              "Grade the {n} text answer(s) waiting, one after the other"),
    "students": ("{n} aluno(s)", "{n} student(s)"),
    "points_of": ("{p} pontos", "{p} points"),
    "waiting": ("{n} resposta(s) de texto aguardando correção:", "{n} text answer(s) awaiting grading:"),
    "grade_it": ("✎ corrigir", "✎ grade"),
    "student": ("aluno", "student"),
    "points": ("pontos", "points"),
    "answered": ("respondidas", "answered"),
    "question": ("questão", "question"),
    "correct": ("certa", "correct"),
    "attempts": ("tentativas", "attempts"),
    "last": ("última resposta", "last answer"),
    "when": ("quando", "when"),
    "every": ("todas as respostas", "every answer"),
    "not_answered": ("sem resposta", "not answered"),
    "late": ("entregue com atraso", "handed in late"),
    "late_short": ("atrasada", "late"),
    "at_lms": ("no Moodle", "at the LMS"),
    "values": ("valores do aluno", "student values"),
    "old": ("corrigida com uma versão anterior do roteiro", "graded against an earlier version"),
    "graded_t": ("nota dada; rever", "graded; review"),
    "pending_t": ("aguardando correção; corrigir", "awaiting grading; grade it"),
    "tries_t": ("tentativas: {n}", "attempts: {n}"),
    "last_t": ("última resposta: {a}", "last answer: {a}"),
    "help": ("⚑ precisa de ajuda?", "⚑ needs help?"),
    "help_t": ("várias tentativas erradas numa questão", "many wrong tries on a question"),
    "q_n": ("questão {n}", "question {n}"),
    "manage": ("prazo/tentativas", "deadline/attempts"),
    "manage_t": ("prorrogar o prazo, zerar tentativas ou excluir este aluno",
                 "extend the deadline, reset attempts or delete this student"),
})


@router.get("/instructor", response_class=HTMLResponse, summary="The instructor's page (class progress)")
def instructor_page(request: Request, progress=Depends(get_progress)):
    state, course = teacher(request)
    if state == "disabled":
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    if state == "throttled":
        return _too_many(_throttle_wait(request))
    if state != "ok":
        return _login("token errado / wrong token" if state == "wrong" else "", 403 if state == "wrong" else 200)
    lang = _ilang(request)
    t = PT.of(lang)
    try:
        allowed = course_students(request, course)
        data = _only(progress.progress(worksheet_dues(request.app.state.settings)), allowed)
    except StoreUnavailable as exc:
        return _page(f"<h1>{t['title']}</h1><p class='error'>{html.escape(str(exc))}</p>", 503, lang=lang)
    except sa.exc.SQLAlchemyError as exc:  # the LTI tables on a database away
        return _page(f"<h1>{t['title']}</h1><p class='error'>{html.escape(str(exc)[:200])}</p>", 503, lang=lang)
    title = (f"<h1>{t['title']}</h1>" if course is None else
             f"<h1>{t['course'].format(c=html.escape(course.get('title') or course['context_id']))}</h1>"
             f"<p class='course'>{t['course_note']}</p>")
    other = "en" if lang == "pt" else "pt"
    parts = [title,
             f"<p class='csv-links'><a href='/api/instructor/grades.csv?lang=pt' download>{t['csv_pt']}</a> · "
             f"<a href='/api/instructor/grades.csv' download>{t['csv_en']}</a> · "
             "<a href='/api/instructor/progress'>JSON</a> · <span class='refresh' id='refreshed'>"
             f"{t['refresh']}</span> · <a href='/instructor?lang={other}' lang='{other}'>{t['other_lang']}</a></p>"]
    if course is None:
        parts.append(f"<p class='class-link'><a href='/instructor/turma'>{t['class_link']}</a> · <a href='/api/"
                     f"instructor/totals.csv?lang=pt' download>{t['totals']}</a></p>")
    parts.append(f"<form method='post' action='/instructor/logout'><button type='submit' class='link'>{t['logout']}"
                 "</button></form>")
    if course is None:
        parts.append(_labs_errors(request.app.state.settings))
    else:
        from app.routes.lti import roster_section

        parts.append(roster_section(request, course))
    if data.get("queued"):
        parts.append(f"<p class='queued'>{t['queued'].format(n=data['queued'])}</p>")
    if not data["worksheets"]:
        parts.append(f"<p>{t['none']}</p>")
    settings = request.app.state.settings
    regraded = request.query_params.get("regraded")
    if regraded is not None and regraded.isdigit():
        parts.append(f"<p class='saved' role='status'>{t['regraded'].format(n=int(regraded))}</p>")
    queue = _grading_queue(settings, data)
    if queue:
        first = grade_url(*queue[0]) + ("&lang=en" if lang == "en" else "")
        parts.append(f"<p class='queue-link'><a href='{html.escape(first)}'>✎ {t['queue'].format(n=len(queue))}</a>"
                     "</p>")
    try:  # the class list's matrícula beside each name
        listed = progress.roster_map()
    except StoreUnavailable:
        listed = {}
    for w in data["worksheets"]:
        for st in w["students"]:
            st["matricula"] = (listed.get(st["student_id"]) or {}).get("matricula")
    from app.routes.lti import lms_cells

    try:
        lms = lms_cells(request)
    except sa.exc.SQLAlchemyError:  # the outbox unreadable: the grid without its LMS column
        lms = {}
    for w in data["worksheets"]:
        from app.labs import get_worksheet
        from app.progress import grading_version

        ws = get_worksheet(settings, w["worksheet"])
        parts.append((_versions_box(settings, w) if course is None else "") + _sheet_section(
            w, _worksheet_questions(settings, w), lambda student, _w=w["worksheet"]: _values_of(settings, _w, student, lang),
            grading_version(ws) if ws is not None else None, lms, ws=ws, lang=lang, manage=course is None))
    return _page("".join(parts), lang=lang)


def _grading_queue(settings, data: dict) -> list[tuple[str, str, str, str]]:
    """The free-text answers waiting for a hand grade (never graded, or answered again after the grade) among
    ``data`` (:meth:`app.progress.ProgressStore.progress`, already the teacher's students alone), as
    (worksheet, student, step, question) in the order the teacher walks them: worksheet by
    worksheet as the page lists them, question by question in the worksheet's order, the students by name."""
    out = []
    for w in data["worksheets"]:
        order = {(s, q): i for i, (s, q, _p) in enumerate(_worksheet_questions(settings, w))}
        items = []
        for st in w["students"]:
            for q in st["questions"]:
                if q.get("kind") == "text" and (not q.get("hand_graded") or q.get("stale")):
                    items.append((order.get((q["step"], q["question"]), len(order)), name_key(st["name"]),
                                  st["student_id"], q["step"], q["question"]))
        out.extend((w["worksheet"], sid, s, q) for _o, _n, sid, s, q in sorted(items))
    return out


def _next_in(queue: list[tuple], here: tuple, now: list[tuple] | None = None) -> tuple | None:
    """The answer to grade after ``here``: the first after it in ``queue`` still waiting in ``now`` (the queue
    once ``here`` is saved; default ``queue``), else from the start again; None when nothing else waits."""
    now = queue if now is None else now
    live = [k for k in now if k != here]
    if not live:
        return None
    if here in queue:
        waiting = set(live)
        for k in queue[queue.index(here) + 1:]:
            if k in waiting:
                return k
    return live[0]


def _teacher_queue(request: Request, progress) -> list[tuple[str, str, str, str]]:
    """:func:`_grading_queue` of this teacher's students (the course's alone for an LMS course's instructor;
    the course as :func:`_teacher_or_login` found it, so a token is compared once)."""
    course = getattr(request.state, "grading_course", None)
    return _grading_queue(request.app.state.settings, _only(progress.progress(), course_students(request, course)))


def _labs_errors(settings) -> str:
    """A box per worksheet file that fails ``labs check`` (a broken live edit): the file, each problem's
    line and message, and whether its last good version is still what the students get."""
    from app.labs import library

    lib = library(settings)
    if lib is None:
        return ""
    lib.refresh()
    errors = dict(lib.errors)
    if not errors:
        return ""
    boxes = []
    for name, problems in sorted(errors.items()):
        items = []
        for p in problems:
            m = re.match(r"^(.*?):(\d+): (.*)$", p, re.S)
            line, msg = (m.group(2), m.group(3)) if m else ("", p)
            where = f"<b>{html.escape(name)}</b>" + (f", linha / line <b>{line}</b>" if line else "")
            items.append(f"<li>{where}: {html.escape(msg)}</li>")
        kept = ("a última versão boa continua no ar para os alunos / the last good version stays served to the"
                " students" if lib.served(name) else "este roteiro não está no ar / this worksheet is not served")
        boxes.append(f"<div class='lab-error' role='alert' data-file='{html.escape(name)}'><h2>⚠ Roteiro com"
                     f" problemas / worksheet with problems: <code>{html.escape(name)}</code></h2>"
                     f"<p>{kept}. Corrija e salve; rode <code>maglev-lab labs check</code> / fix and save.</p>"
                     f"<ul>{''.join(items)}</ul></div>")
    return "".join(boxes)


STRUGGLING = 3  #: wrong tries on one question (none right) that flag a student who may need help


def _worksheet_questions(settings, sheet: dict) -> list[tuple[str, str, float]]:
    """(step, question, points) of a worksheet in its order; where the worksheet is gone (removed, renamed),
    the questions its answers name."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, sheet["worksheet"])
    if ws is not None:
        return [(st.id, q.id, float(q.points)) for st in ws.header.steps for q in st.questions]
    seen: dict[tuple[str, str], float] = {}
    for student in sheet["students"]:
        for q in student["questions"]:
            seen.setdefault((q["step"], q["question"]), float(q["max_points"]))
    return [(s, q, pts) for (s, q), pts in seen.items()]


def _values_of(settings, worksheet: str, student: str, lang: str) -> list[str]:
    """A student's own values on a worksheet that varies them (its ``vary``), as the student reads them."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, worksheet)
    if ws is None or not ws.header.vary:
        return []
    return ws.values_text(ws.values_for(student), lang)


def _versions_box(settings, w: dict) -> str:
    """Where answers were graded on an older version of the worksheet (what grades them changed since: app.progress.
    grading_version; a new deadline or text changes nothing): how many, and the button that grades them again."""
    from app.labs import get_worksheet
    from app.progress import grading_version

    ws = get_worksheet(settings, w["worksheet"])
    if ws is None:
        return ""
    current = grading_version(ws)
    old = sum(1 for st in w["students"] for q in st["questions"]
              if q.get("kind") in REGRADED_KINDS and any(v != current for v in q.get("versions") or []))
    if not old:
        return ""
    wid = html.escape(w["worksheet"])
    return (f"<div class='versions' role='alert' data-worksheet='{wid}'><p>⚠ O roteiro <code>{wid}</code> mudou desde"
            f" algumas respostas: {old} questão(ões) de aluno têm respostas corrigidas com uma versão anterior"
            f" (resposta esperada, tolerância, pontos ou ajustes; versão atual: <code>{html.escape(current[:8])}</code>)."
            f" / The worksheet changed since some answers: {old} student question(s) hold answers graded against an"
            " earlier version.</p>"
            f"<form method='post' action='/instructor/regrade'><input type='hidden' name='worksheet' value='{wid}'>"
            "<button type='submit'>Corrigir de novo com a versão atual / regrade against the current version</button>"
            "</form><p class='note'>Perguntas de número e de escolha são conferidas de novo, cada uma com os valores com"
            " que o aluno respondeu; uma medição, com o valor lido na sessão do aluno (a tolerância e os pontos novos);"
            " uma lei de controle roda de novo com os critérios novos. Textos ficam com a nota dada à mão. / Number and"
            " choice questions are checked again on the values the student answered with; a measurement on the value"
            " read in the student's session; a control law is run again; texts keep their hand grade.</p></div>")


#: what a regrade checks again: a number or choice and a law in the compute queue (app.labs.regrade_job), a
#: measurement read in the student's session here, against the value it read (:func:`_regrade_measured`)
REGRADED_KINDS = ("number", "choice", "measure", "controller")
REGRADE_TIMEOUT = 900.0  #: [s] the longest a regrade of one worksheet may run in the compute queue


def _measured_in_session(a: dict) -> bool:
    """A measure answer checked on the value read in the student's own session (app.routes.worksheets keeps
    that value as the answer's ``expected``): the session is gone, so a regrade checks against that value."""
    return a["kind"] == "measure" and bool(a.get("session")) and a.get("expected") is not None


def _regrade_measured(ws, rows: list[dict]) -> list[dict]:
    """:func:`app.labs.regrade_job` for measurements read in a session: the value the session gave, the new
    version's tolerance and points (no run of the engine, so here and not in the compute queue)."""
    import json

    from maglev.labs import AnswerError

    updates = []
    for a in rows:
        cq = ws.questions.get((a["step"], a["question"]))
        if cq is None:
            continue
        on = json.loads(a["graded_on"]) if a.get("graded_on") else {}
        try:
            fb = ws.check(a["step"], a["question"], a["answer"], lang=a["lang"], attempt=a["attempt"],
                          expected=json.loads(a["expected"]),
                          extra={k: v for k, v in (on.get("chosen") or {}).items() if k in cq.q.own},
                          values={k: v for k, v in (on.get("values") or {}).items() if k in ws.header.vary})
        except (AnswerError, ValueError, TypeError):
            continue  # keeps its grade (and its ⟲)
        updates.append({"id": a["id"], "correct": fb.correct, "valid": fb.valid, "points": fb.points,
                        "relative_error": fb.relative_error, "direction": fb.direction, "message": fb.message,
                        "expected": json.loads(a["expected"])})
    return updates


def _points_at_try(ws, stored: list[dict], updates: list[dict]) -> None:
    """Each regraded right answer's points for the try it was, in place: 1 + the wrong answers the
    student gave the question before it since the last reset (those sharing its ``reset_at``), as the live
    check counted them, on the new grades (a regrade may turn an earlier answer right or wrong)."""
    new = {u["id"]: u for u in updates}
    wrong: dict[tuple, int] = {}
    for a in stored:  # oldest first
        key = (a["student_id"], a["step"], a["question"], a.get("reset_at"))
        u = new.get(a["id"])
        cq = ws.questions.get((a["step"], a["question"]))
        if u is not None and u["correct"] and cq is not None:
            u["points"] = ws.points_for(cq.q, wrong.get(key, 0) + 1)
        valid, correct = (u["valid"], u["correct"]) if u is not None else (a["valid"], a["correct"])
        if valid and not correct:
            wrong[key] = wrong.get(key, 0) + 1


def regrade_worksheet(request: Request, ws, progress) -> dict | None:
    """Check again, against the current version of ``ws``, its stored answers graded on another version (each
    number or choice a design or a run, each law a run: in the compute queue); None when another regrade of it
    is under way. Returns ``n`` (answers regraded) and ``changes`` (:func:`_score_changes`). Raises
    :class:`app.compute.Busy` when the queue is full."""
    from app.labs import labs_folder, regrade_job
    from app.progress import grading_version

    regrading = request.app.state.regrading  # the worksheets being regraded by this app: one regrade at a time each
    if not regrading.claim(ws.id):
        return None
    try:
        version = grading_version(ws)
        rows = [a for a in progress.answers_to_regrade(ws.id, version) if a["kind"] in REGRADED_KINDS]
        if not rows:
            return {"n": 0, "changes": []}
        before = progress.grades(worksheet=ws.id)
        keep = ("id", "student_id", "step", "question", "answer", "lang", "attempt", "graded_on")
        queued = [a for a in rows if not _measured_in_session(a)]
        updates = _regrade_measured(ws, [a for a in rows if _measured_in_session(a)])
        if queued:
            queue = request.app.state.compute
            updates += queue.run_blocking(  # a whole class's answers: longer than one student's job may take
                regrade_job, str(labs_folder(request.app.state.settings)), ws.id, ws.digest,
                [{k: a.get(k) for k in keep} for a in queued], timeout=max(queue.timeout, REGRADE_TIMEOUT))
        _points_at_try(ws, progress.all_answers(worksheet=ws.id), updates)
        n = progress.regrade(updates, version)
        return {"n": n, "changes": _score_changes(before, progress.grades(worksheet=ws.id))}
    finally:
        regrading.release(ws.id)


def _score_changes(before: list[dict], after: list[dict]) -> list[dict]:
    """Per student whose points changed: ``student_id``, ``name``, ``total`` (old, new) and ``questions``: each
    (step, question, old points, new points, old correct, new correct) that changed."""
    old = {(g["student_id"], g["step"], g["question"]): g for g in before}
    out: dict[str, dict] = {}
    for g in after:
        o = old.get((g["student_id"], g["step"], g["question"]))
        if o is None or (o["points"], o["correct"]) == (g["points"], g["correct"]):
            continue
        st = out.setdefault(g["student_id"], {"student_id": g["student_id"], "name": g["student_name"],
                                              "questions": []})
        st["questions"].append((g["step"], g["question"], o["points"], g["points"], o["correct"], g["correct"]))
    for sid, st in out.items():
        st["total"] = (sum(g["points"] for g in before if g["student_id"] == sid),
                       sum(g["points"] for g in after if g["student_id"] == sid))
    return sorted(out.values(), key=lambda st: name_key(st["name"]))


RT = Texts({
    "title": ("Correção refeita", "Regraded"),
    "back": ("voltar ao progresso da turma", "back to the class progress"),
    "done": ("{n} resposta(s) de «{w}» corrigida(s) de novo com a versão atual do roteiro.",
             "{n} answer(s) of “{w}” regraded against the current version of the worksheet."),
    "none": ("Nenhuma nota mudou.", "No score changed."),
    "some": ("A nota de {n} aluno(s) mudou:", "{n} student(s)' score changed:"),
    "total": ("total {a} → {b} pontos", "total {a} → {b} points"),
    "q": ("questão {n} ({step}): {a} → {b} pontos ({why})", "question {n} ({step}): {a} → {b} points ({why})"),
    "right": ("certa", "right"),
    "wrong": ("errada", "wrong"),
    "gained": ("ganhou", "gained"),
    "lost": ("perdeu", "lost"),
})


def _regrade_page(ws, out: dict, lang: str) -> HTMLResponse:
    """What a regrade changed: per student who gained or lost points, on which question, from
    what to what, and whether the answer turned right or wrong."""
    t = RT.of(lang)
    titles = _question_titles(ws, [], lang)
    items = []
    for st in out["changes"]:
        a, b = st["total"]
        qs = []
        for step, q, pa, pb, ca, cb in st["questions"]:
            info = titles.get((step, q)) or {"n": f"{step}/{q}", "step": step}
            why = f"{t['right'] if ca else t['wrong']} → {t['right'] if cb else t['wrong']}"
            qs.append(f"<li>{html.escape(t['q'].format(n=info['n'], step=info['step'], a=_n(pa, lang), b=_n(pb, lang), why=why))}"
                      "</li>")
        cls = "gained" if b > a else "lost"
        items.append(f"<li class='{cls}'><bdi>{html.escape(st['name'])}</bdi> <small class='sid'>#"
                     f"{html.escape(public_id(st['student_id'])[:6])}</small>: {t[cls]} · "
                     f"{html.escape(t['total'].format(a=_n(a, lang), b=_n(b, lang)))}<ul>{''.join(qs)}</ul></li>")
    back = "/instructor" + ("?lang=en" if lang == "en" else "")
    title = ws.header.title.get(lang)
    body = (f"<div class='no-refresh regrade-result'><h1>{t['title']}</h1><p><a href='{back}'>← {t['back']}</a></p>"
            f"<p class='saved' role='status'>{html.escape(t['done'].format(n=out['n'], w=title))}</p>"
            + (f"<p>{t['some'].format(n=len(items))}</p><ul class='changes'>{''.join(items)}</ul>" if items
               else f"<p>{t['none']}</p>") + "</div>")
    return _page(body, lang=lang)


@router.post("/instructor/regrade", summary="Check a worksheet's stored answers again against its current version",
             responses=UNAVAILABLE_RESPONSE)
async def regrade(request: Request, progress=Depends(get_progress)):
    """The login cookie or the Bearer token, and this host's ``Origin`` (as the hand-grading form). The answer
    is the page of what changed (not a redirect: the changes are not put in an address)."""
    from app.labs import get_worksheet
    from app.security import origin_allowed

    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    if not origin_allowed(request.headers):
        return _page("<h1>Professor</h1><p class='error'>pedido de outro site recusado / a request from another site"
                     " was refused</p>", 403)
    raw = (await request.body())[:4096].decode("utf-8", "replace")
    ws_id = (parse_qs(raw).get("worksheet") or [""])[0][:120]
    ws = get_worksheet(request.app.state.settings, ws_id)
    if ws is None:
        return _page(f"<h1>Professor</h1><p class='error'>não há roteiro '{html.escape(ws_id)}' / no such"
                     " worksheet</p>", 404)
    from fastapi.concurrency import run_in_threadpool

    from app.compute import Busy

    try:
        out = await run_in_threadpool(regrade_worksheet, request, ws, progress)
    except StoreUnavailable as exc:
        return _page(f"<h1>Professor</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    except Busy as exc:
        return _page(f"<h1>Professor</h1><p class='error'>o servidor está ocupado; tente de novo em {exc.retry_after:.0f} s"
                     f" / the server is busy; try again in {exc.retry_after:.0f} s</p>", 429,
                     headers=retry_after_header(exc.retry_after))
    except ValueError as exc:  # the file changed again while the regrade was queued
        return _page(f"<h1>Professor</h1><p class='error'>{html.escape(str(exc))}</p>", 409)
    if out is None:
        return _page("<h1>Professor</h1><p class='error'>este roteiro já está sendo corrigido de novo; aguarde e"
                     " recarregue / this worksheet is being regraded already; wait and reload</p>", 409)
    return _regrade_page(ws, out, _ilang(request))


def _n(v: float, lang: str = "pt") -> str:
    """Points as the page's language writes them (``2,5`` on the Portuguese pages; no thousands separator)."""
    return f"{v:g}".replace(".", ",") if lang == "pt" else f"{v:g}"


def grade_url(worksheet: str, student: str, step: str, question: str) -> str:
    """The grading form of one answer; the student named by their public id (never the identity itself)."""
    from urllib.parse import urlencode

    return "/instructor/grade?" + urlencode({"worksheet": worksheet, "student": public_id(student), "step": step,
                                             "question": question})


def _when(iso: str) -> str:
    """A time the page's script shows in the instructor's own time zone (UTC without it)."""
    return f"<time datetime='{html.escape(iso)}'>{html.escape(iso.replace('T', ' ')[:19])} UTC</time>"


def _question_titles(ws, questions: list[tuple[str, str, float]], lang: str) -> dict[tuple[str, str], dict]:
    """(step, question) -> what the page and the CSV call a question: ``n`` "2.1" (step 2, its 1st question),
    ``step`` the step's title, ``prompt`` the prompt (a tooltip), ``choices`` option id -> label. Without the
    worksheet (removed, renamed) the ids alone."""
    out: dict[tuple[str, str], dict] = {}
    if ws is not None:
        for i, st in enumerate(ws.header.steps, 1):
            for j, q in enumerate(st.questions, 1):
                out[(st.id, q.id)] = {"n": f"{i}.{j}", "step": st.title.get(lang), "prompt": q.prompt.get(lang),
                                      "choices": {c.id: c.label.get(lang) for c in q.choices}}
    for s, q, _pts in questions:
        out.setdefault((s, q), {"n": f"{s}/{q}", "step": s, "prompt": "", "choices": {}})
    return out


def _shown_answer(info: dict | None, kind: str | None, answer) -> str:
    """A stored answer as the instructor reads it: a choice by its option's label (its id when the option is gone)."""
    text = "" if answer is None else str(answer)
    if kind == "choice" and info and text in info["choices"]:
        return info["choices"][text]
    return text


def _tip(text: str, n: int = 220) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[: n - 1] + "…"


def _sheet_section(w: dict, questions: list[tuple[str, str, float]], values_of=None, current: str | None = None,
                   lms: dict | None = None, ws=None, lang: str = "pt", manage: bool = False) -> str:
    """One worksheet: a students x questions grid with each score out of the worksheet's total, then
    every answer in detail (folded). ``values_of(student_id)``: a student's own values (a worksheet's ``vary``),
    shown in a column of their own; ``current``: the worksheet's version (answers on another are marked ⟲);
    ``lms``: (student, worksheet) -> the cell of what reached the LMS and what waits (a column when any).
    Columns are named by the worksheet's step titles and question numbers (the ids in a tooltip); a choice
    answer by its option's label. ``manage``: each name links to the student's page (deadline,
    attempts, delete: the lab's instructor alone)."""
    t = PT.of(lang)
    wid = html.escape(w["worksheet"])
    total = sum(pts for _, _, pts in questions)
    titles = _question_titles(ws, questions, lang)
    # two students may pick the same name: each shows a short id, and a shared name is flagged. "The same"
    # also when it only looks the same (case, spaces, invisible characters, a Cyrillic "а": app/names.py);
    # <bdi> keeps a name stored before bidi controls were refused from turning the id after it around
    seen: dict[str, int] = {}
    for st in w["students"]:
        seen[name_key(st["name"])] = seen.get(name_key(st["name"]), 0) + 1

    def who(st) -> str:
        dup = seen[name_key(st["name"])] > 1
        flag = (" <span class='dup' title='mesmo nome de outro aluno / same name as another student'>⚠ nome"
                " repetido / same name</span>") if dup else ""
        if mixed_scripts(st["name"]):
            flag += (" <span class='dup mixed' title='letras de alfabetos diferentes numa palavra (ex.: um а"
                     " cirílico) / letters of different alphabets in one word (e.g. a Cyrillic а)'>⚠ letras"
                     " misturadas / mixed alphabets</span>")
        if dup:  # the class list's page shows them side by side and merges them
            flag += " <a class='merge-link' href='/instructor/turma#unir'>unir? / merge?</a>"
        mat = f" <small class='mat'>mat. {html.escape(st['matricula'])}</small>" if st.get("matricula") else ""
        return (f"<bdi>{html.escape(st['name'])}</bdi> <small class='sid'>#{html.escape(public_id(st['student_id'])[:6])}"
                f"</small>{flag}{mat}")

    def qname(s: str, q: str) -> str:
        info = titles[(s, q)]
        return (f"<span class='qn'>{html.escape(info['n'])}</span> {html.escape(info['step'])} "
                f"<small><code>{html.escape(s)}/{html.escape(q)}</code></small>")

    def qtip(s: str, q: str, pts: float) -> str:
        info = titles[(s, q)]
        return html.escape(f"{s}/{q} ({_n(pts, lang)} pt)" + (f": {_tip(info['prompt'])}" if info["prompt"] else ""))

    # two header rows: each step's title over its questions' numbers (the ids and the prompt in the tooltip)
    groups: list[list] = []
    for s, q, pts in questions:
        if groups and groups[-1][0] == s:
            groups[-1][1].append((q, pts))
        else:
            groups.append([s, [(q, pts)]])
    step_head = "".join(f"<th colspan='{len(qs)}' class='step' title='{html.escape(s)}'>"
                        f"{html.escape(titles[(s, qs[0][0])]['step'])}</th>" for s, qs in groups)
    head = "".join(f"<th class='q' title='{qtip(s, q, pts)}'>{html.escape(titles[(s, q)]['n'])}</th>"
                   for s, q, pts in questions)
    grid, detail, waiting = [], [], []
    has_values = bool(values_of and w["students"] and values_of(w["students"][0]["student_id"]))
    lms = {st: cell for (st, ws_id), cell in (lms or {}).items() if ws_id == w["worksheet"]}
    suffix = "&lang=en" if lang == "en" else ""
    for st in w["students"]:
        for q in st["questions"]:  # free-text answers not graded yet: listed above the grid, each a link
            if q.get("kind") == "text" and (not q.get("hand_graded") or q.get("stale")):
                link = html.escape(grade_url(w["worksheet"], st["student_id"], q["step"], q["question"]) + suffix)
                waiting.append(f"<li>{who(st)} · {qname(q['step'], q['question'])} <a href='{link}'>{t['grade_it']}"
                               "</a></li>")
        by = {(q["step"], q["question"]): q for q in st["questions"]}
        cells, struggling = [], False
        for s, qid, _pts in questions:
            q = by.get((s, qid))
            if q is None:
                cells.append(f"<td class='none' title='{t['not_answered']}'>·</td>")
                continue
            late = f" <span class='late' title='{t['late']}'>{ICONS['late']}</span>" if q.get("late") else ""
            if q.get("kind") == "text":  # graded by hand: a link to the grading form
                link = html.escape(grade_url(w["worksheet"], st["student_id"], s, qid) + suffix)
                if q.get("hand_graded"):
                    cells.append(f"<td class='ok graded'><a href='{link}' title='{t['graded_t']}'>"
                                 f"✔<small>{_n(q['points'], lang)}</small></a>{late}</td>")
                else:
                    cells.append(f"<td class='pending'><a href='{link}' title='{t['pending_t']}'>{t['grade_it']}</a>"
                                 f"{late}</td>")
                continue
            if current and any(v != current for v in q.get("versions") or []):
                late += f" <span class='old-version' title='{t['old']}'>⟲</span>"
            bad = not q["correct"] and q["attempts"] >= STRUGGLING
            struggling |= bad
            mark, cls = ("✔", "ok") if q["correct"] else ("✘", "no")
            tip = t["tries_t"].format(n=q["attempts"]) + " · " + t["last_t"].format(
                a=_tip(_shown_answer(titles.get((s, qid)), q.get("kind"), q.get("last_answer")), 80))
            if q["correct"] and q["points"] < q["max_points"]:  # right at a later try: fewer points
                tip += f" · {_n(q['points'], lang)} / {_n(q['max_points'], lang)} pt"
            cells.append(f"<td class='{cls}{' help' if bad else ''}' title='{html.escape(tip)}'>"
                         f"{mark}<small>{q['attempts']}</small>{late}</td>")
        help_ = (f" <span class='help' title='{t['help_t']}'>{t['help']}</span>") if struggling else ""
        vals = values_of(st["student_id"]) if values_of else []
        vals_td = f"<td class='values'>{'<br>'.join(html.escape(v) for v in vals)}</td>" if has_values else ""
        lms_td = (lms.get(st["student_id"]) or "<td class='lms none' title='não entrou pelo Moodle / not launched"
                  " from the LMS'>—</td>") if lms else ""
        if manage:
            help_ += (f" <a class='manage' href='/instructor/aluno?student={html.escape(public_id(st['student_id']))}"
                      f"{suffix}' title='{t['manage_t']}'>{t['manage']}</a>")
        grid.append(f"<tr><td class='who'>{who(st)}{help_}</td><td class='score'>{_n(st['points'], lang)} / "
                    f"{_n(total, lang)}</td>{lms_td}<td>{st['answered']} / {len(questions)}</td>{vals_td}"
                    f"{''.join(cells)}</tr>")
        for q in st["questions"]:
            ok = "✔" if q["correct"] else ("✎" if q.get("kind") == "text" else "✘")
            cls = "ok" if q["correct"] else ("pending" if q.get("kind") == "text" else "no")
            if q.get("late"):
                ok += f" <span class='late'>{ICONS['late']} {t['late_short']}</span>"
            info = titles.get((q["step"], q["question"]))
            shown = _shown_answer(info, q.get("kind"), q.get("last_answer"))
            name = qname(q["step"], q["question"]) if info else (f"<code>{html.escape(q['step'])}/"
                                                                  f"{html.escape(q['question'])}</code>")
            detail.append(f"<tr class='{cls}'><td>{who(st)}</td><td class='qname'>{name}</td><td class='res'>{ok}</td>"
                          f"<td>{q['attempts']}</td><td class='answer'>{html.escape(shown)}</td>"
                          f"<td>{_n(q['points'], lang)} / {_n(q['max_points'], lang)}</td>"
                          f"<td>{_when(q['last_answered'])}</td></tr>")
    title = ws.header.title.get(lang) if ws is not None else w["worksheet"]
    title += (" (rascunho)" if lang == "pt" else " (draft)") if ws is not None and ws.header.draft else ""  # a draft says so
    fixed = (f"<th rowspan='2'>{t['student']}</th><th rowspan='2'>{t['points']}</th>"
             + (f"<th rowspan='2'>{t['at_lms']}</th>" if lms else "")
             + f"<th rowspan='2'>{t['answered']}</th>"
             + (f"<th rowspan='2'>{t['values']}</th>" if has_values else ""))
    return (f"<section class='sheet' data-worksheet='{wid}'><h2><a href='/worksheet/{wid}' title='{wid}'>"
            f"{html.escape(title)}</a> <small>{t['students'].format(n=len(w['students']))} · "
            f"{t['points_of'].format(p=_n(total, lang))}</small></h2>"
            + (f"<div class='waiting'><p>{t['waiting'].format(n=len(waiting))}</p><ul>{''.join(waiting)}</ul></div>"
               if waiting else "") +
            f"<div class='table-wrap'><table class='class-grid'><thead><tr>{fixed}{step_head}</tr><tr>{head}</tr>"
            f"</thead><tbody>{''.join(grid)}</tbody></table></div>"
            f"<details><summary>{t['every']}</summary><div class='table-wrap'>"
            f"<table class='grades'><thead><tr><th>{t['student']}</th><th>{t['question']}</th><th>{t['correct']}</th>"
            f"<th>{t['attempts']}</th><th>{t['last']}</th><th>{t['points']}</th>"
            f"<th>{t['when']}</th></tr></thead><tbody>{''.join(detail)}</tbody></table></div></details></section>")


@router.post("/instructor/login", summary="Log in with the instructor token (sets an HttpOnly cookie)")
async def instructor_login(request: Request):
    token = _token(request)
    if token is None:
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    backoff, addr = _login_backoff(request), client_address(request)
    wait = backoff.retry_after(addr)
    if wait > 0:  # inside the back-off: not even compared
        return _too_many(wait)
    raw = (await request.body())[:4096].decode("utf-8", "replace")
    given = (parse_qs(raw).get("token") or [""])[0]
    if not hmac.compare_digest(given.encode(), token.encode()):
        wait = backoff.failed(addr)
        if wait > 0:
            return _too_many(wait)
        return _login("token errado / wrong token", 403)
    backoff.succeeded(addr)
    resp = RedirectResponse("/instructor", status_code=303)
    resp.set_cookie(COOKIE, new_login(token, LOGIN_SECONDS), max_age=LOGIN_SECONDS, httponly=True,
                    samesite="strict", path="/", secure=request.url.scheme == "https")
    return resp


def _too_many(wait: float) -> HTMLResponse:
    resp = _page(f"<h1>Professor · Instructor</h1><p class='error'>Muitas tentativas com token errado: espere "
                 f"{wait:.0f} s / too many wrong tokens: wait {wait:.0f} s</p>", 429)
    resp.headers.update(retry_after_header(wait))
    return resp


@router.post("/instructor/logout", summary="Log out: this login's cookie stops working")
def instructor_logout(request: Request):
    token = _token(request)
    nonce = login_valid(request.cookies.get(COOKIE), token) if token else None
    if nonce is not None:
        _revoked(request).revoke(nonce, LOGIN_SECONDS)
    resp = RedirectResponse("/instructor", status_code=303)
    resp.delete_cookie(COOKIE, path="/")
    if request.cookies.get(COURSE_COOKIE):  # and a course login from the LMS (its copy inside the iframe too)
        from app.security import delete_cookie

        for cross in (False, True):
            delete_cookie(resp, COURSE_COOKIE, cross_site=cross, path="/", httponly=True)
    return resp


# ---------------------------------------------------------------------------------------------
# grading a free-text answer by hand
# ---------------------------------------------------------------------------------------------
GT = Texts({
    "title": ("Corrigir resposta",
              "Grade an answer"),
    "back": ("voltar ao progresso da turma",
             "back to the class progress"),
    "student": ("Aluno(a)",
                "Student"),
    "question": ("Questão",
                 "Question"),
    "answer": ("Resposta do aluno",
               "The student's answer"),
    "when": ("enviada em",
             "sent"),
    "late": ("entregue com atraso",
             "handed in late"),
    "points": ("Nota (de 0 a {max})",
               "Points (0 to {max})"),
    "comment": ("Comentário para o aluno",
                "Comment for the student"),
    "save": ("Salvar nota",
             "Save grade"),
    "saved": ("Nota salva: o aluno a vê na página do roteiro.",
              "Grade saved: the student sees it on the worksheet page."),
    "none": ("Este aluno ainda não respondeu esta questão.",
             "This student has not answered this question yet."),
    "rubric": ("Rubrica (o que diz uma resposta completa; o aluno não a vê)",
               "Rubric (what a full answer says; the student does not see it)"),
    "not_text": ("Só questões de texto livre (kind = \"text\") são corrigidas à mão.",
                 "Only free-text questions (kind = \"text\") are graded by hand."),
    "range": ("A nota vai de 0 a {max}.",
              "Points go from 0 to {max}."),
    "origin": ("pedido de outro site recusado",
               "a request from another site was refused"),
    "current": ("Nota atual: {p} / {max}",
                "Current grade: {p} / {max}"),
    "stale": ("o aluno respondeu de novo depois desta nota",
              "the student answered again after this grade"),
    "attempts": ("envio(s)",
                 "submission(s)"),
    "history": ("respostas anteriores",
                "earlier answers"),
    "number": ("Escreva a nota com vírgula ou ponto decimal (2,5 ou 2.5).",
               "Write the grade with a decimal point or comma (2.5 or 2,5)."),
    "stay": ("Só salvar, sem ir à próxima",
             "Save only, stay on this answer"),
    "queue": ("Fila de correção: {n} resposta(s) de texto aguardando nota{here}.",
              "Grading queue: {n} text answer(s) waiting for a grade{here}."),
    "queue_here": (", esta inclusa", ", this one included"),
    "queue_empty": ("Nenhuma resposta de texto aguardando correção.",
                    "No text answer is waiting for a grade."),
    "skip": ("pular para a próxima sem salvar →",
             "skip to the next without saving →"),
    "keys": ("Atalhos: Ctrl+Enter salva e vai para a próxima; Ctrl+Shift+Enter pula para a próxima sem salvar.",
             "Shortcuts: Ctrl+Enter saves and goes to the next; Ctrl+Shift+Enter skips to the next without saving."),
    "saved_next": ("Nota salva ({who} · {q}). Esta é a próxima resposta a corrigir.",
                   "Grade saved ({who} · {q}). This is the next answer to grade."),
    "review": ("rever a anterior",
               "review the previous one"),
    "saved_last": ("Nota salva: o aluno a vê na página do roteiro. Não há mais respostas de texto aguardando correção.",
                   "Grade saved: the student sees it on the worksheet page. No more text answers wait for a grade."),
})


def _ilang(request: Request) -> str:
    c = request.query_params.get("lang") or request.cookies.get("maglev_lang")
    return "en" if c == "en" else "pt"


def _text_question(request: Request, worksheet: str, step: str, question: str):
    """The worksheet's question, when it is a free-text one (else None)."""
    from app.labs import get_worksheet

    ws = get_worksheet(request.app.state.settings, worksheet)
    cq = ws.questions.get((step, question)) if ws is not None else None
    return cq.q if cq is not None and cq.q.kind == "text" else None


def _teacher_or_login(request: Request, student: str) -> HTMLResponse | None:
    """As :func:`_instructor_or_login`, and an LMS course's instructor for a student of that course."""
    state = instructor_state(request)
    course = course_of(request) if state not in ("ok", "throttled") else None
    request.state.grading_course = course
    if course is not None:
        try:
            mine = student in course_students(request, course)
        except Exception:  # noqa: BLE001 - the database away
            mine = False
        return None if mine else _page("<h1>Professor · Instructor</h1><p class='error'>Este aluno não é da sua"
                                       " turma do Moodle / this student is not in your LMS course.</p>", 403)
    return _instructor_or_login(request, state)


def _grade_page(request: Request, progress, worksheet: str, student: str, step: str, question: str,
                msg: str = "", error: str = "", status: int = 200, typed: str | None = None,
                msg_html: str = "") -> HTMLResponse:
    """The grading form of one answer; ``typed``: the points as the teacher typed them (a refused value kept
    in the field); ``msg_html``: a message already escaped (the saved one, with its link back)."""
    t = GT.of(_ilang(request))
    lang = _ilang(request)
    q = _text_question(request, worksheet, step, question)
    back = "/instructor" + ("?lang=en" if lang == "en" else "")
    head = (f"<h1>{t['title']}</h1><p><a href='{back}'>← {t['back']}</a></p>"
            + (f"<p class='ok saved' role='status'>{html.escape(msg)}</p>" if msg else "")
            + (f"<p class='ok saved' role='status'>{msg_html}</p>" if msg_html else "")
            + (f"<p class='error'>{html.escape(error)}</p>" if error else ""))
    if q is None:
        return _page(head + f"<p class='error'>{t['not_text']}</p>", 404)
    try:
        mine = [a for a in progress.answers_of(student, worksheet, worksheet_dues(request.app.state.settings))
                if a["step"] == step and a["question"] == question]
        grade = progress.hand_grades_of(student, worksheet).get((student, worksheet, step, question))
        name = progress.student_name(student) or ""
        queue = _teacher_queue(request, progress)
    except StoreUnavailable as exc:
        return _page(head + f"<p class='error'>{html.escape(str(exc))}</p>", 503)
    prompt = html.escape(q.prompt.get(lang))
    info = (f"<p><strong>{t['student']}:</strong> <bdi>{html.escape(name)}</bdi> <small class='sid'>#{html.escape(public_id(student)[:6])}"
            f"</small> · <strong>{t['question']}:</strong> <code>{html.escape(worksheet)} {html.escape(step)}/"
            f"{html.escape(question)}</code> ({_n(q.points, lang)} pt)</p><blockquote class='prompt'>{prompt}</blockquote>")
    if q.rubric is not None:  # the author's rubric: here, where the answer is graded, and nowhere a student reads
        info += (f"<div class='rubric'><p><strong>{t['rubric']}</strong></p>"
                 f"<blockquote class='rubric-text'>{html.escape(q.rubric.get(lang))}</blockquote></div>")
    if not mine:
        return _page(head + info + f"<p class='error'>{t['none']}</p>", 404)
    last = mine[-1]
    late = f" · <span class='late'>{ICONS['late']} {t['late']}</span>" if last.get("late") else ""
    from app.progress import _iso

    body = (f"<h2>{t['answer']}</h2><p><small>{t['when']} {_when(_iso(last['created_at']))} · {len(mine)}"
            f" {t['attempts']}{late}</small></p><div class='answer-text'>{html.escape(str(last['answer']))}</div>")
    if len(mine) > 1:
        older = "".join(f"<li>{_when(_iso(a['created_at']))}: <div class='answer-text'>{html.escape(str(a['answer']))}"
                        f"</div></li>" for a in mine[:-1])
        body += f"<details><summary>{t['history']}</summary><ol>{older}</ol></details>"
    cur = ""
    if grade is not None:
        cur = f"<p class='current'>{t['current'].format(p=_n(grade['points'], lang), max=_n(grade['max_points'], lang))}"
        if grade["answer_id"] != last["id"]:
            cur += f" · <span class='late'>{t['stale']}</span>"
        cur += "</p>"
    pts = typed if typed is not None else ("" if grade is None else _n(grade["points"], lang))
    comment = "" if grade is None else html.escape(grade["comment"])
    here = (worksheet, student, step, question)
    nxt = _next_in(queue, here)
    suffix = "&lang=en" if lang == "en" else ""
    if queue:
        skip = (f" <a class='skip' id='skip-next' href='{html.escape(grade_url(*nxt) + suffix)}'>{t['skip']}</a>"
                if nxt is not None else "")
        box = (f"<div class='grading-queue' data-left='{len(queue)}'><p><strong>{t['queue'].format(n=len(queue), here=t['queue_here'] if here in queue else '')}"
               f"</strong>{skip}</p><p class='keys'><small>{t['keys']}</small></p></div>")
    else:
        box = f"<div class='grading-queue' data-left='0'><p>{t['queue_empty']}</p></div>"
    action = "/instructor/grade" + ("?lang=en" if request.query_params.get("lang") == "en" else "")
    form = (f"{cur}<form method='post' action='{action}' class='hand-grade-form'>"
            f"<input type='hidden' name='worksheet' value='{html.escape(worksheet)}'>"
            f"<input type='hidden' name='student' value='{html.escape(public_id(student))}'>"
            f"<input type='hidden' name='step' value='{html.escape(step)}'>"
            f"<input type='hidden' name='question' value='{html.escape(question)}'>"
            f"<label>{t['points'].format(max=_n(q.points, lang))} <input type='text' name='points' required"
            f" value='{html.escape(pts)}' inputmode='decimal' autocomplete='off' size='6' autofocus"
            f" aria-describedby='points-hint' data-max='{q.points:g}'></label> <small id='points-hint'>{t['number']}"
            f"</small><label>{t['comment']}<br><textarea name='comment' rows='5' maxlength='4000'>{comment}</textarea>"
            f"</label><button type='submit' name='then' value='next'>{t['save']}</button> "
            f"<button type='submit' name='then' value='stay' class='secondary'>{t['stay']}</button></form>")
    return _page(head + info + body + box + form, status, lang=lang)


def _instructor_or_login(request: Request, state: str | None = None) -> HTMLResponse | None:
    """None for the lab's instructor (the token); else the page to show: the login form, or for an LMS course's
    instructor the one line that this page is the lab admin's (class lists, regrading: every course's).
    ``state``: :func:`instructor_state` already taken (each comparison of a wrong token counts once in the
    back-off: tests/test_security_semester.py::
    test_wrong_bearer_tokens_meet_the_login_back_off_on_every_route)."""
    state = instructor_state(request) if state is None else state
    if state not in ("ok", "throttled") and course_of(request) is not None:
        return _page("<h1>Professor · Instructor</h1><p class='error'>Esta página é do administrador do laboratório"
                     " (token do professor); pelo Moodle você vê e corrige a sua turma em <a href='/instructor'>"
                     "/instructor</a>. / This page is the lab admin's (the instructor token); from the LMS you see and"
                     " grade your course on /instructor.</p>", 403)
    if state == "disabled":
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    if state == "throttled":
        return _too_many(_throttle_wait(request))
    if state != "ok":
        return _login("token errado / wrong token" if state == "wrong" else "", 403 if state == "wrong" else 401)
    return None


@router.get("/instructor/grade", response_class=HTMLResponse, summary="A free-text answer and the form to grade it")
def grade_form(request: Request, worksheet: str = Query(..., max_length=120), student: str = Query(..., max_length=64),
               step: str = Query(..., max_length=120), question: str = Query(..., max_length=120),
               saved: int = 0, last: int = 0, pw: str = Query("", max_length=120), ps: str = Query("", max_length=64),
               pst: str = Query("", max_length=120), pq: str = Query("", max_length=120),
               progress=Depends(get_progress)):
    """``saved=1``: the grade was saved (``last=1``: and nothing else waits); ``pw, ps, pst, pq``: the answer just
    saved when this is the next one of the queue (a link back to it)."""
    sid = progress.student_of_public(student) or ""
    refused = _teacher_or_login(request, sid)
    if refused is not None:
        return refused
    lang = _ilang(request)
    t = GT.of(lang)
    msg, msg_html = "", ""
    if saved and pw and ps and pst and pq:
        prev = progress.student_of_public(ps)
        course = getattr(request.state, "grading_course", None)
        if prev and course is not None and prev not in course_students(request, course):
            prev = None  # a course's instructor reads the names of their students alone
        who = (progress.student_name(prev) or "") if prev else ""
        url = "/instructor/grade?" + _grade_query({"worksheet": pw, "student": ps, "step": pst, "question": pq},
                                                  lang)
        msg_html = (html.escape(t["saved_next"].format(who=who, q=f"{pst}/{pq}")) +
                    f" <a href='{html.escape(url)}' class='prev'>{t['review']}</a>")
    elif saved:
        msg = t["saved_last"] if last else t["saved"]
    return _grade_page(request, progress, worksheet, sid, step, question, msg=msg, msg_html=msg_html)


def _grade_query(params: dict, lang: str) -> str:
    from urllib.parse import urlencode

    return urlencode({**params, **({"lang": "en"} if lang == "en" else {})})


@router.post("/instructor/grade", response_class=HTMLResponse, summary="Save a hand grade (points and a comment)",
             responses=UNAVAILABLE_RESPONSE)
async def grade_save(request: Request, progress=Depends(get_progress)):
    """The instructor's login cookie (SameSite=Strict: another site's form does not carry it) or the Bearer
    token; a browser's ``Origin``, when sent, must be this host. The form's fields: worksheet, student,
    step, question, points (0 to the question's points), comment."""
    from app.security import origin_allowed

    raw = (await request.body())[:64 * 1024].decode("utf-8", "replace")
    form = {k: v[0] for k, v in parse_qs(raw, keep_blank_values=True).items()}
    ws_id, student, step, question = (form.get(k, "")[:120] for k in ("worksheet", "student", "step", "question"))
    student = progress.student_of_public(student) or ""  # the form carries the public id (grade_url)
    refused = _teacher_or_login(request, student)
    if refused is not None:
        return refused
    t = GT.of(_ilang(request))
    if not origin_allowed(request.headers):  # a course instructor's cookie is SameSite=None inside the LMS
        return _page(f"<h1>{t['title']}</h1><p class='error'>{t['origin']}</p>", 403)
    q = _text_question(request, ws_id, step, question)
    if q is None:
        return _page(f"<h1>{t['title']}</h1><p class='error'>{t['not_text']}</p>", 404)
    comment = form.get("comment", "").replace("\r\n", "\n")[:4000]
    from maglev.controls import parse_number

    typed = form.get("points", "")[:40]
    try:  # as a number answer is read: "2,5", "2.5" (the field is text, inputmode=decimal)
        points = parse_number(typed)
    except ValueError:
        points = float("nan")
    if not (0 <= points <= q.points):  # also NaN
        return _grade_page(request, progress, ws_id, student, step, question, typed=typed,
                           error=t["range"].format(max=_n(q.points, _ilang(request))), status=422)
    here = (ws_id, student, step, question)
    try:
        before = _teacher_queue(request, progress)
        progress.set_hand_grade(student_id=student, worksheet=ws_id, step=step, question=question, points=points,
                                max_points=q.points, comment=comment)
    except KeyError:
        return _grade_page(request, progress, ws_id, student, step, question, status=404)
    except StoreUnavailable as exc:  # not queued: the instructor saves again when the database is back
        return _page(f"<h1>{t['title']}</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    suffix = "&lang=en" if request.query_params.get("lang") == "en" else ""
    if form.get("then") != "stay":  # on to the next answer waiting
        try:
            nxt = _next_in(before, here, _teacher_queue(request, progress))
        except StoreUnavailable:
            nxt = None
        if nxt is not None:
            from urllib.parse import urlencode

            prev = urlencode({"pw": ws_id, "ps": public_id(student), "pst": step, "pq": question})
            return RedirectResponse(grade_url(*nxt) + f"&saved=1&{prev}{suffix}", status_code=303)
        return RedirectResponse(grade_url(*here) + f"&saved=1&last=1{suffix}", status_code=303)
    return RedirectResponse(grade_url(*here) + f"&saved=1{suffix}", status_code=303)
