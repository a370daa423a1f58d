"""LTI 1.3 routes: ``/lti/login`` (the platform's OIDC login), ``/lti/launch``, ``/lti/jwks``, ``/lti/config``.

A student's launch makes (or finds) their student id from the platform's user (issuer, client id,
``sub``): the same person on any computer, with their answers and their own ``vary`` values; the
resource link's custom parameter ``worksheet`` opens that worksheet, and its line item is where the
grade goes (:mod:`app.lti.grades`). An instructor's launch is shown the way to ``/instructor``. A
deep-linking launch (Moodle's "Selecionar conteúdo") lists the worksheets; ``/lti/deeplink`` answers the
teacher's pick to the LMS (:mod:`app.lti.deeplink`).
``/lti/register`` is LTI Dynamic Registration (Moodle's "Adicionar LTI Advantage"), with a one-time URL the
lab's instructor makes on ``/lti/config`` (:mod:`app.lti.register`).
Everything that blocks (the database, a platform's JWKS) runs in the thread pool.
"""

from __future__ import annotations

import html
import re

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from app.lti import deeplink
from app.lti.tool import AGS, CLAIM, NRPS, FastAPIRequest, LaunchRefused, is_instructor, run_launch, run_login
from app.security import BROWSER_COOKIE, new_student_id, set_cookie

router = APIRouter(tags=["lti"])

WORKSHEET_ID = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def _service(request: Request):
    """The app's LTI service (always there: without platforms it is "no LTI", ``not svc.platforms``)."""
    return request.app.state.lti


def _base(request: Request) -> str:
    """The lab's public address (``MAGLEV_PUBLIC_URL``, else as this request reached it)."""
    public = getattr(request.app.state.settings, "public_url", None)
    return (public or str(request.base_url)).rstrip("/")


def _page(title: str, body: str, status: int = 200) -> HTMLResponse:
    return HTMLResponse(f"<!doctype html><html lang='pt-BR'><head><meta charset='utf-8'><title>{html.escape(title)}"
                        f"</title><link rel='stylesheet' href='/static/style.css'></head><body><main>{body}</main>"
                        f"</body></html>", status_code=status)


def _refused(exc: LaunchRefused) -> HTMLResponse:
    import logging

    logging.getLogger("maglev.lti").warning("LTI refused: %s (%s)", exc.en, exc.cause)
    extra = ""
    if "cookie" in exc.en:
        # not "open the Moodle link with the right button": Moodle's activity page embeds the tool again
        extra = ("<p>Volte à página da atividade no Moodle e abra-a de novo. Se esta mensagem voltar, peça ao"
                 " professor que configure a atividade com <b>Recipiente de abertura: Nova janela</b>.</p>"
                 "<p lang='en'>Open the activity again from Moodle; if this comes back, ask the teacher to set the"
                 " activity's <b>Launch container: New window</b>.</p>")
    return _page("Maglev Lab: entrada recusada", f"<h1>Não foi possível entrar</h1><p>{html.escape(exc.pt)}.</p>"
                 f"<p lang='en'>{html.escape(exc.en)}.</p>{extra}", status=403 if "cookie" not in exc.en else 400)


async def _params(request: Request) -> dict:
    """The query (GET) or the url-encoded form (POST: ``response_mode = form_post``; read as the instructor's
    login form is, without python-multipart)."""
    if request.method == "POST":
        from urllib.parse import parse_qsl

        body = (await request.body()).decode("utf-8", "replace")
        return dict(parse_qsl(body, keep_blank_values=True)) | {k: v for k, v in request.query_params.items()}
    return dict(request.query_params)


def _secure(request: Request) -> bool:
    return request.url.scheme == "https"


@router.api_route("/lti/login", methods=["GET", "POST"], summary="LTI 1.3 OIDC third-party initiated login")
async def lti_login(request: Request):
    svc = _service(request)
    params = await _params(request)
    req = FastAPIRequest(params, request.cookies, _secure(request))
    try:
        url, cookies = await run_in_threadpool(run_login, svc.conf, svc.store, req, _base(request) + "/lti/launch")
    except LaunchRefused as exc:
        return _refused(exc)
    if _framed(request) and NEW_WINDOW not in params:
        resp = _cookie_check(url, params, _secure(request))
    else:
        resp = RedirectResponse(url, status_code=302)
    cookies.apply(resp)
    return resp


