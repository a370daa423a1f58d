"""Worksheets in the browser beside the live lab, and the student's answer API.

* ``GET /worksheet/{id}?lang=pt|en``: the worksheet page (MathML rendered here, the lab in an iframe);
* ``GET /worksheet/{id}/lab?step=..``: a new live session of the worksheet's preset with the step's
  settings, by redirect; the redirect carries a cookie naming the worksheet and step, which the
  websocket route resolves from the labs folder when it creates the session (see :func:`step_cookie`);
* ``GET /api/worksheets``, ``GET /api/worksheets/{id}``: the worksheets and one of them as JSON;
* ``POST /api/worksheets/{id}/answers``: check an answer and store it; ``GET``: the student's own answers;
* ``GET /api/worksheets/{id}/hint``: a question's n-th hint, on request;
* ``POST /api/student``: the student's display name.

A student is a random id in the HttpOnly cookie ``maglev_student`` (given on the first visit) with the
name they chose (in the database; the page shows it from there), or, in roster mode, the class list's
name; a personal code brings the id back on another computer and "Sair" drops it (app/identity.py,
app/routes/students.py). Nobody reads another id's answers.
"""

from __future__ import annotations

import json
import threading
import time
import weakref
from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pydantic import AfterValidator, BaseModel, Field, StringConstraints

from app.compute import ComputeQueue
from app.deps import ComputeDep, LiveLab, LiveLabDep, ProgressDep, SettingsDep, get_lti
from app.labs import get_worksheet, labs_folder, library  # noqa: F401 - the names this module's users import
from app.live.manager import SID_RE, new_session_id
from app.names import clean_name
from app.progress import UNAVAILABLE_RESPONSE, ProgressStore
from app.settings import Settings
from app.security import BROWSER_COOKIE, RecentLimit, browser_of, new_student_id, set_browser_cookie, set_site_cookie
from app.routes.step_cookie import (STEP_COOKIE, STEP_COOKIE_MAX_AGE, STEP_COOKIE_RE,  # noqa: F401
                                   step_cookie, step_settings)
from app.routes.templating import render
from app.routes.worksheet_assets import asset_response
from app.routes.worksheet_page import (ICONS, not_open_page_html, reproduction_html as _reproduction_html,  # noqa: F401
                                       resume_step, tries_text, window_notice, worksheet_page, worth_text)
from app.routes.worksheet_texts import MEASURE_T as _MEASURE_T, T, WINDOW_T, due_text, num as _num  # noqa: F401
from app.worksheet_render import render_plain
from maglev.jsonable import jsonable

router = APIRouter(tags=["worksheets"])

STUDENT_COOKIE = BROWSER_COOKIE  # "maglev_student": the browser's signed id, also its live sessions' owner

def lang_of(request: Request, lang: str | None) -> str:
    if lang in ("pt", "en"):
        return lang
    c = request.cookies.get("maglev_lang")
    return c if c in ("pt", "en") else "pt"


def student_of(request: Request) -> str | None:
    """The student's id: only one this service issued and signed (app/security.py); None
    also for an identity a shared computer has forgotten after its idle time (app/identity.py)."""
    from app.identity import expired

    sid = browser_of(request.cookies)
    if not sid or expired(request, sid):
        return None
    return sid


def _merged(progress, student: str | None) -> str | None:
    """The record a merged-away student went into (the instructor merged two records of one person), or None."""
    from app.progress import StoreUnavailable
    from app.security import student_valid

    if not student:
        return None
    try:
        into = progress.merged_into(student)
    except StoreUnavailable:
        return None
    return into if into and student_valid(into) else None


def _set_student_cookie(resp: Response, student: str) -> None:
    set_browser_cookie(resp, student)


def field_error(field: str, msg: str, status: int = 422, where: str = "body") -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": [{"loc": [where, field], "msg": msg,
                                                                 "type": "value_error"}]})


def not_found(ws_id: str) -> JSONResponse:
    return JSONResponse(status_code=404, content={"detail": f"no worksheet '{ws_id}'"})


# ---------------------------------------------------------------------------------------------
# the visibility window: draft, opens, due, closes. The rule is maglev.labs.schema.Header's (is_listed, is_open,
# is_closed, state); these say it to the student.
# ---------------------------------------------------------------------------------------------
def is_teacher(request: Request) -> bool:
    """The lab's instructor or an LMS course's (app/routes/instructor.py's token, cookie or course login)."""
    from app.routes.instructor import teacher

    try:
        return teacher(request)[0] == "ok"
    except Exception:  # noqa: BLE001 - the database away: as a student
        return False


