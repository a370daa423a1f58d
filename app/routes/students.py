"""A student's identity through the screen (app/identity.py says what and why).

* ``POST /api/student/code``: a personal code typed on the worksheet page ("Já tenho um código"): that
  record's id goes into this browser's cookie (its answers, its ``vary`` values and its lab follow);
* ``GET``/``POST /entrar``: the same on a page of its own (the landing page's link, and the link of the
  codes' CSV, ``/entrar#XXXX-XXXX``: the code rides in the fragment, which no server or log sees);
* ``POST /sair``: log out: the identity's cookies are deleted and the next page starts a new student;
* ``POST /api/student/alive``: the page's "still here" on a shared computer (the idle stamp).
"""

from __future__ import annotations

import math
from urllib.parse import parse_qs

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pydantic import BaseModel, Field

from app.deps import ProgressDep
from app.dependencies import get_app_settings, get_progress
from app.identity import T, code_backoff, expired, forget, safe_next, touch, with_query
from app.progress import UNAVAILABLE_RESPONSE, StoreUnavailable
from app.routes.templating import render
from app.security import (BROWSER_COOKIE, browser_of, client_address, normalize_code, origin_allowed,
                          retry_after_header, set_browser_cookie, student_valid)

router = APIRouter(tags=["students"])


class CodeIn(BaseModel):
    code: str = Field(..., max_length=40, description="the personal code, XXXX-XXXX (case, spaces, dashes ignored)")
    lang: str = Field("pt", pattern="^(pt|en)$")


def enter_code(request: Request, typed: str, lang: str) -> tuple[int, str, str | None, float]:
    """Check a typed code: (HTTP status, one-line message, the student's id when right, seconds to wait).

    A wrong code gets one message whether or not anybody has it (a code names no one else: there is no
    name to guess with); it counts in the address's back-off, and a try inside the wait is refused unchecked
    (429). A malformed one (another length, a letter codes do not use) is said so and not counted: it cannot
    be anybody's code."""
    from app.identity import class_mode

    if class_mode(get_app_settings(request)) == "lti":  # the LMS is the way back; a code would bypass it
        return 403, T("lti_code", lang), None, 0.0
    backoff, addr = code_backoff(request), client_address(request)
    wait = backoff.retry_after(addr)
    if wait > 0:
        return 429, T("throttled", lang, s=math.ceil(wait)), None, wait
    code = normalize_code(typed)
    if code is None:
        return 422, T("malformed", lang), None, 0.0
    sid = get_progress(request).student_by_code(code)  # StoreUnavailable: a 503
    if sid is None:
        wait = backoff.failed(addr)
        if wait > 0:
            return 429, T("wrong", lang) + " " + T("throttled", lang, s=math.ceil(wait)), None, wait
        return 403, T("wrong", lang), None, 0.0
    if not student_valid(sid):
        return 409, T("stale_key", lang), None, 0.0
    return 200, "", sid, 0.0


def _signed_in(resp: Response, request: Request, student: str) -> Response:
    set_browser_cookie(resp, student)
    touch(resp, request, student)
    return resp


@router.post("/api/student/code", summary="Come back as the student whose personal code this is (sets the cookie)",
             responses=UNAVAILABLE_RESPONSE)
def code_login(body: CodeIn, request: Request, progress: ProgressDep):
    if not origin_allowed(request.headers):  # another site cannot put its own record into this browser
        return JSONResponse(status_code=403, content={"detail": T("origin", body.lang)})
    status, msg, sid, wait = enter_code(request, body.code, body.lang)
    if sid is None:
        if status == 422:  # a malformed code: FastAPI's own shape of a 422 (the API's schema promises it)
            return JSONResponse(status_code=422, content={"detail": [{"loc": ["body", "code"], "msg": msg,
                                                                      "type": "value_error"}]})
        return JSONResponse(status_code=status, content={"detail": msg},
                            headers=retry_after_header(wait) if status == 429 else None)
    name = progress.student_name(sid) or ""
    return _signed_in(JSONResponse({"name": name, "code": normalize_code(body.code)}), request, sid)