NEW_WINDOW = "lti1p3_new_window"  #: the login again, in a window of its own: no cookie check (pylti1p3's name)


def _framed(request: Request) -> bool:
    """Is this login shown inside another page (the LMS's iframe)? Browsers say so in ``Sec-Fetch-Dest``."""
    return request.headers.get("sec-fetch-dest", "") in ("iframe", "frame")


def _cookie_check(url: str, params: dict, secure: bool) -> HTMLResponse:
    """A login inside the LMS's iframe: before the browser goes on to the LMS, the page tries a cookie such as
    the login's (third-party there). When the browser keeps it, the page goes on at once (the redirect a
    login in a window gets); when it refuses it (Safari, a browser blocking third-party cookies without
    CHIPS, plain http), the launch would be refused on its return, so the page offers the same login in a
    new window instead. It must be offered here: Moodle's authentication request (``mod/lti/auth.php``) uses
    its launch hint once, so a login that already went there cannot be opened again in another window."""
    from urllib.parse import urlencode

    again = "/lti/login?" + urlencode({**{k: v for k, v in params.items() if k != NEW_WINDOW}, NEW_WINDOW: "1"})
    from app.security import CROSS_SITE_ATTRS

    attrs = CROSS_SITE_ATTRS if secure else ""
    script = ("<script>(function () {"
              f"var go = {_js(url)}, attrs = {_js(attrs)}, ok = false;"
              "try { document.cookie = 'maglev_lti_check=1; Max-Age=60; Path=/' + attrs;"
              " ok = document.cookie.indexOf('maglev_lti_check=1') >= 0;"
              " document.cookie = 'maglev_lti_check=; Max-Age=0; Path=/' + attrs; } catch (e) { ok = false; }"
              " if (ok) { location.replace(go); return; }"
              " document.getElementById('lti-check').hidden = true;"
              " document.getElementById('lti-blocked').hidden = false;"
              "})();</script>")
    body = ("<p id='lti-check'>Entrando no laboratório… <span lang='en'>(entering the lab)</span></p>"
            "<div id='lti-blocked' hidden><h1>Abra a atividade em nova janela</h1>"
            "<p>Este navegador bloqueia os cookies do laboratório dentro da página do Moodle (cookies de terceiros)."
            " Sem eles a entrada seria recusada: abra a atividade em uma janela própria, onde você entra com a"
            " mesma conta do Moodle.</p>"
            f"<p><a id='lti-new-window' href='{html.escape(again)}' target='_blank' rel='noopener'"
            " style='display:inline-block;padding:.55rem 1.1rem;background:#0f6cbf;color:#fff;border-radius:6px;"
            "text-decoration:none;font-weight:600'>Abrir em nova janela</a></p>"
            "<p lang='en'>This browser blocks the lab's cookies inside the LMS's page (third-party cookies): open"
            " the activity in a new window.</p>"
            "<p class='note'>Para o professor: no Moodle, configure a atividade com <b>Recipiente de abertura: Nova"
            " janela</b>.</p></div>"
            f"<noscript><p><a href='{html.escape(url)}'>Continuar aqui</a> · <a href='{html.escape(again)}'"
            " target='_blank' rel='noopener'>Abrir em nova janela</a></p></noscript>")
    resp = _page("Maglev Lab: entrando", body + script)
    resp.headers["Cache-Control"] = "no-store"
    return resp


def _js(value: str) -> str:
    """A string for an inline script (no ``</script>`` can end it early)."""
    import json

    return json.dumps(value).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