def not_open_page(ws, lang: str) -> HTMLResponse:
    """A draft's page, or a page before ``opens``, as a student sees it: the title and when (403)."""
    return HTMLResponse(not_open_page_html(ws, lang), status_code=403, headers={"Cache-Control": "no-store"})


def window_refusal(ws, request: Request, lang: str, now: float | None = None, due=None,
                   closed: bool = True) -> JSONResponse | None:
    """403 with the reason in the student's language, or None: a draft or before ``opens`` (the instructor's own
    tries pass: a preview), after the hard close (``closed``; everyone's; ``due``: the student's own deadline,
    which moves it: maglev.labs.schema.Header.closes_for)."""
    h, w = ws.header, WINDOW_T.of(lang)
    now = time.time() if now is None else now
    if not h.is_listed(now) and not is_teacher(request):
        msg = w["no_draft"] if h.draft else w["no_opens"].format(when=due_text(h.opens, lang))
        return JSONResponse(status_code=403, content={"detail": msg, "state": h.state(now)})
    if closed and h.is_closed(now, due):
        return JSONResponse(status_code=403, content={"detail": w["no_closed"].format(
            when=due_text(h.closes_for(due), lang)), "state": "closed"})
    return None


# ---------------------------------------------------------------------------------------------
# pages
# ---------------------------------------------------------------------------------------------
@router.get("/worksheet/{ws_id}", response_class=HTMLResponse, summary="A worksheet beside the live lab")
def worksheet_view(ws_id: str, request: Request, settings: SettingsDep, progress: ProgressDep, lang: str | None = None):
    if "." in ws_id:  # not a worksheet id (maglev.labs.schema.ID_RE): a file beside the worksheets
        return asset_response(settings, ws_id)
    lg = lang_of(request, lang)
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return HTMLResponse(render("worksheet_missing.html", ws_id=ws_id), status_code=404)
    teacher = is_teacher(request)  # the visibility window: a draft, or before opens
    if not teacher and not ws.header.is_listed(time.time()):
        return not_open_page(ws, lg)
    who = _who(request, settings, progress)
    student = who["student"]
    # the student's own values only for a student who is someone: in roster mode, after the code
    values = ws.values_for(student) if who["mode"] == "open" or who.get("listed") else {}
    # no-store: after "Sair", the browser's Back button must not bring the previous student's page back
    mine = _mine(request, progress, ws, student) if not who["new"] or who["merged"] else None
    resp = HTMLResponse(worksheet_page(ws, lg, mine, values, who, window_notice(ws, lg, teacher)),
                        headers={"Cache-Control": "no-store"})
    if lang in ("pt", "en"):
        resp.set_cookie("maglev_lang", lang, max_age=365 * 86400, samesite="lax")
    if who["new"]:
        _set_student_cookie(resp, student)
    from app.identity import touch

    touch(resp, request, student)
    return resp


def _who(request: Request, settings: Settings, progress: ProgressStore) -> dict:
    """Who this page is for: the browser's student (a new id when it has none, when a shared computer forgot
    it, or the kept record when the instructor merged it into another), with their name, personal code, class
    list row and whether they have answers (the name is then fixed); the class mode and the idle time."""
    from app.identity import class_mode, expired, idle_seconds
    from app.progress import StoreUnavailable

    note = request.query_params.get("saiu")
    note = note if note in ("1", "idle") else ""
    raw = browser_of(request.cookies)
    student, new = raw, False
    if raw and expired(request, raw):
        student, note = "", "idle"
    into = _merged(progress, student)
    if into:
        student, new = into, True
    if not student:
        student, new = new_student_id(), True
    idle = idle_seconds(request)
    who = {"student": student, "new": new, "mode": class_mode(settings), "note": note,
           "idle": idle, "idle_minutes": round(idle / 60.0, 2) if idle else
           float(getattr(settings, "shared_idle_minutes", 0) or 0),
           "name": None, "code": None, "listed": False, "locked": False, "merged": bool(into)}
    if new and not into:
        return who
    try:
        who["name"] = progress.student_name(student)
        from app.identity import member_of

        row = progress.roster_of(student) if who["mode"] != "lti" else member_of(request.app, student)
        if row is not None:
            who.update(listed=True, name=row["name"])
        if who["name"] and (who["mode"] == "open" or row is not None):
            # the LMS is how an lti class's student comes back: no personal code there
            who["code"] = progress.personal_code(student) if who["mode"] != "lti" else None
            who["locked"] = progress.has_answers(student)
        if who["name"] and who["mode"] != "lti" and _from_lms(request, student):
            # the LMS named this student and brings them back: no code to note, no name to change (the walk saw
            # "trocar" and "anote-o para continuar em outro computador" beside a name Moodle gave)
            who.update(code=None, locked=True, lms=True)
    except StoreUnavailable:  # the page opens without them; its script asks for the name again
        pass
    return who


