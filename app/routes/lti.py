"""LTI 1.3 routes: ``/lti/login`` (the platform's OIDC login), ``/lti/launch``, ``/lti/jwks``, ``/lti/config``.

A student's launch makes (or finds) their student id from the platform's user (issuer, client id,
``sub``): the same person on any computer, with their answers and their own ``vary`` values; the
resource link's custom parameter ``worksheet`` opens that worksheet, and its line item is where the
grade goes (:mod:`app.lti.grades`). An instructor's launch is shown the way to ``/instructor``.
Everything that blocks (the database, a platform's JWKS) runs in the thread pool.
"""

from __future__ import annotations

import html
import re

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response

from app.lti.tool import AGS, CLAIM, NRPS, FastAPIRequest, LaunchRefused, is_instructor, run_launch, run_login
from app.security import BROWSER_COOKIE, new_student_id, set_cookie

router = APIRouter(tags=["lti"])

WORKSHEET_ID = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


def _service(request: Request):
    return getattr(request.app.state, "lti", None)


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
                 " professor que configure a atividade com <b>Recipiente de abertura: Nova janela</b>"
                 " (docs/lms.md).</p>"
                 "<p lang='en'>Open the activity again from Moodle; if this comes back, ask the teacher to set the"
                 " activity's <b>Launch container: New window</b>.</p>")
    return _page("Maglev Lab: entrada recusada", f"<h1>Não foi possível entrar</h1><p>{html.escape(exc.pt)}.</p>"
                 f"<p lang='en'>{html.escape(exc.en)}.</p>{extra}", status=403 if "cookie" not in exc.en else 400)


def _not_configured() -> HTMLResponse:
    return _page("Maglev Lab: LTI", "<h1>LTI não configurado</h1><p>Nenhuma plataforma (Moodle) está registrada: veja "
                 "<a href='/lti/config'>/lti/config</a> e docs/lms.md.</p><p lang='en'>No LMS platform is registered "
                 "(MAGLEV_LTI_PLATFORMS).</p>", status=404)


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
    if svc is None:
        return _not_configured()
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
    attrs = "; SameSite=None; Secure; Partitioned" if secure else ""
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
            " janela</b> (docs/lms.md).</p></div>"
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
    if svc is None:
        return _not_configured()
    req = FastAPIRequest(await _params(request), request.cookies, _secure(request))
    try:
        claims, cookies = await run_in_threadpool(run_launch, svc.conf, svc.store, svc.platform_keys, req)
    except LaunchRefused as exc:
        return _refused(exc)
    if is_instructor(claims):
        ctx = (claims.get(CLAIM + "context") or {}).get("title") or ""
        resp = _page("Maglev Lab: professor(a)", f"<h1>Professor(a) {html.escape(_name(claims))}</h1>"
                     f"<p>Você entrou pelo Moodle{(' (' + html.escape(ctx) + ')') if ctx else ''}. O painel da turma"
                     " (respostas, notas, correção à mão) fica em <a href='/instructor' target='_blank'>/instructor</a>"
                     " (entre com o token do laboratório).</p><p lang='en'>The class panel is at /instructor.</p>")
        cookies.apply(resp)
        return resp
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


@router.get("/lti/jwks", summary="The tool's public keys (JWKS)")
async def lti_jwks(request: Request):
    svc = _service(request)
    if svc is None:
        return JSONResponse({"keys": []})
    return JSONResponse(await run_in_threadpool(svc.keys.jwks))


@router.get("/lti/config", summary="What an LMS administrator enters to register the lab")
async def lti_config(request: Request, format: str = "html"):
    base = _base(request)
    svc = _service(request)
    values = {"tool_url": base + "/", "initiate_login_url": base + "/lti/login", "redirection_uris": [base + "/lti/launch"],
              "public_keyset_url": base + "/lti/jwks", "custom_parameters": "worksheet=<id da folha>",
              "platforms": [{"name": p.name, "issuer": p.issuer, "client_id": p.client_id} for p in (svc.platforms if svc else [])]}
    if format == "json":
        return JSONResponse(values)
    rows = [("URL da ferramenta / Tool URL", values["tool_url"]),
            ("URL de início de login / Initiate login URL", values["initiate_login_url"]),
            ("URI(s) de redirecionamento / Redirection URI(s)", values["redirection_uris"][0]),
            ("Tipo de chave pública: URL do conjunto de chaves / Public keyset URL", values["public_keyset_url"]),
            ("Parâmetros personalizados / Custom parameters", values["custom_parameters"])]
    table = "".join(f"<tr><th>{html.escape(k)}</th><td><code>{html.escape(v)}</code></td></tr>" for k, v in rows)
    plats = "".join(f"<li>{html.escape(p['name'] or p['issuer'])}: <code>{html.escape(p['client_id'])}</code></li>"
                    for p in values["platforms"]) or "<li>nenhuma / none (MAGLEV_LTI_PLATFORMS)</li>"
    return _page("Maglev Lab: registro LTI 1.3",
                 "<h1>Registrar o laboratório no Moodle (LTI 1.3)</h1><p>Administração do site → Plugins → Ferramenta"
                 " externa → Gerenciar ferramentas → <b>configurar uma ferramenta manualmente</b>, versão LTI 1.3,"
                 " com estes valores (docs/lms.md):</p>"
                 f"<table class='lti-config'>{table}</table><h2>Plataformas registradas / Registered platforms</h2>"
                 f"<ul>{plats}</ul>")