@router.post("/lti/launch", summary="LTI 1.3 resource link launch (the id_token of the platform)")
async def lti_launch(request: Request):
    svc = _service(request)
    req = FastAPIRequest(await _params(request), request.cookies, _secure(request))
    try:
        claims, cookies = await run_in_threadpool(run_launch, svc.conf, svc.store, svc.platform_keys, req)
    except LaunchRefused as exc:
        return _refused(exc)
    if deeplink.is_deep_link(claims):  # Moodle's "Selecionar conteúdo": the teacher picks a worksheet
        return await _deep_link_launch(request, svc, claims, cookies)
    if is_instructor(claims):
        return await _instructor_launch(request, svc, claims, cookies)
    student = await run_in_threadpool(_student_of_launch, request.app, svc, claims)
    custom = claims.get(CLAIM + "custom") or {}
    ws = str(custom.get("worksheet") or "")
    target = f"/worksheet/{ws}" if WORKSHEET_ID.match(ws) else "/"
    resp = RedirectResponse(target, status_code=303)
    _set_identity(resp, student, request)
    cookies.apply(resp)
    return resp


def _name(claims: dict) -> str:
    name = claims.get("name") or " ".join(x for x in (claims.get("given_name"), claims.get("family_name")) if x)
    return str(name or claims.get("email") or "").strip()


def _student_of_launch(app, svc, claims: dict) -> str:
    """The student id of the launch's user (made at their first launch), their name and the link stored."""
    aud = claims["aud"][0] if isinstance(claims["aud"], list) else claims["aud"]
    student = svc.store.put_user(claims["iss"], aud, str(claims["sub"]), new_student_id(), _name(claims) or None,
                                 claims.get("email"))
    name = _name(claims)
    if name:
        try:
            app.state.progress.set_student(student, name[:80])
        except Exception:  # noqa: BLE001 - a name the store refuses (odd characters): the student keeps an id
            pass
    ws = str((claims.get(CLAIM + "custom") or {}).get("worksheet") or "")
    if WORKSHEET_ID.match(ws):
        ags = claims.get(AGS) or {}
        svc.store.put_link(student, ws, issuer=claims["iss"], client_id=aud,
                           context_id=(claims.get(CLAIM + "context") or {}).get("id"),
                           lineitem=ags.get("lineitem"), scopes=" ".join(ags.get("scope", [])),
                           roster_url=(claims.get(NRPS) or {}).get("context_memberships_url"))
        svc.grades.changed(student, ws)  # what the student has already done there reaches the new line item
    return student


def _set_identity(resp: Response, student: str, request: Request) -> None:
    """The student's identity cookie. Over https it must cross Moodle's iframe: ``SameSite=None; Secure;
    Partitioned`` (a third-party cookie, CHIPS); over plain http a browser refuses that, so it is ``Lax``
    and the activity must open in a new window (docs/lms.md).

    On a computer marked shared (``MAGLEV_SHARED_IDLE_MINUTES``) the launch is also the student's activity:
    without its stamp (``maglev_active``) the worksheet the launch opens took the identity as idle, and the
    Moodle student landed on "A sessão anterior foi encerrada..." as a new anonymous record."""
    from app.identity import idle_seconds
    from app.security import ACTIVE_COOKIE, new_active

    secure = _secure(request)
    _cookie(resp, BROWSER_COOKIE, student, 2 * 365 * 86400, secure)
    if idle_seconds(request) > 0:
        _cookie(resp, ACTIVE_COOKIE, new_active(student), None, secure)  # a browser-session cookie, as touch()'s


def _cookie(resp: Response, name: str, value: str, max_age: int | None, secure: bool) -> None:
    set_cookie(resp, name, value, cross_site=secure, max_age=max_age, httponly=True, path="/")


# ---- the instructor of a course: /instructor for that course alone ---------------------------
async def _instructor_launch(request: Request, svc, claims: dict, cookies) -> Response:
    """An instructor's (or teaching assistant's) launch opens /instructor for the launch's course (LTI
    context) alone, without the lab's token: its students, their grades and what reached the LMS, the
    roster sync. A launch without a course (a platform-wide link) is told so."""
    from app.routes.instructor import COURSE_COOKIE, COURSE_SECONDS
    from app.security import new_course

    ctx = claims.get(CLAIM + "context") or {}
    if not ctx.get("id"):
        resp = _page("Maglev Lab: professor(a)", "<h1>Sem curso</h1><p>Este link do Moodle não está em um curso: o"
                     " painel da turma abre a partir de uma atividade de um curso.</p><p lang='en'>This LMS link is not"
                     " in a course: the class panel opens from an activity in a course.</p>", status=400)
        cookies.apply(resp)
        return resp
    aud = claims["aud"][0] if isinstance(claims["aud"], list) else claims["aud"]
    cid = await run_in_threadpool(svc.store.put_context, claims["iss"], aud, str(ctx["id"]), ctx.get("title") or None,
                                  (claims.get(NRPS) or {}).get("context_memberships_url"))
    resp = RedirectResponse("/instructor", status_code=303)
    set_cookie(resp, COURSE_COOKIE, new_course(cid, COURSE_SECONDS), cross_site=_secure(request),
               max_age=COURSE_SECONDS, httponly=True, path="/")
    cookies.apply(resp)
    return resp