def _from_lms(request: Request, student: str) -> bool:
    """Did an LMS's launch make this student (app/lti: its ``lti_users`` row)?"""
    svc = get_lti(request)
    if not svc.platforms:
        return False
    try:
        return svc.store.user_of_student(student) is not None
    except Exception:  # noqa: BLE001 - the database away: the page as for any student
        return False


def _mine(request: Request, progress: ProgressStore, ws, student: str | None = None) -> dict | None:
    """The student's own last answers and hand grades, for the page (None: no student yet, or a database away:
    the page still opens, and its script asks again)."""
    student = student or student_of(request)
    if student is None:
        return None
    from app.progress import StoreUnavailable

    try:
        rows = progress.answers_of(student, ws.id, {ws.id: ws.header.due})  # late by today's due
        grades = progress.hand_grades_of(student, ws.id)
    except StoreUnavailable:
        return None
    mine: dict = {}
    for a in rows:
        k = (a["step"], a["question"])
        # the wrong tries as the attempts limit counts them (a reset's are history): what a right answer earns now
        wrong = (mine.get(k, {}).get("wrong", 0)
                 + int(bool(a.get("valid")) and not a.get("correct") and a.get("reset_at") is None))
        right = mine.get(k, {}).get("correct", False) or bool(a.get("correct"))
        mine[k] = {"id": a["id"], "answer": a["answer"], "late": bool(a.get("late")), "attempt": a.get("attempt"),
                   "wrong": wrong, "correct": right}
    for (_s, _w, step, q), g in grades.items():
        if (step, q) in mine:
            mine[(step, q)]["grade"] = g
    return mine


@router.get("/worksheet/{ws_id}/lab", summary="Open a live session with a worksheet step's settings (redirect)")
def worksheet_lab(ws_id: str, request: Request, settings: SettingsDep, step: str | None = None, lang: str | None = None):
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    if not ws.header.is_listed(time.time()) and not is_teacher(request):  # a draft's or unopened sheet's lab
        return not_open_page(ws, lang_of(request, lang))
    try:
        ws.config(step) if step else ws.config()  # the step exists; its settings pass maglev.load_config
    except KeyError:
        return field_error("step", f"worksheet {ws_id} has no step '{step}'", where="query")
    browser = student_of(request) or new_student_id()
    sid = new_session_id(browser)  # signed for this browser (app/security.py)
    lg = lang_of(request, lang)
    resp = RedirectResponse(f"/lab/{ws.preset}/{sid}?lang={lg}#new", status_code=303)  # #new: see pages.TAB_SCRIPT
    if browser != request.cookies.get(STUDENT_COOKIE):
        _set_student_cookie(resp, browser)
    set_site_cookie(resp, request, "maglev_lang", lg, max_age=365 * 86400)
    # The step travels with the browser, not in this replica's memory: the session's websocket may
    # reach another replica (or this one after a restart), which resolves the cookie from its labs folder.
    # (Inside the LMS's iframe both must be third-party cookies, or the lab runs the preset, not the step.)
    set_site_cookie(resp, request, STEP_COOKIE, step_cookie(ws.id, step), path=f"/lab/{ws.preset}/{sid}",
                    max_age=int(min(settings.session_ttl, STEP_COOKIE_MAX_AGE)), httponly=True)
    return resp


# ---------------------------------------------------------------------------------------------
# API
# ---------------------------------------------------------------------------------------------
# A name is shown on the instructor's page and in the grades' CSV: no control or bidi character, and one
# spelling of it stored (NFKC, no invisible characters, single spaces), so look-alikes compare equal (app/names.py)
Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=80),
                 AfterValidator(clean_name)]


class AnswerIn(BaseModel):
    step: Annotated[str, StringConstraints(min_length=1, max_length=120)]
    question: Annotated[str, StringConstraints(min_length=1, max_length=120)]
    # a number or a choice (a few characters), or a control law (a controller question, up to 10 kB)
    answer: Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=10_000)] | float
    name: Name | None = Field(None, description="the student's display name (needed once)")
    session: str | None = Field(None, description="the live lab session the student measured in",
                                pattern=SID_RE.pattern)
    lang: str = Field("pt", pattern="^(pt|en)$")


