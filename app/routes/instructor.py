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

An LMS course's instructor (issue 24) needs no token: their launch (app/routes/lti.py) sets a course login
(cookie ``maglev_course``: the course, its expiry, an HMAC; 8 h) that opens ``/instructor``, its CSV and JSON,
and the hand grading of that course's students alone (:func:`teacher`, :func:`require_teacher`): the
students whose launch came from that course, or whom its roster lists. The class lists, codes and regrading
stay the token's (every course's students).
"""

from __future__ import annotations

import hmac
import html
import re
import threading
import time
from urllib.parse import parse_qs

import sqlalchemy as sa
from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.progress import UNAVAILABLE_RESPONSE, StoreUnavailable
from app.dependencies import get_progress
from app.names import mixed_scripts, name_key
from app.security import Backoff, client_address, login_valid, new_login, public_id, retry_after_header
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
_revoked: dict[str, float] = {}  # nonce -> when its login would expire (wall clock)
_revoked_lock = threading.Lock()


def _login_backoff(request: Request) -> Backoff:
    """One per app (its addresses' failures)."""
    st = request.app.state
    b = getattr(st, "login_backoff", None)
    if b is None:
        b = st.login_backoff = Backoff(free=st.settings.login_free_failures)
    return b


def _login_ok(cookie: str, token: str) -> bool:
    nonce = login_valid(cookie, token)
    if nonce is None:
        return False
    with _revoked_lock:
        return nonce not in _revoked


def instructor_state(request: Request) -> str:
    """'ok', 'disabled', 'missing', 'wrong' or 'throttled'. A Bearer token is compared only outside its
    address's back-off, and a wrong one counts in it: one back-off with the login form for every route
    that compares the token (issue 23, row 8: 1253 wrong guesses in 3 s on the HTML routes, never a 429)."""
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
        return "ok" if _login_ok(cookie, token) else "wrong"
    return "missing"


def _throttle_wait(request: Request) -> float:
    return max(1.0, _login_backoff(request).retry_after(client_address(request)))


# -- the instructor of one course, launched from the LMS (issue 24) ------------------------------------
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


@router.get("/api/instructor/progress", summary="Class progress: per worksheet, who answered what",
            responses=UNAVAILABLE_RESPONSE)
def progress_json(progress=Depends(get_progress), allowed=Depends(require_teacher)):
    data = _only(progress.progress(), allowed)  # a 503 while the database is away (app.progress.StoreUnavailable)
    for w in data["worksheets"]:  # each student by the public id, never the identity (issue 23, row 16)
        w["students"] = [{**st, "student_id": public_id(st["student_id"])} for st in w["students"]]
    return data


@router.get("/api/instructor/grades.csv", summary="The grades as CSV (one row per student and question)",
            response_class=Response, responses=UNAVAILABLE_RESPONSE)
def grades_csv(request: Request, progress=Depends(get_progress), allowed=Depends(require_teacher),
               lang: str = Query("en", pattern="^(pt|en)$", description="pt: ';' and a decimal comma")):
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    settings = request.app.state.settings

    def values_of(worksheet: str, student: str) -> str:
        return " · ".join(_values_of(settings, worksheet, student, lang))
    from app.routes.classlist import worksheet_points

    return Response("\ufeff" + progress.grades_csv(lang, values_of, lambda w: worksheet_points(settings, w), allowed),
                    media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="maglev-grades-{stamp}.csv"',
                             "Cache-Control": "no-store"})


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
def _page(body: str, status: int = 200, headers: dict | None = None) -> HTMLResponse:
    return HTMLResponse(f"""<!doctype html><html lang="pt-BR"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>Professor — Maglev Lab</title>
<link rel="stylesheet" href="/static/worksheet.css"></head><body class="instructor"><main>
<nav class="top"><a href="/">Maglev Lab</a></nav>{body}</main>
<script src="/static/instructor.js" defer></script></body></html>""", status_code=status,
                        headers={"Cache-Control": "no-store", **(headers or {})})