#: the Names and Roles service's membership status (LTI NRPS 2.0, "status"), as the roster says it
STATUS = {"active": "ativo / active", "inactive": "inativo / inactive", "deleted": "removido / deleted"}


def _status(raw: str | None) -> str:
    return STATUS.get((raw or "active").strip().lower(), raw or "")


def roster_section(request: Request, course: dict) -> str:
    """The course's roster on /instructor: every member the LMS listed at the last sync (also those who have
    not opened the lab yet), and the button that syncs it again."""
    from app.lti.roster import is_learner

    svc = _service(request)
    rows = svc.store.members_of(course["id"])
    learners = [m for m in rows if is_learner(m)]
    msg = ""
    q = request.query_params
    if q.get("synced", "").isdigit():
        msg = (f"<p class='saved' role='status'>Turma sincronizada: {int(q['synced'])} pessoa(s) listada(s) pelo"
               f" Moodle / roster synced: {int(q['synced'])} member(s).</p>")
    elif q.get("sync") == "error" and course.get("sync_error"):  # the text is the store's, never the URL's
        msg = f"<p class='error' role='alert'>{html.escape(course['sync_error'])}</p>"
    when = ""
    if course.get("synced_at"):
        import datetime as dt

        iso = dt.datetime.fromtimestamp(course["synced_at"], dt.timezone.utc).isoformat(timespec="seconds")
        when = f" · última sincronização / last sync <time datetime='{iso}'>{iso[:19].replace('T', ' ')} UTC</time>"
    body = "".join(
        f"<tr><td><bdi>{html.escape(m['name'] or '(sem nome / no name)')}</bdi></td><td>{html.escape(m['email'] or '')}"
        f"</td><td>{'✔ sim / yes' if m['student_id'] else '— ainda não / not yet'}</td>"
        f"<td>{html.escape(_status(m['status']))}</td></tr>" for m in learners)
    opened = sum(1 for m in learners if m["student_id"])
    table = (f"<div class='table-wrap'><table class='roster'><thead><tr><th>aluno/student</th><th>e-mail</th><th>abriu o"
             f" laboratório/opened the lab</th><th>situação/status</th></tr></thead><tbody>{body}</tbody></table></div>"
             if learners else "<p>Nenhum aluno listado ainda: sincronize / no student listed yet: sync.</p>")
    return (f"<section class='lms-roster' id='turma-moodle'><h2>Turma no Moodle / LMS roster <small>{len(learners)}"
            f" aluno(s), {opened} {'abriu' if opened == 1 else 'abriram'} o laboratório / opened the lab{when}</small></h2>{msg}"
            "<form method='post' action='/instructor/sincronizar'><button type='submit'>Sincronizar turma com o Moodle"
            " / sync the class</button></form><p class='note'>A lista vem do serviço de nomes e papéis do Moodle: todos"
            " os inscritos no curso, também quem ainda não abriu o laboratório. O Moodle só envia nome e e-mail se a"
            " configuração de privacidade da ferramenta os compartilha; quem nunca entrou no Moodle pode não aparecer."
            " / The list comes from the LMS's Names and Roles service: everyone enrolled, also those who have not"
            " opened the lab; names and e-mails only when the tool's privacy settings share them.</p>"
            f"{table}</section>")