class StudentIn(BaseModel):
    name: Name


@router.get("/api/worksheets", summary="The worksheets of the labs folder")
def list_worksheets(request: Request, settings: SettingsDep, lang: str = Query("pt", pattern="^(pt|en)$")):
    """In the course's order (``order``, then the file name), numbered; a student gets the published, opened
    ones, the instructor every one with its ``state`` (maglev.labs.schema.Header.state)."""
    from maglev.labs.schema import course_order

    lib = library(settings)
    now, teacher = time.time(), is_teacher(request)
    sheets = {ws.path.name: ws for ws in (lib.list() if lib is not None else [])}
    out = []
    for n, name, h in course_order([(k, w.header) for k, w in sheets.items()]):
        if not teacher and not h.is_listed(now):
            continue
        j = sheets[name].to_json(lang)
        out.append({"id": j["id"], "title": j["title"], "source": j["source"], "section": j["section"],
                    "preset": j["preset"], "url": f"/worksheet/{j['id']}?lang={lang}", "number": n,
                    "state": h.state(now), **{k: getattr(h, k).isoformat() if getattr(h, k) else None
                                              for k in ("opens", "due", "closes")}})
    return {"worksheets": out, "errors": dict(lib.errors) if lib is not None else {}}


@router.get("/api/worksheets/{ws_id}", summary="One worksheet as JSON (no expected answers)")
def worksheet_json(ws_id: str, request: Request, settings: SettingsDep, lang: str = Query("pt", pattern="^(pt|en)$")):
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    return window_refusal(ws, request, lang, closed=False) or ws.to_json(lang)  # a draft's questions: the teacher's


@router.post("/api/student", summary="Set the student's display name (gives a student id cookie if none)",
             responses=UNAVAILABLE_RESPONSE)
def set_student(body: StudentIn, request: Request, settings: SettingsDep, progress: ProgressDep):
    """Open mode only (roster: the class list names the students: 403). A record's name is fixed once it has
    answers (409, the page says "Sair" if it is somebody else's): a second person on a shared computer cannot
    rename the first one's record into their own. The answer carries the student's personal code."""
    from app.identity import T as IT, class_mode, touch
    from app.progress import StoreUnavailable

    lang = "en" if request.cookies.get("maglev_lang") == "en" else "pt"
    mode = class_mode(settings)
    if mode != "open":
        return JSONResponse(status_code=403, content={"detail": IT("lti_name" if mode == "lti" else "roster_name", lang)})
    student = _merged(progress, student_of(request)) or student_of(request)
    new = student is None
    if new:
        student = new_student_id()
    else:
        try:
            known = progress.student_name(student)
        except StoreUnavailable:
            known = None
        if known and known != body.name and progress.has_answers(student):  # a 503 while the database is away
            return JSONResponse(status_code=409, content={"detail": IT("locked", lang, name=known), "name": known})
    stored = progress.set_student(student, body.name)  # "queued" while the database is away
    try:
        code = progress.personal_code(student)
    except StoreUnavailable:
        code = None  # shown at the next page, once the database is back
    resp = JSONResponse({"name": body.name, "stored": stored, "code": code})
    _set_student_cookie(resp, student)
    touch(resp, request, student)
    return resp


# One answer at a time per student and question: the attempts are counted and the answer stored under it, so
# that 12 parallel wrong answers to a question with attempts = 1 store one, not 5. The
# locks live in this process (the service's one public process; replicas behind nginx keep a student on
# one replica only if the proxy is sticky: docs/deploy.md).
_answer_locks: "weakref.WeakValueDictionary[tuple, threading.Lock]" = weakref.WeakValueDictionary()
_answer_locks_guard = threading.Lock()


def _answer_lock(key: tuple) -> threading.Lock:
    with _answer_locks_guard:
        lock = _answer_locks.get(key)
        if lock is None:
            lock = _answer_locks[key] = threading.Lock()
        return lock


@router.post("/api/worksheets/{ws_id}/answers", summary="Check an answer and store it (feedback, no solution)",
             responses=UNAVAILABLE_RESPONSE)
