"""A stand-in LMS for the LTI tests: ``lti1p3platform`` (its own JWT and JWKS code, a lineage apart from the
pylti1p3 the lab uses) in a small FastAPI app, with the checks Moodle makes and the library does not
(0.1.8 checks too little): the exact ``redirect_uri`` allow-list, ``login_hint``, ``response_mode =
form_post``, ``prompt = none``; a token request's assertion with ``aud`` = the token URL, ``iss`` =
``sub`` = the client id, a ``jti`` never seen; a score's fields and ISO timestamp, 409 when it is not
newer than the one kept, and ``scoreGiven`` ignored unless ``FullyGraded``.

Served by uvicorn on ``localhost`` while the lab is served on ``127.0.0.1``: two host names.

For a real browser (tests/test_lti_browser.py) it also has what Moodle shows a person: a course page
(``/course``) with the activity in an iframe or behind a "new window" link, and ``/auth`` answers a browser
(``Accept: text/html``) as Moodle's ``mod/lti/auth.php`` does, with a form that posts the ``id_token`` to
the tool by itself; the JSON answer stays for tests/test_lti.py, whose client posts the form.
"""

from __future__ import annotations

import html
import json
import threading
import typing as t
import uuid
from datetime import datetime

import jwt
import requests
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import rsa
from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from lti1p3platform.ltiplatform import LTI1P3PlatformConfAbstract
from lti1p3platform.message_launch import LTIAdvantageMessageLaunchAbstract
from lti1p3platform.oidc_login import OIDCLoginAbstract
from lti1p3platform.registration import Registration

SCORE_TYPE = "application/vnd.ims.lis.v1.score+json"


def rsa_pair() -> tuple[str, str]:
    key = rsa.generate_private_key(public_exponent=65537, key_size=2048)
    priv = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption()).decode()
    pub = key.public_key().public_bytes(serialization.Encoding.PEM,
                                        serialization.PublicFormat.SubjectPublicKeyInfo).decode()
    return priv, pub


class _Conf(LTI1P3PlatformConfAbstract):
    def init_platform_config(self, **kwargs):
        self._registration = kwargs["registration"]

    def get_registration_by_params(self, **kwargs):
        return self._registration


class _Login(OIDCLoginAbstract):
    def set_lti_message_hint(self, **kwargs):
        self._lti_message_hint = kwargs["hint"]

    def get_redirect(self, url):
        return url


class _Launch(LTIAdvantageMessageLaunchAbstract):
    def __init__(self, params: dict, conf):
        self._params = params
        super().__init__(None, conf)

    def get_preflight_response(self):
        return self._params

    def render_launch_form(self, launch_data, **kwargs):
        return launch_data