def lms_cells(request: Request) -> dict:
    """(student, worksheet) -> the /instructor cell of what reached the LMS and what waits ({} without LTI)."""
    import json

    svc = _service(request)
    if not svc.platforms:  # a lab without LTI asks nothing of the LTI tables
        return {}
    out = {}
    for row in svc.store.outbox_rows():
        score = json.loads(row["score"])
        given, top = score.get("scoreGiven"), score.get("scoreMaximum")
        pts = f"{_num(given)} / {_num(top)}"
        manual = score.get("gradingProgress") != "FullyGraded"
        if row["sent_at"] is not None and row["sent_score"] == row["score"]:
            cls, mark = "lms sent", "✔"
            title = ("recebida pelo Moodle / taken by the LMS"
                     + (": aguarda correção à mão, o Moodle mostra sem nota / awaits hand grading, the LMS shows no"
                        " grade yet" if manual else ""))
        else:
            from app.routes.worksheets import ICONS  # drawn: ⏳ is an emoji a school's Linux shows as a box

            cls, mark = "lms waiting", ICONS["queued"]
            err = f"; último erro / last error: {row['last_error']}" if row["last_error"] else ""
            title = f"aguardando envio ao Moodle / waiting for the LMS ({row['attempts']} tentativa(s)/tries{err})"
        note = " ✎" if manual else ""
        out[(row["student_id"], row["worksheet"])] = (f"<td class='{cls}' title='{html.escape(title)}'>{mark} <small>"
                                                      f"{html.escape(pts)}{note}</small></td>")
    return out


def _num(v) -> str:
    if v is None:
        return "—"
    return f"{float(v):g}".replace(".", ",")


@router.post("/instructor/sincronizar", summary="Sync an LMS course's roster (LTI Names and Roles)")
async def sync_roster(request: Request):
    """The course instructor's button: the roster read from the LMS now (in the thread pool), then back to
    /instructor with how many came, or the one line of what went wrong."""
    from app.lti.roster import RosterError, sync
    from app.routes.instructor import course_of
    from app.security import origin_allowed

    svc, course = _service(request), course_of(request)
    if course is None:
        return _page("Maglev Lab", "<h1>Professor · Instructor</h1><p class='error'>Entre pela atividade no Moodle para"
                     " sincronizar a turma / launch from the LMS to sync the class.</p>", status=403)
    if not origin_allowed(request.headers):
        return _page("Maglev Lab", "<p class='error'>pedido de outro site recusado / a request from another site was"
                     " refused</p>", status=403)
    platform = svc.conf.platform(course["issuer"], course["client_id"])
    try:
        if platform is None:
            raise RosterError("a plataforma deste curso não está mais registrada", "this course's platform is no"
                              " longer registered")
        got = await run_in_threadpool(sync, svc.store, svc.grades.tokens, svc.grades.http, platform, course["id"])
    except RosterError as exc:
        await run_in_threadpool(svc.store.sync_failed, course["id"], f"{exc.pt} / {exc.en}")
        return RedirectResponse("/instructor?sync=error#turma-moodle", status_code=303)
    return RedirectResponse(f"/instructor?synced={len(got)}#turma-moodle", status_code=303)


@router.get("/lti/jwks", summary="The tool's public keys (JWKS)")
async def lti_jwks(request: Request):
    svc = _service(request)
    return JSONResponse(await run_in_threadpool(svc.keys.jwks))