def post_answer(ws_id: str, body: AnswerIn, request: Request, settings: SettingsDep, progress: ProgressDep,
                labs: LiveLabDep, compute: ComputeDep):
    student = student_of(request)
    if student is None:  # a new student: a new id, nothing to race with
        return _post_answer(ws_id, body, request, settings, progress, labs, compute)
    lock = _answer_lock((student, ws_id, body.step, body.question))
    with lock:
        return _post_answer(ws_id, body, request, settings, progress, labs, compute)


def _post_answer(ws_id: str, body: AnswerIn, request: Request, settings: Settings, progress: ProgressStore,
                 labs: LiveLab | None, compute: ComputeQueue):
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    cq = ws.questions.get((body.step, body.question))
    if cq is None:
        if body.step not in {s.id for s in ws.header.steps}:
            return field_error("step", f"worksheet {ws_id} has no step '{body.step}'")
        return field_error("question", f"step '{body.step}' has no question '{body.question}'")
    if cq.q.kind == "text":
        if len(str(body.answer)) > cq.q.max_length:
            return field_error("answer", f"a resposta tem no máximo {cq.q.max_length} caracteres / an answer to this"
                                         f" question is at most {cq.q.max_length} characters")
    elif cq.q.kind != "controller" and isinstance(body.answer, str) and len(body.answer) > 200:
        return field_error("answer", "an answer to this question is a number or a choice: at most 200 characters")
    from app.identity import T as IT, class_mode, gated, member_of
    from app.progress import StoreUnavailable

    student = student_of(request)
    if student is None and browser_of(request.cookies):  # a shared computer forgot it: nothing stored
        return JSONResponse(status_code=401, content={"detail": IT("expired", body.lang)})
    moved = _merged(progress, student)
    student = moved or student
    new_student = student is None
    # a draft, before opens, after closes (moved by the student's own extension): 403 before anything is checked
    # or stored
    own_due = (progress.deadline_for(ws.id, student, ws.header.due)
               if ws.header.closes is not None and student is not None else None)
    refused = window_refusal(ws, request, body.lang, due=own_due)
    if refused is not None:
        return refused
    if gated(settings):  # only the class list's students (after their code) or the LMS's; their name
        row = member_of(request.app, student)
        if row is None:
            why = "lti_lead" if class_mode(settings) == "lti" else "need_code"
            return JSONResponse(status_code=403, content={"detail": IT(why, body.lang)})
        name = row["name"]
    else:
        if new_student:
            student = new_student_id()
        name = body.name
        if name and not new_student:
            # a record's name is fixed once it has answers: a page sending another name does not rename it
            try:
                known = progress.student_name(student)
                if known and known != name and progress.has_answers(student):
                    name = known
            except StoreUnavailable:
                pass
        if name:
            progress.set_student(student, name)
        else:  # while the database is away: a name this service has seen, else a 503 (the page sends the name)
            name = None if new_student else progress.student_name(student)
            if not name:
                return field_error("name", "give your name once (the instructor sees it with your answers)")
    limit = ws.attempts_allowed(cq.q)
    used = 0  # the tries counted so far: against the limit, and for a right answer's points
    if limit is not None or ws.points_scale(cq.q) is not None:
        from app.progress import StoreUnavailable

        try:
            used = progress.tries_counted(student, ws.id, body.step, body.question, every=cq.q.kind == "text")
        except StoreUnavailable:  # the database away: the answer is queued, not refused on a count unknown
            used = 0
    if limit is not None:  # the author's attempts: refused with 409 once used up (a state, not a rate)
        if used >= limit:
            return JSONResponse(status_code=409, content={"detail": T("no_more_1" if limit == 1 else "no_more",
                                                                        body.lang).format(n=limit),
                                                          "attempts_allowed": limit, "attempts_used": used})
    attempt = progress.attempts(student, ws.id, body.step, body.question) + 1
    from maglev.labs import AnswerError

    values = ws.values_for(student)  # the student's own plant and scenario (the worksheet's vary), {} if none
    chosen: dict = {}
    if cq.q.own:  # the student chose these settings in the lab: the answer is computed for them
        got = _own_settings(request, labs, ws, body)
        if isinstance(got, JSONResponse):
            return got
        chosen = got
    measured = None
    if cq.q.kind == "measure" and body.session:
        # a measurement is checked on the student's own session, as the lab showed it
        got = _measure_in_session(request, labs, ws, body, values, chosen)
        if isinstance(got, JSONResponse):
            return got
        measured = got
    try:
        if cq.q.kind == "controller":  # a law is run: in the compute queue, a 429 when it is full
            from app.compute import Busy
            from app.labs import grade_job

            try:
                fb = compute.run_blocking(grade_job, str(labs_folder(settings)), ws.id, body.step,
                                                            body.question, str(body.answer), body.lang, attempt,
                                                            student, used + 1, owner=student)
            except Busy as exc:
                from app.security import retry_after_header

                return JSONResponse(status_code=429, headers=retry_after_header(exc.retry_after), content={
                    "detail": f"o servidor está ocupado; envie de novo em {exc.retry_after:.0f} s /"
                              f" the server is busy; submit again in {exc.retry_after:.0f} s"})
        else:
            if measured is None and not ws.expected_at_hand(body.step, body.question, chosen, values):
                # the student's own answer, computed once per values: in the compute queue (a 429 when full), as
                # a student moving a setting could otherwise make this process simulate on every answer; and at
                # most OWN_NEW_PER_MINUTE new settings a minute per student and question, so that one student
                # sliding a setting does not hold the queue the class shares
                from app.compute import Busy
                from app.labs import expected_job
                from app.security import retry_after_header

                wait = get_own_limit(request).wait((student, ws.id, body.step, body.question)) if chosen else 0.0
                if wait > 0:
                    return JSONResponse(status_code=429, headers=retry_after_header(wait), content={
                        "detail": f"você mudou o ajuste muitas vezes; responda de novo em {wait:.0f} s /"
                                  f" you changed the setting many times; answer again in {wait:.0f} s"})
                try:
                    own = compute.run_blocking(expected_job, str(labs_folder(settings)), ws.id,
                                                                 body.step, body.question, chosen, values, owner=student)
                except Busy as exc:
                    return JSONResponse(status_code=429, headers=retry_after_header(exc.retry_after), content={
                        "detail": f"o servidor está ocupado; envie de novo em {exc.retry_after:.0f} s /"
                                  f" the server is busy; submit again in {exc.retry_after:.0f} s"})
                ws.keep_expected(body.step, body.question, chosen, values, own)
            fb = ws.check(body.step, body.question, body.answer, lang=body.lang, attempt=attempt, expected=measured,
                          extra=chosen, values=values, tries=used + 1)
        expected = measured if measured is not None else ws.expected(body.step, body.question, chosen, values)
    except AnswerError as exc:
        return JSONResponse(status_code=409, content={"detail": f"this question cannot be checked now: {exc}"})
    if not fb.valid:  # an answer that cannot be read (not a number, a law refused by the language) is no try
        return JSONResponse({"id": None, "attempt": None, "stored": "not_read", "feedback": jsonable(fb.to_student())})
    out = fb.to_json(reveal=False)
    # the record says what the answer was graded on: the student's own values and chosen settings
    graded_on = {k: v for k, v in (("values", values), ("chosen", chosen)) if v} or None
    from app.progress import grading_version

    # after the deadline that applies to this student (their extension, if later)
    late = ws.header.is_late(time.time(), progress.deadline_for(ws.id, student, ws.header.due))  # marked, not refused
    # saved in the database, or queued (fsynced in the spool) while it is away: the feedback either way
    stored = progress.record(student_id=student, student_name=name, session=body.session, worksheet=ws.id,
                             digest=grading_version(ws), step=body.step, question=body.question, kind=cq.q.kind,
                             answer=str(body.answer), feedback=out, expected=expected, max_points=cq.q.points,
                             attempt=attempt, lang=body.lang, late=late, graded_on=graded_on)
    if fb.correct and body.session and cq.q.lab == "conceal":
        _reveal_if_done(request, labs, ws, body, student, progress)
    shown = jsonable(fb.to_student())
    for k in ("hint", "explain"):  # math rendered as in the prompts (MathML), not raw LaTeX
        if shown.get(k):
            shown[f"{k}_html"] = render_plain(shown[k])
    if cq.q.kind == "text":
        shown["pending"] = True  # awaiting the instructor's grade
    elif fb.correct:  # the points given: fewer than the question's once its points fall with the tries
        shown["points_text"] = T("points_got", body.lang).format(p=_num(round(fb.points, 2), body.lang),
                                                                 of=_num(cq.q.points, body.lang))
    worth = worth_text({"points": cq.q.points, "points_per_attempt": ws.points_scale(cq.q), "attempts": limit},
                       used + (not fb.correct), body.lang)  # at the next try: the page's "vale ..." line
    resp = JSONResponse({"id": stored.id, "attempt": attempt, "feedback": shown, "stored": stored.status,
                         "late": late, "worth": worth})
    if new_student or moved:
        _set_student_cookie(resp, student)
    from app.identity import touch

    touch(resp, request, student)
    return resp


