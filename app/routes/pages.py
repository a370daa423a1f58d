"""Pages: the landing page (presets and worksheets) and the lab page (viser's bundled client).

``/lab/<preset>`` gives a new session id and redirects to ``/lab/<preset>/<id>``: that URL is the
student's session (a reload comes back to it). viser's client derives its websocket address from
the page address, so the relay listens on the same path (:mod:`app.routes.live`).
"""

from __future__ import annotations

import gzip
import html
import time
from functools import lru_cache
from pathlib import Path

from fastapi import APIRouter, Depends, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.dependencies import get_app_settings, get_engine
from app.labs import labs_folder
from app.live import viser_compat
from app.live.i18n import lang_from_header
from app.live.manager import PRESET_RE, SID_RE, new_session_id
from app.routes.api import preset_info
from app.security import CSP_LAB, BROWSER_COOKIE, browser_of, new_student_id, session_bound, set_browser_cookie
from maglev.texts import Texts

router = APIRouter(tags=["pages"])

WORKSHEET_SUFFIXES = {".md"}  # the landing page lists worksheets only; their images are assets (maglev.labs.assets)


# One session per browser tab: app/static/lab-tab.js (why, there). A classic script without defer or async, first in
# the head: it runs before viser's client (a module script) connects.
TAB_SCRIPT = b'<script src="/static/lab-tab.js"></script>'


@lru_cache(maxsize=1)
def _page() -> bytes:
    """viser's bundled client page with :data:`TAB_SCRIPT` first in its head (before viser connects),
    then viser_compat's patch of viser's own texts (pt-BR) and notices."""
    page = viser_compat.client_page()
    i = page.find(b"<head>")
    return page if i < 0 else page[:i + 6] + TAB_SCRIPT + viser_compat.CLIENT_PATCH + page[i + 6:]


@lru_cache(maxsize=1)
def _page_gz() -> bytes:
    return gzip.compress(_page(), 6)


def worksheets(settings) -> list[str]:
    folder = labs_folder(settings)
    if folder is None:
        return []
    return sorted(p.name for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".md")


_TEXT = Texts({
    "title": ("Maglev Lab — laboratório virtual de levitação magnética",
              "Maglev Lab — a virtual lab of magnetic levitation"),
    "labs": ("Laboratórios livres (sem roteiro)",
             "Labs on their own (no worksheet)"),
    "open": ("abrir",
             "open"),
    "sheets": ("Roteiros",
               "Worksheets"),
    "none": ("nenhum roteiro na pasta de laboratórios",
             "no worksheet in the labs folder"),
    "due": ("Prazo:",
            "Due:"),
    "late_until": ("aceita respostas com atraso até {when}",
                   "late answers accepted until {when}"),
    "late": ("prazo vencido: respostas marcadas como atrasadas",
             "past the deadline: answers are marked late"),
    "closed": ("Encerrado em {when}",
               "Closed on {when}"),
    "closes": ("encerra em {when}",
               "closes on {when}"),
    "draft": ("rascunho",
              "draft"),
    "draft_note": ("só o professor vê",
                   "only the instructor sees it"),
    "opens": ("abre em {when}",
              "opens on {when}"),
    "opens_note": ("os alunos ainda não o veem",
                   "students do not see it yet"),
    "api": ("API REST",
            "REST API"),
    "docs": ("documentação da API (offline)",
             "API documentation (offline)"),
    "lead": ("Escolha um experimento: cada aba do navegador é a sua própria simulação em tempo real. "
             "Recarregar a página mantém seus ajustes.",
             "Pick an experiment: every browser tab is its own real-time simulation. Reloading the page keeps "
             "your settings."),
    "other": ("English",
              "Português"),
})


@lru_cache(maxsize=64)
def _sheet_header(path: str, mtime_ns: int):
    """A worksheet file's header (title, source, summary), without computing its answers; None if unreadable."""
    from maglev.labs.core import load_worksheet

    try:
        return load_worksheet(path, compute=False).header
    except Exception:  # a worksheet being written: listed by its file name
        return None


def course(settings) -> list[tuple[int, str, object]]:
    """The folder's worksheet files in the course's order, numbered (maglev.labs.schema.course_order), each with
    its header (None: one that does not read, listed by its file name)."""
    from maglev.labs.schema import course_order

    folder = labs_folder(settings)
    if folder is None:
        return []
    heads = []
    for name in worksheets(settings):
        path = folder / name
        try:
            heads.append((name, _sheet_header(str(path), path.stat().st_mtime_ns)))
        except OSError:
            heads.append((name, None))
    return course_order(heads)