@router.get("/lti/config", summary="What an LMS administrator enters to register the lab")
async def lti_config(request: Request, format: str = "html"):
    base = _base(request)
    svc = _service(request)
    values = {"tool_url": base + "/", "initiate_login_url": base + "/lti/login", "redirection_uris": [base + "/lti/launch"],
              "public_keyset_url": base + "/lti/jwks", "custom_parameters": "worksheet=<id da folha>",
              "deep_linking": True, "content_selection_url": base + "/lti/launch",
              "services": ["IMS LTI Assignment and Grade Services: usar este serviço para sincronizar notas",
                           "IMS LTI Names and Role Provisioning: usar este serviço para obter a lista de membros"],
              "platforms": [{"name": p.name, "issuer": p.issuer, "client_id": p.client_id,
                             "source": p.extra.get("source", "file")} for p in svc.platforms]}
    if format == "json":
        return JSONResponse(values)
    rows = [("URL da ferramenta / Tool URL", values["tool_url"]),
            ("URL de início de login / Initiate login URL", values["initiate_login_url"]),
            ("URI(s) de redirecionamento / Redirection URI(s)", values["redirection_uris"][0]),
            ("Tipo de chave pública: URL do conjunto de chaves / Public keyset URL", values["public_keyset_url"]),
            ("Parâmetros personalizados / Custom parameters", values["custom_parameters"]),
            ("Suporta Deep Linking (item de conteúdo) / Supports Deep Linking", "sim / yes"),
            ("URL de seleção de conteúdo / Content Selection URL", values["content_selection_url"]),
            ("Serviços / Services", " · ".join(values["services"])),
            ("Privacidade: compartilhar nome e e-mail / Privacy: share name and e-mail", "Sempre / Always"),
            ("Recipiente de abertura padrão / Default launch container", "Nova janela / New window")]
    table = "".join(f"<tr><th>{html.escape(k)}</th><td><code>{html.escape(v)}</code></td></tr>" for k, v in rows)
    plats = "".join(f"<li>{html.escape(p['name'] or p['issuer'])}: <code>{html.escape(p['client_id'])}</code>"
                    f"{' (registro dinâmico / dynamic registration)' if p['source'] == 'dynamic' else ''}</li>"
                    for p in values["platforms"]) or "<li>nenhuma / none (MAGLEV_LTI_PLATFORMS)</li>"
    return _page("Maglev Lab: registro LTI 1.3",
                 "<h1>Registrar o laboratório no Moodle (LTI 1.3)</h1>" + _dynamic_box(request) +
                 "<h2>Registro à mão / Manual registration</h2><p>Administração do site → Plugins → Ferramenta"
                 " externa → Gerenciar ferramentas → <b>configurar uma ferramenta manualmente</b>, versão LTI 1.3,"
                 " com estes valores .</p>"
                 f"<table class='lti-config'>{table}</table><h2>Plataformas registradas / Registered platforms</h2>"
                 f"<ul>{plats}</ul>")


# ---- deep linking: the teacher picks the activity's worksheet in Moodle (app/lti/deeplink.py) ----------
def _pick_refused(exc: deeplink.PickRefused) -> HTMLResponse:
    import logging

    logging.getLogger("maglev.lti").warning("LTI deep linking refused: %s (%s)", exc.en, exc.cause)
    resp = _page("Maglev Lab: roteiro não escolhido", f"<h1>Não foi possível escolher o roteiro</h1><p>"
                 f"{html.escape(exc.pt)}.</p><p lang='en'>{html.escape(exc.en)}.</p>", status=exc.status)
    resp.headers["Cache-Control"] = "no-store"
    return resp


async def _deep_link_launch(request: Request, svc, claims: dict, cookies) -> Response:
    """A deep-linking launch: an instructor gets the worksheets to pick from, a learner one line (placing an
    activity in the course is the teacher's; Moodle offers "Selecionar conteúdo" to editing roles only, so
    a learner here came by another way)."""
    if not is_instructor(claims):
        return _pick_refused(deeplink.PickRefused("só o professor (ou a professora) do curso escolhe o roteiro da"
                                                  " atividade", "only the course's teacher picks the activity's"
                                                  " worksheet", "deep linking by a learner"))
    try:
        pick, items = await run_in_threadpool(deeplink.offer, svc.store, request.app.state.settings, claims)
    except deeplink.PickRefused as exc:
        return _pick_refused(exc)
    resp = _page("Maglev Lab: escolher o roteiro", deeplink.picker_html(items, pick))
    resp.headers["Cache-Control"] = "no-store"  # it carries a one-time pick id
    cookies.apply(resp)
    return resp


@router.post("/lti/deeplink", summary="LTI Deep Linking: the teacher's pick, answered to the LMS (signed)")
async def lti_deeplink(request: Request):
    svc = _service(request)
    params = await _params(request)
    try:
        url, token = await run_in_threadpool(deeplink.answer, svc.store, svc.keys, request.app.state.settings,
                                             str(params.get("pick") or ""), str(params.get("worksheet") or ""),
                                             _base(request))
    except deeplink.PickRefused as exc:
        return _pick_refused(exc)
    resp = _page("Maglev Lab: de volta ao Moodle", deeplink.return_html(url, token))
    resp.headers["Cache-Control"] = "no-store"
    resp.headers["Content-Security-Policy"] = deeplink.csp_for(url)  # the form goes to the LMS, not to 'self'
    return resp