def _reveal_if_done(request: Request, labs: LiveLab | None, ws, body, student: str, progress) -> None:
    """Once every concealed question of the step is answered right, its lab shows the design's values."""
    hidden = [q.id for q in ws.step(body.step).questions if q.lab == "conceal"]
    done = {a["question"] for a in progress.answers_of(student, ws.id) if a["step"] == body.step and a.get("correct")}
    from app.security import browser_of, session_bound

    if not session_bound(body.session, browser_of(request.cookies)):
        return  # another browser's session: not this student's lab
    if labs is not None and hasattr(labs, "session_reveal") and set(hidden) <= done | {body.question}:
        try:
            labs.session_reveal(body.session)
        except Exception:  # a busy or ended worker: the next step shows them anyway
            pass


def _not_checked(message: str) -> JSONResponse:
    """Feedback for a measurement that cannot be checked yet (the session is not at the step's settings,
    or its record does not hold the window): not an attempt, nothing stored, and it says what to do."""
    return JSONResponse({"id": None, "attempt": None, "stored": "not_checked",
                         "feedback": {"correct": False, "valid": False, "message": message, "points": 0.0}})



OWN_NEW_PER_MINUTE = 6  #: new settings of a question's own a student may have computed in a minute


def get_own_limit(request: Request) -> RecentLimit:
    """The app's count of each (student, worksheet, step, question)'s new own settings computed in the last minute
    (app/main.py makes it; one per app, not one per process)."""
    return request.app.state.own_limit