def _sheet_row(n: int, name: str, head, lg: str, now: float) -> str:
    """A worksheet by its number and title: its page beside the live lab (a Markdown source is never linked: it
    holds the answers' recipes, tolerances and hints; issue 11, 3a), its deadline and window (issue 26, row 20)."""
    from app.routes.worksheets import due_text

    T = _TEXT.of(lg)
    wid = html.escape(name[:-3])
    title = html.escape(head.title.get(lg)) if head is not None else wid
    source = f"<small class='source'>{html.escape(head.source)}</small>" if head is not None and head.source else ""
    when, cls = [], "worksheet-row"
    if head is not None:
        state = head.state(now)
        cls += f" {state}"
        if state == "draft":
            when.append(f"<span class='badge draft'>{T['draft']}</span> {T['draft_note']}")
        elif state == "scheduled":
            when.append(f"<span class='badge scheduled'>{T['opens'].format(when=due_text(head.opens, lg))}</span>"
                        f" {T['opens_note']}")
        if state == "closed":
            when.append(f"<span class='badge closed'>{T['closed'].format(when=due_text(head.closes, lg))}</span>")
        else:
            if head.due is not None:
                due = f"{T['due']} <time datetime='{html.escape(head.due.isoformat())}'>{due_text(head.due, lg)}</time>"
                if head.is_late(now):
                    due += " · " + (T["late_until"].format(when=due_text(head.closes, lg)) if head.closes is not None
                                    else T["late"])
                when.append(due)
            if head.closes is not None and not head.is_late(now):
                when.append(T["closes"].format(when=due_text(head.closes, lg)))
    when_html = f"<small class='when'>{' · '.join(when)}</small>" if when else ""
    return (f"<li class='{cls}'><span class='n'>{n}</span><span class='sheet'><a class='worksheet'"
            f" href='/worksheet/{wid}?lang={lg}'>{title}</a>{source}{when_html}</span></li>")


def _student_bar(request: Request, lg: str) -> str:
    """The worksheet list's line about the student (issue 24): their name, personal code and "Sair"; or, for
    a browser that is nobody yet, the way in with a personal code."""
    from app.identity import T as IT, class_mode, expired, gated, member_of
    from app.progress import StoreUnavailable

    t = IT.of(lg)
    sid = browser_of(request.cookies)
    progress = request.app.state.progress
    name = code = None
    if sid and not expired(request, sid):
        try:
            if gated(request.app.state.settings):
                row = member_of(request.app, sid)
                name = row["name"] if row else None
            else:
                name = progress.student_name(sid)
            lti = class_mode(request.app.state.settings) == "lti"
            code = progress.personal_code(sid, create=False) if name and not lti else None
        except StoreUnavailable:
            name = None
    if not name and class_mode(request.app.state.settings) == "lti":
        return f"<p class='student-bar lti-lead'>{t['lti_lead']}</p>"
    if not name:
        return (f"<p class='student-bar'><a href='/entrar?lang={lg}&amp;next=/%3Flang%3D{lg}'>"
                f"{t['enter_code_link']}</a></p>")
    warn = f"{t['logout_warn']} {code}" if code else t["logout_nocode"]
    code_html = f" · {t['your_code']} <strong class='code'>{html.escape(code)}</strong>" if code else ""
    return (f"<form class='student-bar' method='post' action='/sair' data-warn='{html.escape(warn)}'"
            " onsubmit='return confirm(this.dataset.warn)'>"
            f"{t['student']} <strong>{html.escape(name)}</strong>{code_html} · <input type='hidden' name='next'"
            f" value='/?lang={lg}'><button type='submit' class='link'>{t['logout']}</button></form>")


@router.get("/", response_class=HTMLResponse, summary="Landing page: presets and worksheets")
def landing(request: Request, lang: str | None = None, engine=Depends(get_engine), settings=Depends(get_app_settings)):
    lg = lang if lang in ("pt", "en") else lang_from_header(request.headers.get("accept-language"))
    T = _TEXT.of(lg)
    rows = []
    for name in engine.list_presets():  # a lab by its title (the preset's title_pt / title), its id in the address
        info = preset_info(engine, name)
        title = (info.title_pt if lg == "pt" else "") or info.title or name
        rows.append(f"<li><a class='lab' href='/lab/{html.escape(name)}?lang={lg}'>{html.escape(title)}</a>"
                    f"<br><small>{html.escape((info.source_pt if lg == 'pt' else '') or info.source or '')}</small></li>")
    # the worksheets in the course's order, numbered, first (what a class comes for); a student sees the
    # published, opened ones (issue 26, row 20)
    from app.routes.worksheets import is_teacher

    now, teacher = time.time(), is_teacher(request)
    sheet_rows = "".join(_sheet_row(n, name, head, lg, now) for n, name, head in course(settings)
                         if teacher or head is None or head.is_listed(now)) \
        or f"<li><small>{T['none']}</small></li>"
    other = "en" if lg == "pt" else "pt"
    from app.identity import T as IT

    left = f"<p class='left-note'>{IT('left', lg)}</p>" if request.query_params.get("saiu") else ""
    body = f"""<!doctype html><html lang="{'pt-BR' if lg == 'pt' else 'en'}"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1"><title>Maglev Lab</title>
<link rel="stylesheet" href="/static/style.css"></head><body><main>
<p class="lang"><a href="/?lang={other}">{T['other']}</a></p>
<h1>{T['title']}</h1><p>{T['lead']}</p>
<h2>{T['sheets']}</h2>{_student_bar(request, lg)}{left}<ul class="sheets">{sheet_rows}</ul>
<h2>{T['labs']}</h2><ul class="labs">{''.join(rows)}</ul>
<h2>{T['api']}</h2><ul><li><a href="/docs">{T['docs']}</a> · <a href="/redoc">ReDoc</a> ·
<a href="/openapi.json">openapi.json</a></li><li><code>POST /api/simulate</code>, <code>POST /api/design</code>,
<code>GET /api/presets</code>, <code>GET /healthz</code></li></ul>
</main></body></html>"""
    return HTMLResponse(body, headers={"Cache-Control": "no-store"})  # it names the student (issue 24)