# ---- LTI Dynamic Registration: Moodle's "Adicionar LTI Advantage" (app/lti/register.py) -----------------
def _dynamic_box(request: Request) -> str:
    """/lti/config's part on dynamic registration: the button that makes a one-time URL, for the lab's logged-in
    instructor alone (the URL lets a Moodle register the lab: nobody else may make one)."""
    from app.routes.instructor import instructor_state

    state = instructor_state(request)
    if state == "ok":
        action = ("<form method='post' action='/lti/register-url'><button type='submit'>Gerar endereço de registro"
                  " dinâmico</button> <small>vale 1 hora e uma vez / good for 1 hour, once</small></form>")
    elif state == "disabled":
        action = ("<p class='note'>Só o professor logado gera o endereço: defina MAGLEV_INSTRUCTOR_TOKEN / only the"
                  " logged-in instructor makes the URL: set MAGLEV_INSTRUCTOR_TOKEN.</p>")
    else:
        action = ("<p class='note'><a href='/instructor'>Entre como professor(a)</a> e volte a esta página para gerar o"
                  " endereço / log in as the instructor, then come back here to make the URL.</p>")
    return ("<h2>Registro dinâmico (Moodle 4) / Dynamic registration</h2><p>Gere um endereço de registro e cole-o no"
            " Moodle: Administração do site → Plugins → Módulos de atividade → Ferramenta externa → Gerenciar"
            " ferramentas → <b>URL da ferramenta</b> → <b>Adicionar LTI Advantage</b>; depois ative a ferramenta"
            " (o Moodle a deixa \"Pendente\"). Veja docs/lms.md, \"Registro dinâmico\".</p><p lang='en'>Make a"
            " registration URL and paste it in Moodle's Manage tools → Tool URL → Add LTI Advantage; then activate"
            f" the tool.</p>{action}")


@router.post("/lti/register-url", summary="A one-time URL for LTI Dynamic Registration (the logged-in instructor)")
async def lti_register_url(request: Request):
    """The instructor's login cookie (SameSite=Strict) or Bearer token, and a browser's ``Origin`` this host (as
    the hand-grading form): another site cannot make a URL for itself through the instructor's browser."""
    import sqlalchemy as sa

    from app.lti.register import new_registration_url
    from app.routes.instructor import instructor_state
    from app.security import origin_allowed, retry_after_header

    state = instructor_state(request)
    title = "Maglev Lab: registro dinâmico"
    if state == "throttled":
        resp = _page(title, "<p class='error'>Muitas tentativas com token errado: espere / too many wrong tokens:"
                     " wait.</p>", status=429)
        resp.headers.update(retry_after_header(60))
        return resp
    if state != "ok":
        return _page(title, "<h1>Registro dinâmico</h1><p class='error'>Só o professor logado gera o endereço:"
                     " <a href='/instructor'>entre</a> e volte a /lti/config / only the logged-in instructor makes"
                     " the URL.</p>", status=401 if state == "missing" else 403)
    if not origin_allowed(request.headers):
        return _page(title, "<p class='error'>pedido de outro site recusado / a request from another site was"
                     " refused</p>", status=403)
    try:
        url, expires = await run_in_threadpool(new_registration_url, _service(request).store, _base(request))
    except sa.exc.SQLAlchemyError:
        return _page(title, "<p class='error'>o banco de dados está fora do ar; tente de novo em instantes / the"
                     " database is away; try again shortly</p>", status=503)
    import datetime as dt

    until = dt.datetime.fromtimestamp(expires, dt.timezone.utc).isoformat(timespec="minutes")
    resp = _page(title, "<h1>Endereço de registro dinâmico</h1>"
                 f"<p><code id='lti-register-url'>{html.escape(url)}</code></p>"
                 f"<p>Vale <b>uma vez</b>, até <time datetime='{until}'>{until[:16].replace('T', ' ')} UTC</time>. No"
                 " Moodle: Administração do site → Plugins → Módulos de atividade → Ferramenta externa → Gerenciar"
                 " ferramentas; cole o endereço em <b>URL da ferramenta</b> e clique em <b>Adicionar LTI"
                 " Advantage</b>. Depois clique em <b>Ativar</b> na ferramenta nova (o Moodle a deixa \"Pendente\").</p>"
                 "<p lang='en'>Good <b>once</b>, for one hour. In Moodle's Manage tools, paste it in <b>Tool URL</b>,"
                 " press <b>Add LTI Advantage</b>, then <b>Activate</b> the new tool (Moodle leaves it Pending).</p>"
                 "<p class='note'>Não compartilhe este endereço: quem o usar primeiro registra o seu Moodle no"
                 " laboratório / do not share it: whoever uses it first registers their LMS with the lab.</p>"
                 "<p><a href='/lti/config'>← /lti/config</a></p>")
    resp.headers["Cache-Control"] = "no-store"  # the key is shown once; no cache keeps it
    return resp