def _own_settings(request: Request, labs: LiveLab | None, ws, body) -> dict | JSONResponse:
    """The settings a question's ``own`` lets the student choose, read from the student's own session, each
    within the author's range; else feedback saying what to do (nothing stored)."""
    from maglev.controls import any_control, format_number, label_of
    from maglev.config import config_value

    from app.security import browser_of, session_bound

    L = _MEASURE_T.of(body.lang)
    q = ws.step(body.step)
    q = next(x for x in q.questions if x.id == body.question)
    if not body.session or labs is None or not session_bound(body.session, browser_of(request.cookies)):
        return _not_checked(L["own_lab"])
    try:
        state = labs.session_state(body.session)
    except Exception as exc:  # a busy or ended worker
        return _not_checked(L["other"].format(e=exc))
    if state is None:
        return _not_checked(L["no_session"])
    student = student_of(request)
    base = ws.config(body.step, values=ws.values_for(student))
    out, wrong = {}, []
    for key, (lo, hi) in q.own.items():
        v = state["overrides"].get(key, config_value(base, key))
        c = any_control(key)
        shown = (lambda x: c.shown(x, body.lang)) if c is not None else (lambda x: format_number(x, body.lang))
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not lo - 1e-12 * abs(lo) <= v <= hi + 1e-12 * abs(hi):
            wrong.append(L["own_range"].format(label=label_of(key, body.lang), lo=shown(lo), hi=shown(hi), cur=shown(v)))
        out[key] = v
    if wrong:
        return _not_checked(" ".join(wrong))
    return out


def _measure_in_session(request: Request, labs: LiveLab | None, ws, body, values: dict | None = None,
                        chosen: dict | None = None) -> float | JSONResponse | None:
    """The question's measurement on the student's session, or feedback saying why it cannot be made."""
    from maglev.controls import any_control, format_number, label_of

    from app.security import browser_of, session_bound

    spec = ws.measurement(body.step, body.question, values, chosen)
    if spec is None or labs is None or not hasattr(labs, "session_measure"):
        return None
    L = _MEASURE_T.of(body.lang)
    if not session_bound(body.session, browser_of(request.cookies)):  # only the student's own session
        return _not_checked(L["no_session"])
    try:
        got = labs.session_measure(body.session, spec["what"], spec["window"], spec["f_min"], spec["wanted"])
    except Exception as exc:  # a busy or ended worker: say so, do not mark the answer
        return _not_checked(L["other"].format(e=exc))
    if got is None:
        return _not_checked(L["no_session"])
    if got["differs"]:
        parts = []
        for key, cur, want in got["differs"]:
            c = any_control(key)
            shown = (lambda v: c.shown(v, body.lang)) if c is not None else (lambda v: json.dumps(v))
            parts.append(L["differs"].format(label=label_of(key, body.lang), cur=shown(cur), want=shown(want)))
        return _not_checked(" ".join(parts))
    if got["error"]:
        kind = got["error"].split(":")[0]
        t0, t1 = (format_number(v, body.lang, 4) for v in spec["window"])
        return _not_checked(L[kind].format(t0=t0, t1=t1) if kind in ("gone", "not_yet") else
                            L["other"].format(e=got["error"]))
    since = float(got.get("since") or 0.0)
    if spec["window"] and spec["window"][0] < since - 1e-9:
        # the window ran (in part) before the student's last change: with other settings (else
        # a delay turned on after t = 0-0,1 s had run without it is checked, "muito alto", and counted)
        t0, t1 = (format_number(v, body.lang, 4) for v in spec["window"])
        return _not_checked(L["changed"].format(t0=t0, t1=t1, t=format_number(since, body.lang, 4)))
    return got["value"] * spec["scale"]  # in the question's unit, as the panel shows it


