"""Pages: the landing page (presets and worksheets) and the lab page (viser's bundled client).

``/lab/<preset>`` gives a new session id and redirects to ``/lab/<preset>/<id>``: that URL is the
student's session (a reload comes back to it). viser's client derives its websocket address from
the page address, so the relay listens on the same path (:mod:`app.routes.live`).
"""

from __future__ import annotations

import gzip
import time
from functools import lru_cache
from pathlib import Path

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.dependencies import get_app_settings, get_progress
from app.deps import EngineDep, SettingsDep
from app.labs import labs_folder
from app.live import viser_compat
from app.live.i18n import lang_from_header
from app.live.manager import PRESET_RE, SID_RE, new_session_id
from app.routes.api import preset_info
from app.routes.templating import render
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


def _sheet_row(n: int, name: str, head, lg: str, now: float) -> dict:
    """A worksheet by its number and title: its page beside the live lab (a Markdown source is never linked: it
    holds the answers' recipes, tolerances and hints), its deadline and window (landing.html shows them)."""
    from app.routes.worksheet_texts import due_text

    T = _TEXT.of(lg)
    wid = name[:-3]
    row = {"n": n, "wid": wid, "title": head.title.get(lg) if head is not None else wid,
           "source": head.source if head is not None and head.source else "", "cls": "worksheet-row", "when": []}
    if head is None:
        return row
    state = head.state(now)
    row["cls"] += f" {state}"
    when = row["when"]
    if state == "draft":
        when.append({"kind": "badge", "state": "draft", "text": T["draft"], "note": T["draft_note"]})
    elif state == "scheduled":
        when.append({"kind": "badge", "state": "scheduled", "text": T["opens"].format(when=due_text(head.opens, lg)),
                     "note": T["opens_note"]})
    if state == "closed":
        when.append({"kind": "badge", "state": "closed", "text": T["closed"].format(when=due_text(head.closes, lg)),
                     "note": ""})
    else:
        if head.due is not None:
            late = ""
            if head.is_late(now):
                late = T["late_until"].format(when=due_text(head.closes, lg)) if head.closes is not None else T["late"]
            when.append({"kind": "due", "iso": head.due.isoformat(), "text": due_text(head.due, lg), "late": late})
        if head.closes is not None and not head.is_late(now):
            when.append({"kind": "text", "text": T["closes"].format(when=due_text(head.closes, lg))})
    return row


def _student_bar(request: Request, lg: str) -> dict:
    """The worksheet list's line about the student: their name, personal code and "Sair"; or, for a browser that is
    nobody yet, the way in with a personal code (``kind``: "student", "enter" or "lti")."""
    from app.identity import T as IT, class_mode, expired, gated, member_of
    from app.progress import StoreUnavailable

    settings, progress = get_app_settings(request), get_progress(request)
    sid = browser_of(request.cookies)
    name = code = None
    if sid and not expired(request, sid):
        try:
            if gated(settings):
                row = member_of(request.app, sid)
                name = row["name"] if row else None
            else:
                name = progress.student_name(sid)
            lti = class_mode(settings) == "lti"
            code = progress.personal_code(sid, create=False) if name and not lti else None
        except StoreUnavailable:
            name = None
    if not name:
        return {"kind": "lti" if class_mode(settings) == "lti" else "enter"}
    t = IT.of(lg)
    return {"kind": "student", "name": name, "code": code,
            "warn": f"{t['logout_warn']} {code}" if code else t["logout_nocode"]}


@router.get("/", response_class=HTMLResponse, summary="Landing page: presets and worksheets")
def landing(request: Request, engine: EngineDep, settings: SettingsDep, lang: str | None = None):
    from app.identity import T as IT
    from app.routes.worksheets import is_teacher

    lg = lang if lang in ("pt", "en") else lang_from_header(request.headers.get("accept-language"))
    labs = []
    for name in engine.list_presets():  # a lab by its title (the preset's title_pt / title), its id in the address
        info = preset_info(engine, name)
        labs.append({"name": name, "title": (info.title_pt if lg == "pt" else "") or info.title or name,
                     "source": (info.source_pt if lg == "pt" else "") or info.source or ""})
    # the worksheets in the course's order, numbered, first (what a class comes for); a student sees the
    # published, opened ones
    now, teacher = time.time(), is_teacher(request)
    sheets = [_sheet_row(n, name, head, lg, now) for n, name, head in course(settings)
              if teacher or head is None or head.is_listed(now)]
    body = render("landing.html", T=_TEXT.of(lg), it=IT.of(lg), lang=lg, html_lang="pt-BR" if lg == "pt" else "en",
                  other="en" if lg == "pt" else "pt", bar=_student_bar(request, lg), sheets=sheets, labs=labs,
                  left=bool(request.query_params.get("saiu")))
    return HTMLResponse(body, headers={"Cache-Control": "no-store"})  # it names the student


@router.get("/labs/{name}", summary="A worksheet from the labs folder", include_in_schema=False)
def worksheet(name: str, request: Request, settings: SettingsDep):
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
def open_lab(preset: str, request: Request, engine: EngineDep, lang: str | None = None):
    if not PRESET_RE.match(preset) or preset not in engine.list_presets():
        names = ", ".join(engine.list_presets())
        return HTMLResponse(render("unknown_preset.html", preset=repr(preset), names=names), status_code=404)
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
def lab_page(preset: str, sid: str, request: Request, engine: EngineDep):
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