@router.get("/lti/register", summary="LTI Dynamic Registration: the LMS (Moodle) registers the lab (a one-time key)")
async def lti_register(request: Request):
    """Opened by Moodle in its admin page with ``openid_configuration`` and ``registration_token`` added to the
    URL the instructor made (``key``). The answer may be framed by the configuration's site (Moodle's frame)."""
    import logging

    from app.lti.register import RegistrationRefused, frame_origin, register
    from app.security import CSP

    svc = _service(request)
    params = dict(request.query_params)
    try:
        done = await run_in_threadpool(register, svc, _base(request), params)
    except RegistrationRefused as exc:
        logging.getLogger("maglev.lti").warning("LTI registration refused: %s (%s)", exc.en, exc.cause)
        resp = _page("Maglev Lab: registro não feito", "<h1>Registro não feito</h1>"
                     f"<p class='error'>{html.escape(exc.pt)}.</p><p lang='en'>{html.escape(exc.en)}.</p>"
                     + _close_button(), status=exc.status)
    else:
        p = done.platform
        note = ("<p class='note'>O arquivo MAGLEV_LTI_PLATFORMS já tem este ID do cliente: valem os valores do arquivo"
                " / the platforms file names this client id: its values are used.</p>" if done.from_file else "")
        resp = _page("Maglev Lab: registrado", "<h1>Laboratório registrado no Moodle</h1>"
                     f"<p>Plataforma <b>{html.escape(p.name or p.issuer)}</b> (<code>{html.escape(p.issuer)}</code>),"
                     f" ID do cliente <code>{html.escape(p.client_id)}</code>, implantação"
                     f" <code>{html.escape(done.deployment_id)}</code>.</p>{note}"
                     "<p>No Moodle a ferramenta fica <b>Pendente</b>: em Gerenciar ferramentas, clique em <b>Ativar</b>."
                     "</p><p lang='en'>The lab is registered. In Moodle the tool is <b>Pending</b>: activate it in"
                     " Manage tools.</p>" + _close_button(auto=True))
    resp.headers["Cache-Control"] = "no-store"
    origin = frame_origin(params)
    if origin:  # Moodle shows this page in a frame of its admin page (the lab's pages allow only 'self')
        resp.headers["Content-Security-Policy"] = CSP.replace("frame-ancestors 'self'", f"frame-ancestors 'self' {origin}")
    return resp


def _close_button(auto: bool = False) -> str:
    """The spec's close message to the platform, ``org.imsglobal.lti.close``: Moodle closes its frame and lists
    the new tool. ``auto``: sent as the page loads (a registration done), and the button sends it again."""
    close = "(window.opener || window.parent).postMessage({subject: 'org.imsglobal.lti.close'}, '*');"
    return ("<p><button type='button' id='lti-close'>Voltar ao Moodle / Back to the LMS</button></p>"
            "<script>(function () { function close() { " + close + " }"
            " document.getElementById('lti-close').addEventListener('click', close);"
            + (" close();" if auto else "") + " })();</script>")