@router.get("/labs/{name}", summary="A worksheet from the labs folder", include_in_schema=False)
def worksheet(name: str, request: Request, settings=Depends(get_app_settings)):
    folder = labs_folder(settings)
    if folder is None:
        return Response("not found", status_code=404)
    if not name.lower().endswith(".md"):  # an image of a worksheet (also at /worksheet/<name>): assets only
        from app.routes.worksheet_assets import asset_response

        return asset_response(settings, name)
    if name not in worksheets(settings):
        return Response("not found", status_code=404)
    if name.lower().endswith(".md"):  # a worksheet's source: its answers' recipes; the instructor's only
        from app.routes.instructor import instructor_state

        if instructor_state(request) != "ok":
            return Response("not found", status_code=404)
    from fastapi.responses import FileResponse

    path = folder / name
    try:  # a symbolic link out of the labs folder (passwd.md -> /etc/passwd) is not a worksheet: 404, as assets
        path.resolve(strict=True).relative_to(folder.resolve())
    except (OSError, ValueError):
        return Response("not found", status_code=404)
    return FileResponse(path)


@router.get("/lab/{preset}", summary="Open a new lab session of a preset (redirect)")
def open_lab(preset: str, request: Request, lang: str | None = None, engine=Depends(get_engine)):
    if not PRESET_RE.match(preset) or preset not in engine.list_presets():
        names = ", ".join(engine.list_presets())
        return HTMLResponse(f"<p>unknown preset {html.escape(preset)!r}; allowed: {html.escape(names)}</p>"
                            "<p><a href='/'>Maglev Lab</a></p>", status_code=404)
    browser = browser_of(request.cookies) or new_student_id()
    sid = new_session_id(browser)  # signed for this browser: only ids the service issued make sessions
    q = f"?lang={lang}" if lang in ("pt", "en") else ""
    resp = RedirectResponse(f"/lab/{preset}/{sid}{q}#new", status_code=303)  # #new: this tab's session
    if browser != request.cookies.get(BROWSER_COOKIE):
        set_browser_cookie(resp, browser)
    if q:
        resp.set_cookie("maglev_lang", lang, max_age=365 * 86400, samesite="lax")
    return resp


@router.get("/lab/{preset}/{sid}", summary="The live lab page of one session (viser's bundled client)")
def lab_page(preset: str, sid: str, request: Request, engine=Depends(get_engine)):
    if not PRESET_RE.match(preset) or not SID_RE.match(sid):
        return HTMLResponse("<p>bad lab address</p><p><a href='/'>Maglev Lab</a></p>", status_code=404)
    if not session_bound(sid, browser_of(request.cookies)):
        # another browser's session (a shared link) or an id this service did not issue: a new session
        q = f"?lang={request.query_params['lang']}" if request.query_params.get("lang") in ("pt", "en") else ""
        return RedirectResponse(f"/lab/{preset}{q}", status_code=303)
    headers = {"Cache-Control": "no-cache", "Content-Security-Policy": CSP_LAB}
    if "gzip" in request.headers.get("accept-encoding", ""):
        headers["Content-Encoding"] = "gzip"
        return Response(_page_gz(), media_type="text/html; charset=utf-8", headers=headers)
    return Response(_page(), media_type="text/html; charset=utf-8", headers=headers)


@router.get("/favicon.ico", include_in_schema=False)
def favicon():
    """The lab's icon (the coil above the sphere): every page's browser asked for it and got a 404."""
    return Response((Path(__file__).resolve().parent.parent / "static" / "favicon.ico").read_bytes(),
                    media_type="image/x-icon", headers={"Cache-Control": "public, max-age=86400"})