def _login(msg: str = "", status: int = 200) -> HTMLResponse:
    err = f"<p class='error'>{html.escape(msg)}</p>" if msg else ""
    return _page(f"""<h1>Professor · Instructor</h1>{err}
<form method="post" action="/instructor/login" class="login"><label>Token do professor / instructor token
<input type="password" name="token" autocomplete="current-password" required></label>
<button type="submit">Entrar / Log in</button></form>""", status)


@router.get("/instructor", response_class=HTMLResponse, summary="The instructor's page (class progress)")
def instructor_page(request: Request, progress=Depends(get_progress)):
    state, course = teacher(request)
    if state == "disabled":
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    if state == "throttled":
        return _too_many(_throttle_wait(request))
    if state != "ok":
        return _login("token errado / wrong token" if state == "wrong" else "", 403 if state == "wrong" else 200)
    try:
        allowed = course_students(request, course)
        data = _only(progress.progress(), allowed)
    except StoreUnavailable as exc:
        return _page(f"<h1>Progresso da turma · Class progress</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    except sa.exc.SQLAlchemyError as exc:  # the LTI tables on a database away
        return _page(f"<h1>Progresso da turma · Class progress</h1><p class='error'>{html.escape(str(exc)[:200])}</p>",
                     503)
    title = ("<h1>Progresso da turma · Class progress</h1>" if course is None else
             f"<h1>Turma do Moodle: {html.escape(course.get('title') or course['context_id'])}</h1><p class='course'>"
             "Você entrou pelo Moodle como professor(a) deste curso: aqui estão só os alunos dele / you came from the"
             " LMS as this course's instructor: only its students are here.</p>")
    parts = [title,
             "<p><a href='/api/instructor/grades.csv?lang=pt' download>Notas em CSV (planilha em português)</a> · "
             "<a href='/api/instructor/grades.csv' download>grades as CSV (English)</a> · "
             "<a href='/api/instructor/progress'>JSON</a> · <span class='refresh' id='refreshed'>atualiza sozinha a"
             " cada 20 s / refreshes every 20 s</span></p>"]
    if course is None:
        parts.append("<p class='class-link'><a href='/instructor/turma'>Turma e códigos pessoais (lista da turma,"
                     " códigos, unir registros) / class list and personal codes</a> · <a href='/api/instructor/"
                     "totals.csv?lang=pt' download>notas por aluno em CSV (matrícula, e-mail, total) / totals per"
                     " student</a></p>")
    parts.append("<form method='post' action='/instructor/logout'><button type='submit' class='link'>sair / log out"
                 "</button></form>")
    if course is None:
        parts.append(_labs_errors(request.app.state.settings))
    else:
        from app.routes.lti import roster_section

        parts.append(roster_section(request, course))
    if data.get("queued"):
        parts.append(f"<p class='queued'>{data['queued']} resposta(s) na fila, a caminho do banco de dados / "
                     f"{data['queued']} answer(s) queued on their way to the database.</p>")
    if not data["worksheets"]:
        parts.append("<p>Nenhuma resposta ainda / no answers yet.</p>")
    settings = request.app.state.settings
    regraded = request.query_params.get("regraded")
    if regraded is not None and regraded.isdigit():
        parts.append(f"<p class='saved' role='status'>{int(regraded)} resposta(s) corrigida(s) de novo com a versão"
                     f" atual do roteiro / answer(s) regraded against the current version.</p>")
    try:  # the class list's matrícula beside each name (issue 24)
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

        ws = get_worksheet(settings, w["worksheet"])
        parts.append((_versions_box(settings, w) if course is None else "") + _sheet_section(
            w, _worksheet_questions(settings, w), lambda student, _w=w["worksheet"]: _values_of(settings, _w, student, "pt"),
            ws.digest if ws is not None else None, lms))
    return _page("".join(parts))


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
    """Where answers were checked on an older version of the worksheet (its file changed since): how many, and
    the button that checks them again against the current one."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, w["worksheet"])
    if ws is None:
        return ""
    old = sum(1 for st in w["students"] for q in st["questions"]
              if q.get("kind") in REGRADED_KINDS and any(v != ws.digest for v in q.get("versions") or []))
    if not old:
        return ""
    wid = html.escape(w["worksheet"])
    return (f"<div class='versions' role='alert' data-worksheet='{wid}'><p>⚠ O roteiro <code>{wid}</code> mudou desde"
            f" algumas respostas: {old} questão(ões) de aluno (de número ou de escolha) têm respostas corrigidas com uma"
            f" versão anterior (versão atual: <code>{html.escape(ws.digest[:8])}</code>). / The worksheet changed"
            f" since some answers: {old} student question(s) (number or choice) hold answers graded against an"
            " earlier version.</p>"
            f"<form method='post' action='/instructor/regrade'><input type='hidden' name='worksheet' value='{wid}'>"
            "<button type='submit'>Corrigir de novo com a versão atual / regrade against the current version</button>"
            "</form><p class='note'>Perguntas de número e de escolha são conferidas de novo, cada uma com os valores com"
            " que o aluno respondeu; medições (lidas na sessão do aluno), leis de controle e textos ficam com a nota"
            " que tiveram, marcadas ⟲ na grade. / Number and choice questions are checked again, each on the values"
            " the student answered with; measurements (read in the student's session), control laws and texts keep"
            " their grade, marked ⟲ in the grid.</p></div>")


REGRADED_KINDS = ("number", "choice")  #: what a regrade checks again (app.labs.regrade_job)
REGRADE_TIMEOUT = 900.0  #: [s] the longest a regrade of one worksheet may run in the compute queue
_regrading: set[str] = set()  # worksheets being regraded in this process: one regrade at a time each
_regrading_lock = threading.Lock()


def regrade_worksheet(request: Request, ws, progress) -> int | None:
    """Check again, against the current version of ``ws``, its stored number and choice answers checked on
    another version, in the compute queue (each is a design or a run); None when another regrade of it is
    under way. Raises :class:`app.compute.Busy` when the queue is full."""
    from app.labs import labs_folder, regrade_job

    with _regrading_lock:
        if ws.id in _regrading:
            return None
        _regrading.add(ws.id)
    try:
        rows = [a for a in progress.answers_to_regrade(ws.id, ws.digest) if a["kind"] in REGRADED_KINDS]
        if not rows:
            return 0
        keep = ("id", "student_id", "step", "question", "answer", "lang", "attempt", "graded_on")
        queue = request.app.state.compute
        updates = queue.run_blocking(  # a whole class's answers: longer than one student's job may take
            regrade_job, str(labs_folder(request.app.state.settings)), ws.id, ws.digest,
            [{k: a.get(k) for k in keep} for a in rows], timeout=max(queue.timeout, REGRADE_TIMEOUT))
        return progress.regrade(updates, ws.digest)
    finally:
        with _regrading_lock:
            _regrading.discard(ws.id)


@router.post("/instructor/regrade", summary="Check a worksheet's stored answers again against its current version",
             responses=UNAVAILABLE_RESPONSE)
async def regrade(request: Request, progress=Depends(get_progress)):
    """The login cookie or the Bearer token, and this host's ``Origin`` (as the hand-grading form)."""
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
        n = await run_in_threadpool(regrade_worksheet, request, ws, progress)
    except StoreUnavailable as exc:
        return _page(f"<h1>Professor</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    except Busy as exc:
        return _page(f"<h1>Professor</h1><p class='error'>o servidor está ocupado; tente de novo em {exc.retry_after:.0f} s"
                     f" / the server is busy; try again in {exc.retry_after:.0f} s</p>", 429,
                     headers=retry_after_header(exc.retry_after))
    except ValueError as exc:  # the file changed again while the regrade was queued
        return _page(f"<h1>Professor</h1><p class='error'>{html.escape(str(exc))}</p>", 409)
    if n is None:
        return _page("<h1>Professor</h1><p class='error'>este roteiro já está sendo corrigido de novo; aguarde e"
                     " recarregue / this worksheet is being regraded already; wait and reload</p>", 409)
    return RedirectResponse(f"/instructor?regraded={n}", status_code=303)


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


def _sheet_section(w: dict, questions: list[tuple[str, str, float]], values_of=None, current: str | None = None,
                   lms: dict | None = None) -> str:
    """One worksheet: a students x questions grid with each score out of the worksheet's total, then
    every answer in detail (folded). ``values_of(student_id)``: a student's own values (a worksheet's ``vary``),
    shown in a column of their own; ``current``: the worksheet's version (answers on another are marked ⟲);
    ``lms``: (student, worksheet) -> the cell of what reached the LMS and what waits (a column when any)."""
    wid = html.escape(w["worksheet"])
    total = sum(pts for _, _, pts in questions)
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
        if dup:  # the class list's page shows them side by side and merges them (issue 24)
            flag += " <a class='merge-link' href='/instructor/turma#unir'>unir? / merge?</a>"
        mat = f" <small class='mat'>mat. {html.escape(st['matricula'])}</small>" if st.get("matricula") else ""
        return (f"<bdi>{html.escape(st['name'])}</bdi> <small class='sid'>#{html.escape(public_id(st['student_id'])[:6])}"
                f"</small>{flag}{mat}")

    head = "".join(f"<th title='{html.escape(s)}/{html.escape(q)} ({_n(pts)} pt)'><code>{html.escape(s)}/"
                   f"{html.escape(q)}</code></th>" for s, q, pts in questions)
    grid, detail, waiting = [], [], []
    has_values = bool(values_of and w["students"] and values_of(w["students"][0]["student_id"]))
    lms = {st: cell for (st, ws_id), cell in (lms or {}).items() if ws_id == w["worksheet"]}
    for st in w["students"]:
        for q in st["questions"]:  # free-text answers not graded yet: listed above the grid, each a link
            if q.get("kind") == "text" and (not q.get("hand_graded") or q.get("stale")):
                link = html.escape(grade_url(w["worksheet"], st["student_id"], q["step"], q["question"]))
                waiting.append(f"<li>{who(st)} · <code>{html.escape(q['step'])}/{html.escape(q['question'])}</code>"
                               f" <a href='{link}'>✎ corrigir / grade</a></li>")
        by = {(q["step"], q["question"]): q for q in st["questions"]}
        cells, struggling = [], False
        for s, qid, _pts in questions:
            q = by.get((s, qid))
            if q is None:
                cells.append("<td class='none' title='sem resposta / not answered'>·</td>")
                continue
            late = " <span class='late' title='entregue com atraso / handed in late'>⏰</span>" if q.get("late") else ""
            if q.get("kind") == "text":  # graded by hand: a link to the grading form
                link = html.escape(grade_url(w["worksheet"], st["student_id"], s, qid))
                if q.get("hand_graded"):
                    cells.append(f"<td class='ok graded'><a href='{link}' title='nota dada; rever / graded; review'>"
                                 f"✔<small>{_n(q['points'])}</small></a>{late}</td>")
                else:
                    cells.append(f"<td class='pending'><a href='{link}' title='aguardando correção; corrigir /"
                                 f" awaiting grading; grade it'>✎ corrigir</a>{late}</td>")
                continue
            if current and any(v != current for v in q.get("versions") or []):
                late += (" <span class='old-version' title='corrigida com uma versão anterior do roteiro / graded"
                         " against an earlier version'>⟲</span>")
            bad = not q["correct"] and q["attempts"] >= STRUGGLING
            struggling |= bad
            mark, cls = ("✔", "ok") if q["correct"] else ("✘", "no")
            cells.append(f"<td class='{cls}{' help' if bad else ''}' title='tentativas / attempts: {q['attempts']}'>"
                         f"{mark}<small>{q['attempts']}</small>{late}</td>")
        help_ = (" <span class='help' title='várias tentativas erradas numa questão / many wrong tries on a"
                 " question'>⚑ precisa de ajuda? / needs help?</span>") if struggling else ""
        vals = values_of(st["student_id"]) if values_of else []
        vals_td = f"<td class='values'>{'<br>'.join(html.escape(v) for v in vals)}</td>" if has_values else ""
        lms_td = (lms.get(st["student_id"]) or "<td class='lms none' title='não entrou pelo Moodle / not launched"
                  " from the LMS'>—</td>") if lms else ""
        grid.append(f"<tr><td class='who'>{who(st)}{help_}</td><td class='score'>{_n(st['points'])} / {_n(total)}</td>"
                    f"{lms_td}<td>{st['answered']} / {len(questions)}</td>{vals_td}{''.join(cells)}</tr>")
        for q in st["questions"]:
            ok = "✔" if q["correct"] else ("✎" if q.get("kind") == "text" else "✘")
            cls = "ok" if q["correct"] else ("pending" if q.get("kind") == "text" else "no")
            if q.get("late"):
                ok += " <span class='late'>⏰ atrasada / late</span>"
            detail.append(f"<tr class='{cls}'><td>{who(st)}</td><td><code>{html.escape(q['step'])}"
                          f"/{html.escape(q['question'])}</code></td><td class='res'>{ok}</td>"
                          f"<td>{q['attempts']}</td><td>{html.escape(str(q['last_answer']))}</td>"
                          f"<td>{_n(q['points'])} / {_n(q['max_points'])}</td><td>{_when(q['last_answered'])}</td></tr>")
    return (f"<section class='sheet' data-worksheet='{wid}'><h2><a href='/worksheet/{wid}'>{wid}</a> "
            f"<small>{len(w['students'])} aluno(s) / student(s) · {_n(total)} pontos / points</small></h2>"
            + (f"<div class='waiting'><p>{len(waiting)} resposta(s) de texto aguardando correção / text answer(s)"
               f" awaiting grading:</p><ul>{''.join(waiting)}</ul></div>" if waiting else "") +
            "<div class='table-wrap'><table class='class-grid'><thead><tr><th>aluno/student</th>"
            f"<th>pontos/points</th>{'<th>no Moodle/at the LMS</th>' if lms else ''}<th>respondidas/answered</th>"
            f"{'<th>valores do aluno/student values</th>' if has_values else ''}{head}</tr></thead>"
            f"<tbody>{''.join(grid)}</tbody></table></div>"
            "<details><summary>todas as respostas / every answer</summary><div class='table-wrap'>"
            "<table class='grades'><thead><tr><th>aluno/student</th><th>questão/question</th><th>certo/correct</th>"
            "<th>tentativas/attempts</th><th>última resposta/last answer</th><th>pontos/points</th>"
            f"<th>quando/when</th></tr></thead><tbody>{''.join(detail)}</tbody></table></div></details></section>")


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
        now = time.time()
        with _revoked_lock:
            for k, exp in list(_revoked.items()):
                if exp < now:
                    del _revoked[k]
            _revoked[nonce] = now + LOGIN_SECONDS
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
    if course is not None:
        try:
            mine = student in course_students(request, course)
        except Exception:  # noqa: BLE001 - the database away
            mine = False
        return None if mine else _page("<h1>Professor · Instructor</h1><p class='error'>Este aluno não é da sua"
                                       " turma do Moodle / this student is not in your LMS course.</p>", 403)
    return _instructor_or_login(request, state)


def _grade_page(request: Request, progress, worksheet: str, student: str, step: str, question: str,
                msg: str = "", error: str = "", status: int = 200) -> HTMLResponse:
    t = GT.of(_ilang(request))
    q = _text_question(request, worksheet, step, question)
    head = (f"<h1>{t['title']}</h1><p><a href='/instructor'>← {t['back']}</a></p>"
            + (f"<p class='ok saved'>{html.escape(msg)}</p>" if msg else "")
            + (f"<p class='error'>{html.escape(error)}</p>" if error else ""))
    if q is None:
        return _page(head + f"<p class='error'>{t['not_text']}</p>", 404)
    try:
        mine = [a for a in progress.answers_of(student, worksheet) if a["step"] == step and a["question"] == question]
        grade = progress.hand_grades_of(student, worksheet).get((student, worksheet, step, question))
        name = progress.student_name(student) or ""
    except StoreUnavailable as exc:
        return _page(head + f"<p class='error'>{html.escape(str(exc))}</p>", 503)
    lang = _ilang(request)
    prompt = html.escape(q.prompt.get(lang))
    info = (f"<p><strong>{t['student']}:</strong> <bdi>{html.escape(name)}</bdi> <small class='sid'>#{html.escape(public_id(student)[:6])}"
            f"</small> · <strong>{t['question']}:</strong> <code>{html.escape(worksheet)} {html.escape(step)}/"
            f"{html.escape(question)}</code> ({_n(q.points, lang)} pt)</p><blockquote class='prompt'>{prompt}</blockquote>")
    if not mine:
        return _page(head + info + f"<p class='error'>{t['none']}</p>", 404)
    last = mine[-1]
    late = f" · <span class='late'>⏰ {t['late']}</span>" if last.get("late") else ""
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
    pts = "" if grade is None else f"{grade['points']:g}"
    comment = "" if grade is None else html.escape(grade["comment"])
    form = (f"{cur}<form method='post' action='/instructor/grade' class='hand-grade-form'>"
            f"<input type='hidden' name='worksheet' value='{html.escape(worksheet)}'>"
            f"<input type='hidden' name='student' value='{html.escape(public_id(student))}'>"
            f"<input type='hidden' name='step' value='{html.escape(step)}'>"
            f"<input type='hidden' name='question' value='{html.escape(question)}'>"
            f"<label>{t['points'].format(max=_n(q.points, lang))} <input type='number' name='points' min='0' max='{q.points:g}'"
            f" step='any' required value='{pts}' inputmode='decimal'></label>"
            f"<label>{t['comment']}<br><textarea name='comment' rows='5' maxlength='4000'>{comment}</textarea></label>"
            f"<button type='submit'>{t['save']}</button></form>")
    return _page(head + info + body + form, status)


def _instructor_or_login(request: Request, state: str | None = None) -> HTMLResponse | None:
    """None for the lab's instructor (the token); else the page to show: the login form, or for an LMS course's
    instructor the one line that this page is the lab admin's (class lists, regrading: every course's).
    ``state``: :func:`instructor_state` already taken (each comparison of a wrong token counts once in the
    back-off: tests/test_security_semester.py, row 8)."""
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
               saved: int = 0, progress=Depends(get_progress)):
    sid = progress.student_of_public(student) or ""
    refused = _teacher_or_login(request, sid)
    if refused is not None:
        return refused
    return _grade_page(request, progress, worksheet, sid, step, question,
                       msg=GT("saved", _ilang(request)) if saved else "")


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
    try:
        points = float(form.get("points", "").strip().replace(",", "."))
    except ValueError:
        points = float("nan")
    if not (0 <= points <= q.points):  # also NaN
        return _grade_page(request, progress, ws_id, student, step, question,
                           error=t["range"].format(max=_n(q.points, _ilang(request))), status=422)
    try:
        progress.set_hand_grade(student_id=student, worksheet=ws_id, step=step, question=question, points=points,
                                max_points=q.points, comment=comment)
    except KeyError:
        return _grade_page(request, progress, ws_id, student, step, question, status=404)
    except StoreUnavailable as exc:  # not queued: the instructor saves again when the database is back
        return _page(f"<h1>{t['title']}</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    return RedirectResponse(grade_url(ws_id, student, step, question) + "&saved=1", status_code=303)