class Platform:
    """The LMS: its routes on ``base`` (``/start``, ``/auth``, ``/jwks``, ``/token``, ``/lineitems/...``)."""

    def __init__(self, base: str, tool_base: str, client_id: str = "maglev-client", deployment: str = "1"):
        self.base, self.tool_base = base, tool_base
        self.client_id, self.deployment = client_id, deployment
        self.private_pem, self.public_pem = rsa_pair()
        self.clock_skew = 0.0  #: [s] added to the platform's clock (iat/exp of what it signs)
        self.mutate = None  #: claims -> claims, applied to a launch's id_token before it is signed again
        self.jwks_down = False
        self.token_failures = 0  #: token requests still to answer 503
        self.scores: dict[str, list[dict]] = {}  #: line item id -> scores taken
        self.refused: list[tuple[int, str]] = []
        self.jwts_seen: set[str] = set()
        self.users: dict[str, dict] = {}  #: login_hint -> the launch to make
        self._lock = threading.Lock()
        self.registration = self._registration()
        self.app = self._app()

    def _registration(self) -> Registration:
        return (Registration().set_iss(self.base).set_client_id(self.client_id).set_deployment_id(self.deployment)
                .set_oidc_login_url(self.tool_base + "/lti/login").set_launch_url(self.tool_base + "/lti/launch")
                .set_platform_public_key(self.public_pem).set_platform_private_key(self.private_pem)
                .set_tool_key_set_url(self.tool_base + "/lti/jwks"))

    def rotate_key(self) -> None:
        self.private_pem, self.public_pem = rsa_pair()
        self.registration = self._registration()

    def toml(self) -> str:
        return (f'[[platform]]\nname = "Moodle de teste"\nissuer = "{self.base}"\nclient_id = "{self.client_id}"\n'
                f'auth_login_url = "{self.base}/auth"\nauth_token_url = "{self.base}/token"\n'
                f'key_set_url = "{self.base}/jwks"\ndeployment_ids = ["{self.deployment}"]\n')

    # -- what a user's click in the LMS does --------------------------------------------------------
    def start_url(self, user: str, *, worksheet: str, roles: list[str] | None = None, name: str = "",
                  email: str = "", lineitem: str | None = "li-1") -> str:
        """The tool's login URL the LMS sends the browser to (OIDC third-party initiated login)."""
        hint = uuid.uuid4().hex
        self.users[hint] = {"user": user, "worksheet": worksheet, "name": name, "email": email, "lineitem": lineitem,
                            "roles": roles or ["http://purl.imsglobal.org/vocab/lis/v2/membership#Learner"]}
        login = _Login(None, _Conf(registration=self.registration))
        login.set_lti_message_hint(hint=hint)
        return login.prepare_preflight_url(hint)

    # -- the LMS's endpoints --------------------------------------------------------------------------
    def _app(self) -> FastAPI:
        app = FastAPI()

        @app.get("/auth")
        async def auth(request: Request):
            p = dict(request.query_params)
            problems = []
            if p.get("redirect_uri") != self.tool_base + "/lti/launch":  # Moodle: an exact allow-list
                problems.append("redirect_uri")
            for k, want in (("response_mode", "form_post"), ("prompt", "none"), ("response_type", "id_token"),
                            ("scope", "openid"), ("client_id", self.client_id)):
                if p.get(k) != want:
                    problems.append(k)
            u = self.users.get(p.get("lti_message_hint", ""))
            if u is None or p.get("login_hint") != p.get("lti_message_hint"):
                problems.append("login_hint")
            if problems:
                return JSONResponse({"error": "invalid_request", "fields": problems}, status_code=400)
            launch = _Launch(p, _Conf(registration=self.registration))
            launch.set_user_data(u["user"], u["roles"], full_name=u["name"] or None, email_address=u["email"] or None)
            launch.set_resource_link_claim(f"rl-{u['worksheet']}")
            launch.set_launch_context_claim("course-1", context_title="Controle Digital 2026/2")
            launch.set_custom_parameters_claim({"worksheet": u["worksheet"]})
            if u["lineitem"]:
                launch.set_ags(self.base + "/lineitems", self.base + f"/lineitems/{u['lineitem']}?type_id=7")
            launch.set_nrps(self.base + "/memberships")
            data = launch.lti_launch()
            token = data["id_token"]
            if self.clock_skew or self.mutate:  # signed again as the platform would have: its clock, its claims
                claims = jwt.decode(token, options={"verify_signature": False})
                claims["iat"] += int(self.clock_skew)
                claims["exp"] += int(self.clock_skew)
                if self.mutate:
                    claims = self.mutate(claims)
                token = jwt.encode(claims, self.private_pem, algorithm="RS256",
                                   headers={"kid": self.registration.get_kid()})
            if "text/html" in request.headers.get("accept", ""):  # a browser: Moodle's self-submitting form
                return HTMLResponse(_auth_form(data["launch_url"], token, data["state"]))
            return JSONResponse({"action": data["launch_url"], "id_token": token, "state": data["state"]})

        @app.get("/course")
        async def course(user: str, worksheet: str, container: str = "iframe", name: str = "", email: str = ""):
            """The course's page with the activity: Moodle's "Incorporar" (iframe) or "Nova janela" (a link)."""
            start = self.start_url(user, worksheet=worksheet, name=name, email=email)
            return HTMLResponse(_course_page(start, name or user, worksheet, container == "window"))

        @app.get("/jwks")
        async def jwks():
            if self.jwks_down:
                return Response("down", status_code=503)
            return JSONResponse({"keys": self.registration.get_jwks()})

        @app.post("/token")
        async def token(request: Request):
            from urllib.parse import parse_qsl

            form = dict(parse_qsl((await request.body()).decode()))
            if self.token_failures > 0:
                self.token_failures -= 1
                return Response("down", status_code=503)
            conf = _Conf(registration=self.registration)
            try:
                claims = jwt.decode(form.get("client_assertion", ""), options={"verify_signature": False})
                if claims.get("aud") != self.base + "/token":
                    raise ValueError("aud is not the token URL")
                if not (claims.get("iss") == claims.get("sub") == self.client_id):
                    raise ValueError("iss and sub must be the client id")
                with self._lock:
                    if claims.get("jti") in self.jwts_seen or not claims.get("jti"):
                        raise ValueError("jti reused")
                    self.jwts_seen.add(claims["jti"])
                kid = jwt.get_unverified_header(form.get("client_assertion", "")).get("kid")
                cached = self.registration.get_tool_key_set()
                if cached and not any(k.get("kid") == kid for k in cached["keys"]):
                    self.registration.set_tool_key_set(None)  # as Moodle: an unknown kid, the tool's JWKS again
                body = conf.get_access_token(form)  # verifies the assertion against the tool's JWKS
            except Exception as exc:  # noqa: BLE001
                self.refused.append((400, f"token: {exc}"))
                return JSONResponse({"error": "invalid_client", "detail": str(exc)}, status_code=400)
            return JSONResponse(body)

        @app.post("/lineitems/{item}/scores")
        async def scores(item: str, request: Request):
            auth = request.headers.get("authorization", "")
            try:
                claims = jwt.decode(auth.removeprefix("Bearer "), self.public_pem, algorithms=["RS256"])
                assert "https://purl.imsglobal.org/spec/lti-ags/scope/score" in claims["scopes"].split()
            except Exception as exc:  # noqa: BLE001
                self.refused.append((401, f"score token: {exc}"))
                return Response(status_code=401)
            if request.headers.get("content-type") != SCORE_TYPE or request.query_params.get("type_id") != "7":
                self.refused.append((415, "content type or query"))
                return Response(status_code=415)
            s = json.loads(await request.body())
            need = {"userId", "scoreMaximum", "activityProgress", "gradingProgress", "timestamp"}
            if not need <= set(s) or s["gradingProgress"] not in ("FullyGraded", "Pending", "PendingManual",
                                                                     "Failed", "NotReady"):
                self.refused.append((400, f"score fields {sorted(s)}"))
                return Response(status_code=400)
            ts = datetime.fromisoformat(s["timestamp"].replace("Z", "+00:00"))
            with self._lock:
                kept = self.scores.setdefault(item, [])
                mine = [x for x in kept if x["userId"] == s["userId"]]
                if mine and datetime.fromisoformat(mine[-1]["timestamp"].replace("Z", "+00:00")) >= ts:
                    self.refused.append((409, "timestamp not newer"))
                    return Response(status_code=409)
                if s["gradingProgress"] != "FullyGraded":
                    s = {k: v for k, v in s.items() if k != "scoreGiven"}  # Moodle ignores it
                kept.append(s)
            return Response(status_code=200)

        return app

    # -- the browser's part -------------------------------------------------------------------------
    def launch(self, browser, start: str) -> t.Any:
        """Follow a launch as a browser would: the tool's login, the LMS's auth, the form POST to the tool."""
        r = browser.get(start, follow_redirects=False)
        assert r.status_code == 302, (r.status_code, r.text[:300])
        auth = requests.get(r.headers["location"], timeout=10)
        if auth.status_code != 200:
            raise AssertionError(f"the LMS refused the auth request: {auth.text}")
        form = auth.json()
        return browser.post(form["action"], data={"id_token": form["id_token"], "state": form["state"]},
                            follow_redirects=False)