@router.get("/api/worksheets/{ws_id}/answers", summary="The student's own answers to a worksheet",
            responses=UNAVAILABLE_RESPONSE)
def get_answers(ws_id: str, request: Request, settings: SettingsDep, progress: ProgressDep):
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    student = student_of(request)
    if student is None:
        return {"student": None, "answers": []}
    from app.identity import gated, member_of

    if gated(settings) and member_of(request.app, student) is None:
        return {"student": None, "answers": []}  # not yet somebody of the class (code, LMS): nobody's answers
    # a 503 while the database is away; queued answers come last with "stored": "queued"
    grades = progress.hand_grades_of(student, ws.id)
    hand = {g["answer_id"]: g for g in grades.values()}
    rows = []
    for a in progress.answers_of(student, ws.id):
        g = hand.get(a["id"]) if a["id"] is not None else None
        if g is not None:  # a free-text answer graded by hand: its points and the instructor's comment
            a = a | {"hand_grade": {"points": g["points"], "max_points": g["max_points"], "comment": g["comment"]}}
        rows.append(jsonable(a))
    return {"student": {"name": progress.student_name(student)}, "answers": rows}


@router.get("/api/worksheets/{ws_id}/reproduction", summary="A step's reproduction of the source, once its questions are answered",
            responses=UNAVAILABLE_RESPONSE)
def get_reproduction(ws_id: str, step: str, request: Request, settings: SettingsDep, progress: ProgressDep,
                     lang: str = Query("pt", pattern="^(pt|en)$")):
    """The figure or table a step reproduces, as HTML: only for a student who has answered every
    question of the step correctly (the table holds the answers; before that it would give them away)."""
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    try:
        st = ws.step(step)
    except KeyError:
        return field_error("step", f"worksheet {ws_id} has no step '{step}'", where="query")
    if st.reproduce is None:
        return field_error("step", f"step '{step}' reproduces nothing", where="query")
    student = student_of(request)
    done = set()
    if student is not None:
        done = {a["question"] for a in progress.answers_of(student, ws.id)
                if a["step"] == step and a.get("correct")}
    missing = [q.id for q in st.questions if q.id not in done]
    if missing:
        return JSONResponse(status_code=403, content={"detail": T("repro_later", lang), "missing": missing})
    return {"step": step, "html": _reproduction_html(ws, step, lang)}


@router.get("/api/worksheets/{ws_id}/hint", summary="A question's n-th hint (1, 2, ...), on request")
def get_hint(ws_id: str, step: str, question: str, request: Request, settings: SettingsDep,
             n: int = Query(1, ge=1, le=20), lang: str = Query("pt", pattern="^(pt|en)$")):
    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return not_found(ws_id)
    refused = window_refusal(ws, request, lang, closed=False)  # a draft's hints: the teacher's
    if refused is not None:
        return refused
    cq = ws.questions.get((step, question))
    if cq is None:
        return field_error("question", f"no question '{step}/{question}'", where="query")
    hints = cq.q.hints.get(lang) if cq.q.hints else []
    hints = hints or []
    return {"n": n, "n_hints": len(hints), "hint": hints[n - 1] if n <= len(hints) else None,
            "html": render_plain(hints[n - 1]) if n <= len(hints) else None}


# ---------------------------------------------------------------------------------------------
# files beside the worksheets: registered last, after every /worksheet/<id>/... route
# ---------------------------------------------------------------------------------------------
@router.get("/worksheet/{rel:path}", summary="A file beside the worksheets (an image a worksheet shows)",
            include_in_schema=False)
def worksheet_asset(rel: str, settings: SettingsDep):
    return asset_response(settings, rel)
