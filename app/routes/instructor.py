"""The instructor's page and API: class progress per worksheet and the grades as CSV.

All behind the token set at deployment (``MAGLEV_INSTRUCTOR_TOKEN``): sent as ``Authorization:
Bearer <token>``, or once through the login form of ``/instructor``, which sets an HttpOnly cookie
holding an HMAC of the token (not the token). Without a configured token these routes answer 403.
The token is compared with :func:`hmac.compare_digest` and never logged.
"""

from __future__ import annotations

import hashlib
import hmac
import html
import time
from urllib.parse import parse_qs

from fastapi import APIRouter, Depends, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.progress import UNAVAILABLE_RESPONSE, StoreUnavailable
from app.routes.worksheets import get_progress

router = APIRouter(tags=["instructor"])

COOKIE = "maglev_instructor"
DISABLED = ("instructor routes are disabled: this service has no instructor token "
            "(set MAGLEV_INSTRUCTOR_TOKEN at deployment)")


def _token(request: Request) -> str | None:
    tok = request.app.state.settings.instructor_token
    value = tok.get_secret_value() if tok is not None else ""
    return value or None


def _cookie_value(token: str) -> str:
    return hmac.new(token.encode(), b"maglev-instructor-cookie-v1", hashlib.sha256).hexdigest()


def instructor_state(request: Request) -> str:
    """'ok', 'disabled', 'missing' or 'wrong'."""
    token = _token(request)
    if token is None:
        return "disabled"
    auth = request.headers.get("authorization", "")
    if auth:
        scheme, _, given = auth.partition(" ")
        if scheme.lower() != "bearer" or not given:
            return "wrong"
        return "ok" if hmac.compare_digest(given.strip().encode(), token.encode()) else "wrong"
    cookie = request.cookies.get(COOKIE)
    if cookie:
        return "ok" if hmac.compare_digest(cookie.encode(), _cookie_value(token).encode()) else "wrong"
    return "missing"


def require_instructor(request: Request) -> None:
    state = instructor_state(request)
    if state == "disabled":
        raise HTTPException(status_code=403, detail=DISABLED)
    if state == "missing":
        raise HTTPException(status_code=401, detail="instructor token required (Authorization: Bearer ...)",
                            headers={"WWW-Authenticate": "Bearer"})
    if state == "wrong":
        raise HTTPException(status_code=403, detail="wrong instructor token")


@router.get("/api/instructor/progress", summary="Class progress: per worksheet, who answered what",
            dependencies=[Depends(require_instructor)], responses=UNAVAILABLE_RESPONSE)
def progress_json(progress=Depends(get_progress)):
    return progress.progress()  # a 503 while the database is away (app.progress.StoreUnavailable)


@router.get("/api/instructor/grades.csv", summary="The grades as CSV (one row per student and question)",
            dependencies=[Depends(require_instructor)], response_class=Response, responses=UNAVAILABLE_RESPONSE)
def grades_csv(progress=Depends(get_progress)):
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return Response("\ufeff" + progress.grades_csv(), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="maglev-grades-{stamp}.csv"',
                             "Cache-Control": "no-store"})


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
def _page(body: str, status: int = 200) -> HTMLResponse:
    return HTMLResponse(f"""<!doctype html><html lang="pt-BR"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>Professor — Maglev Lab</title>
<link rel="stylesheet" href="/static/worksheet.css"></head><body class="instructor"><main>
<nav class="top"><a href="/">Maglev Lab</a></nav>{body}</main></body></html>""", status_code=status,
                        headers={"Cache-Control": "no-store"})


def _login(msg: str = "", status: int = 200) -> HTMLResponse:
    err = f"<p class='error'>{html.escape(msg)}</p>" if msg else ""
    return _page(f"""<h1>Professor · Instructor</h1>{err}
<form method="post" action="/instructor/login" class="login"><label>Token do professor / instructor token
<input type="password" name="token" autocomplete="current-password" required></label>
<button type="submit">Entrar / Log in</button></form>""", status)


@router.get("/instructor", response_class=HTMLResponse, summary="The instructor's page (class progress)")
def instructor_page(request: Request, progress=Depends(get_progress)):
    state = instructor_state(request)
    if state == "disabled":
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    if state != "ok":
        return _login("token errado / wrong token" if state == "wrong" else "", 403 if state == "wrong" else 200)
    try:
        data = progress.progress()
    except StoreUnavailable as exc:
        return _page(f"<h1>Progresso da turma · Class progress</h1><p class='error'>{html.escape(str(exc))}</p>", 503)
    parts = ["<h1>Progresso da turma · Class progress</h1>",
             "<p><a href='/api/instructor/grades.csv' download>Notas em CSV / grades as CSV</a> · "
             "<a href='/api/instructor/progress'>JSON</a></p>",
             "<form method='post' action='/instructor/logout'><button type='submit' class='link'>sair / log out"
             "</button></form>"]
    if data.get("queued"):
        parts.append(f"<p class='queued'>{data['queued']} resposta(s) na fila, a caminho do banco de dados / "
                     f"{data['queued']} answer(s) queued on their way to the database.</p>")
    if not data["worksheets"]:
        parts.append("<p>Nenhuma resposta ainda / no answers yet.</p>")
    for w in data["worksheets"]:
        wid = html.escape(w["worksheet"])
        rows = []
        for st in w["students"]:
            for q in st["questions"]:
                ok = "✔" if q["correct"] else "✘"
                cls = "ok" if q["correct"] else "no"
                rows.append(f"<tr class='{cls}'><td>{html.escape(st['name'])}</td><td><code>{html.escape(q['step'])}"
                            f"/{html.escape(q['question'])}</code></td><td class='res'>{ok}</td>"
                            f"<td>{q['attempts']}</td><td>{html.escape(str(q['last_answer']))}</td>"
                            f"<td>{q['points']:g} / {q['max_points']:g}</td><td>{q['last_answered']}</td></tr>")
        totals = "".join(f"<li>{html.escape(st['name'])}: {st['correct']}/{st['answered']} "
                         f"({st['points']:g} pts)</li>" for st in w["students"])
        parts.append(f"<section class='sheet' data-worksheet='{wid}'><h2><a href='/worksheet/{wid}'>{wid}</a></h2>"
                     f"<ul class='totals'>{totals}</ul><table class='grades'><thead><tr><th>aluno/student</th>"
                     "<th>questão/question</th><th>certo/correct</th><th>tentativas/attempts</th>"
                     "<th>última resposta/last answer</th><th>pontos/points</th><th>quando/when (UTC)</th></tr>"
                     f"</thead><tbody>{''.join(rows)}</tbody></table></section>")
    return _page("".join(parts))


@router.post("/instructor/login", summary="Log in with the instructor token (sets an HttpOnly cookie)")
async def instructor_login(request: Request):
    token = _token(request)
    if token is None:
        return _page(f"<h1>Professor · Instructor</h1><p class='error'>{DISABLED}</p>", 403)
    raw = (await request.body())[:4096].decode("utf-8", "replace")
    given = (parse_qs(raw).get("token") or [""])[0]
    if not hmac.compare_digest(given.encode(), token.encode()):
        return _login("token errado / wrong token", 403)
    resp = RedirectResponse("/instructor", status_code=303)
    resp.set_cookie(COOKIE, _cookie_value(token), max_age=12 * 3600, httponly=True, samesite="strict", path="/",
                    secure=request.url.scheme == "https")
    return resp


@router.post("/instructor/logout", summary="Forget the instructor cookie")
def instructor_logout():
    resp = RedirectResponse("/instructor", status_code=303)
    resp.delete_cookie(COOKIE, path="/")
    return resp