COURSE = "Controle Digital 2026/2"
_STYLE = """
body { margin: 0; font: 15px/1.45 system-ui, sans-serif; color: #1d2125; background: #f5f6f8; }
header.navbar { background: #0f47ad; color: #fff; padding: 10px 24px; display: flex; gap: 24px; align-items: center; }
header.navbar b { font-size: 18px; } header.navbar span { margin-left: auto; }
main { padding: 12px 24px 24px; } nav.crumbs { color: #555; font-size: 13px; }
h1 { font-size: 22px; margin: 6px 0 10px; }
iframe.lti { width: 100%; height: 760px; border: 1px solid #c9ccd1; background: #fff; display: block; }
p.window a { display: inline-block; padding: 8px 14px; background: #0f6cbf; color: #fff; border-radius: 4px;
             text-decoration: none; }
"""


def _course_page(start: str, who: str, worksheet: str, window: bool) -> str:
    """The course's activity page as Moodle shows it; the tool's login URL in an iframe or a link."""
    src = html.escape(start)
    if window:
        body = (f"<p>Esta atividade abre em uma nova janela.</p><p class='window'><a id='lti-open' href='{src}'"
                f" target='_blank' rel='opener'>Abrir Maglev Lab em nova janela</a></p>")
    else:
        body = (f"<iframe id='contentframe' class='lti' title='Maglev Lab' src='{src}'"
                f" allow='fullscreen; clipboard-write'></iframe>")
    return (f"<!doctype html><html lang='pt-BR'><head><meta charset='utf-8'><title>{COURSE}: Maglev Lab</title>"
            f"<style>{_STYLE}</style></head><body><header class='navbar'><b>Moodle</b> Painel · Minhas disciplinas"
            f"<span>{html.escape(who)}</span></header><main><nav class='crumbs'>Minhas disciplinas / {COURSE} /"
            f" Laboratório</nav><h1>{COURSE}</h1><h2 style='font-size:17px;margin:4px 0 10px'>Maglev Lab:"
            f" {html.escape(worksheet)}</h2>{body}</main></body></html>")


def _auth_form(action: str, id_token: str, state: str) -> str:
    """Moodle's answer to the tool's authentication request: a form posted to the tool at once (form_post)."""
    return ("<!doctype html><html lang='pt-BR'><head><meta charset='utf-8'><title>Moodle</title></head><body>"
            f"<form id='lti-post' method='post' action='{html.escape(action)}'>"
            f"<input type='hidden' name='id_token' value='{html.escape(id_token)}'>"
            f"<input type='hidden' name='state' value='{html.escape(state)}'>"
            "<noscript><button type='submit'>Continuar</button></noscript></form>"
            "<script>document.getElementById('lti-post').submit();</script></body></html>")