def _lang(request: Request, lang: str | None = None) -> str:
    if lang in ("pt", "en"):
        return lang
    c = request.cookies.get("maglev_lang")
    return c if c in ("pt", "en") else "pt"


def _enter_page(lang: str, nxt: str, typed: str = "", error: str = "", status: int = 200) -> HTMLResponse:
    body = render("enter.html", t=T.of(lang), lang=lang, html_lang="pt-BR" if lang == "pt" else "en",
                  other="en" if lang == "pt" else "pt", next=nxt, typed=typed, error=error)
    return HTMLResponse(body, status_code=status, headers={"Cache-Control": "no-store"})


@router.get("/entrar", response_class=HTMLResponse, summary="The page to type a personal code on")
def enter_page(request: Request, next: str | None = None, lang: str | None = None):  # noqa: A002 - the form's name
    return _enter_page(_lang(request, lang), safe_next(next))


@router.post("/entrar", response_class=HTMLResponse, summary="Enter with a personal code (form); back to `next`",
             responses=UNAVAILABLE_RESPONSE)
async def enter_form(request: Request):
    raw = (await request.body())[:4096].decode("utf-8", "replace")
    form = {k: v[0] for k, v in parse_qs(raw, keep_blank_values=True).items()}
    lang = _lang(request, form.get("lang"))
    nxt = safe_next(form.get("next"))
    typed = form.get("code", "")[:40]
    if not origin_allowed(request.headers):
        return _enter_page(lang, nxt, typed, T("origin", lang), 403)
    try:
        status, msg, sid, wait = enter_code(request, typed, lang)
    except StoreUnavailable as exc:
        return _enter_page(lang, nxt, typed, str(exc), 503)
    if sid is None:  # what the student typed stays in the box, with one line saying why
        resp = _enter_page(lang, nxt, typed, msg, status)
        if status == 429:
            resp.headers.update(retry_after_header(wait))
        return resp
    return _signed_in(RedirectResponse(nxt, status_code=303), request, sid)


@router.post("/sair", summary="Log out: this browser forgets its student (the next page starts a new one)")
async def logout(request: Request):
    """Form fields: ``next`` (a local page to go to, default ``/``) and ``why`` (``idle`` when the page's
    idle timer sent it). Refused when a browser's ``Origin`` is another site (a page elsewhere cannot log a
    student out)."""
    raw = (await request.body())[:4096].decode("utf-8", "replace")
    form = {k: v[0] for k, v in parse_qs(raw, keep_blank_values=True).items()}
    if not origin_allowed(request.headers):
        return HTMLResponse(render("message.html", message=T("origin", _lang(request))), status_code=403)
    why = "idle" if form.get("why") == "idle" else "1"
    resp = RedirectResponse(with_query(safe_next(form.get("next")), "saiu", why), status_code=303)
    forget(resp)
    # the browser's storage of this site too (the tab's lab sessions, preferences): the next person starts
    # clean; the page's script clears the same where the header is not honoured (plain http on a LAN)
    resp.headers["Clear-Site-Data"] = '"storage"'
    resp.headers["Cache-Control"] = "no-store"
    return resp


@router.post("/api/student/alive", summary="A student page's activity on a shared computer (the idle stamp)",
             status_code=204)
def alive(request: Request, lang: str = "pt"):
    student = browser_of(request.cookies)
    if not student:
        return Response(status_code=204)
    if expired(request, student):  # the page logs out (POST /sair); until then every answer gets this 401 too
        return JSONResponse(status_code=401, content={"detail": T("expired", lang if lang == "en" else "pt")})
    resp = Response(status_code=204)
    touch(resp, request, student)
    return resp


__all__ = ["router", "enter_code", "BROWSER_COOKIE"]
