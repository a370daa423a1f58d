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

Deep linking (tests/test_lti_deeplink.py; the section at the end of :class:`Platform`): "Selecionar
conteúdo" as a launch with the deep-linking settings, and the return URL that verifies the tool's answer
against its ``/lti/jwks`` and makes the activity with a new line item.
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
NRPS_SCOPE = "https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly"
NRPS_TYPE = "application/vnd.ims.lti-nrps.v2.membershipcontainer+json"
LEARNER = "http://purl.imsglobal.org/vocab/lis/v2/membership#Learner"
INSTRUCTOR = "http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"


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
        self.course_titles: dict[str, str] = {}  #: course id -> its title (default COURSE)
        self.members: dict[str, list[dict]] = {}  #: course id -> its roster (NRPS members), paged by page_size
        self.page_size = 2
        self.roster_failures = 0  #: roster requests still to answer 503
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
                  email: str = "", lineitem: str | None = "li-1", course: str = "course-1") -> str:
        """The tool's login URL the LMS sends the browser to (OIDC third-party initiated login)."""
        hint = uuid.uuid4().hex
        self.users[hint] = {"user": user, "worksheet": worksheet, "name": name, "email": email, "lineitem": lineitem,
                            "course": course,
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
            if "deep_link" in u or "link" in u:  # deep linking (the section at the end of the class)
                return self._dl_auth(p, u, request)
            launch = _Launch(p, _Conf(registration=self.registration))
            launch.set_user_data(u["user"], u["roles"], full_name=u["name"] or None, email_address=u["email"] or None)
            launch.set_resource_link_claim(f"rl-{u['worksheet']}")
            course = u.get("course", "course-1")
            launch.set_launch_context_claim(course, context_title=self.course_titles.get(course, COURSE))
            launch.set_custom_parameters_claim({"worksheet": u["worksheet"]})
            if u["lineitem"]:
                launch.set_ags(self.base + "/lineitems", self.base + f"/lineitems/{u['lineitem']}?type_id=7")
            launch.set_nrps(self.base + f"/memberships/{course}")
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
        async def course(user: str, worksheet: str, container: str = "iframe", name: str = "", email: str = "",
                         role: str = "student"):
            """The course's page with the activity: Moodle's "Incorporar" (iframe) or "Nova janela" (a link);
            ``role=teacher``: the course's instructor opens it."""
            start = self.start_url(user, worksheet=worksheet, name=name, email=email,
                                   roles=[INSTRUCTOR] if role == "teacher" else None)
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

        @app.get("/memberships/{course}")
        async def memberships(course: str, request: Request, page: int = 0):
            """NRPS 2.0 as Moodle serves it: the course's members in pages, ``Link: <next>; rel="next"``; the
            token must carry the NRPS scope."""
            auth = request.headers.get("authorization", "")
            try:
                claims = jwt.decode(auth.removeprefix("Bearer "), self.public_pem, algorithms=["RS256"])
                assert NRPS_SCOPE in claims["scopes"].split()
            except Exception as exc:  # noqa: BLE001
                self.refused.append((401, f"roster token: {exc}"))
                return Response(status_code=401)
            if self.roster_failures > 0:
                self.roster_failures -= 1
                return Response("down", status_code=503)
            if request.headers.get("accept") != NRPS_TYPE:
                self.refused.append((406, "roster accept"))
                return Response(status_code=406)
            everyone = self.members.get(course, [])
            chunk = everyone[page * self.page_size:(page + 1) * self.page_size]
            headers = {"Content-Type": NRPS_TYPE}
            if (page + 1) * self.page_size < len(everyone):
                headers["Link"] = f'<{self.base}/memberships/{course}?page={page + 1}>; rel="next"'
            body = {"id": str(request.url), "context": {"id": course, "title": self.course_titles.get(course, COURSE)},
                    "members": chunk}
            return Response(json.dumps(body), headers=headers)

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

        self._dl_routes(app)  # deep linking's return URL (the section at the end of the class)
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

    # ---- deep linking (tests/test_lti_deeplink.py) ----
    # Moodle's "Adicionar atividade → Ferramenta externa → Selecionar conteúdo": a launch whose message type is
    # LtiDeepLinkingRequest with the deep_linking_settings claim (lti1p3platform's set_dl), and the settings'
    # deep_link_return_url (Moodle's mod/lti/contentitem_return.php, its sesskey in the query) that takes the
    # tool's signed answer and makes the activity: a resource link, launched with the item's custom parameters,
    # and a new line item (label, resourceId, scoreMaximum as the item gave them) where its grades go.
    def deep_link_url(self, user: str, *, roles: list[str] | None = None, name: str = "", email: str = "",
                      course: str = "course-1") -> str:
        """The tool's login URL for "Selecionar conteúdo" (Moodle offers it to editing teachers; ``roles``
        lets a test send a learner)."""
        hint, data, sesskey = uuid.uuid4().hex, f"dl-{uuid.uuid4().hex}", uuid.uuid4().hex[:10]
        self.dl_requests[data] = {"user": user, "course": course, "sesskey": sesskey, "answered": False}
        self.users[hint] = {"deep_link": data, "user": user, "name": name, "email": email, "course": course,
                            "roles": roles or ["http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"]}
        login = _Login(None, _Conf(registration=self._dl_registration()))
        login.set_lti_message_hint(hint=hint)
        login.set_deeplinking_launch_url()
        return login.prepare_preflight_url(hint)

    def link_start_url(self, user: str, link: str, *, roles: list[str] | None = None, name: str = "",
                       email: str = "") -> str:
        """The tool's login URL for a student's click on an activity the deep linking made."""
        hint = uuid.uuid4().hex
        self.users[hint] = {"link": link, "user": user, "name": name, "email": email,
                            "course": self.dl_links[link]["course"],
                            "roles": roles or ["http://purl.imsglobal.org/vocab/lis/v2/membership#Learner"]}
        login = _Login(None, _Conf(registration=self._dl_registration()))
        login.set_lti_message_hint(hint=hint)
        return login.prepare_preflight_url(hint)

    def post_return_form(self, page: str) -> requests.Response:
        """What the browser does with the tool's answer page: its self-submitting form posted to the LMS."""
        forms = _forms(page)
        assert len(forms) == 1 and forms[0]["method"] == "post", forms
        return requests.post(forms[0]["action"], data=forms[0]["inputs"], timeout=10)

    def _dl_registration(self) -> Registration:
        # the content selection URL Moodle launches: the tool's one redirect URI (its allow-list has no other)
        return self.registration.set_deeplink_launch_url(self.tool_base + "/lti/launch")

    def _dl_auth(self, p: dict, u: dict, request: Request):
        """``/auth`` for a deep-linking request or a launch of a link it made (the rest as the other launches)."""
        launch = _Launch(p, _Conf(registration=self._dl_registration()))
        launch.set_user_data(u["user"], u["roles"], full_name=u["name"] or None, email_address=u["email"] or None)
        launch.set_launch_context_claim(u["course"], context_title=COURSE)
        if "link" in u:  # the activity: its resource link, the item's custom parameters, its own line item
            link = self.dl_links[u["link"]]
            launch.set_resource_link_claim(link["id"], title=link["title"], description=link["text"] or None)
            launch.set_custom_parameters_claim(dict(link["custom"]))
            if link["lineitem"]:
                launch.set_ags(self.base + "/lineitems", self.base + f"/lineitems/{link['lineitem']}?type_id=7")
        else:  # as Moodle: resource links only, the return URL with the course and the session key
            req = self.dl_requests[u["deep_link"]]
            launch.set_dl(self.base + f"/deeplink/return?course={u['course']}&id=7&sesskey={req['sesskey']}",
                          title="Maglev Lab", accept_types={"ltiResourceLink"}, extra_data=u["deep_link"])
        launch.set_nrps(self.base + f"/memberships/{u['course']}")
        data = launch.lti_launch()
        token = data["id_token"]
        if self.mutate:
            claims = self.mutate(jwt.decode(token, options={"verify_signature": False}))
            token = jwt.encode(claims, self.private_pem, algorithm="RS256",
                               headers={"kid": self.registration.get_kid()})
        if "text/html" in request.headers.get("accept", ""):
            return HTMLResponse(_auth_form(data["launch_url"], token, data["state"]))
        return JSONResponse({"action": data["launch_url"], "id_token": token, "state": data["state"]})

    def _dl_routes(self, app: FastAPI) -> None:
        self.dl_requests: dict[str, dict] = {}  #: the settings' data -> the request (its user, course, sesskey)
        self.dl_links: dict[str, dict] = {}  #: resource link id -> the activity the deep linking made
        self.lineitems: dict[str, dict] = {}  #: line item id -> label, resourceId, scoreMaximum, resourceLinkId
        self.dl_answers: list[dict] = []  #: the tool's answers taken: {"header", "claims"}
        self.dl_nonces: set[str] = set()

        @app.post("/deeplink/return")
        async def deep_link_return(request: Request):
            from urllib.parse import parse_qsl

            form = dict(parse_qsl((await request.body()).decode()))
            try:
                made = self._dl_take(form.get("JWT", ""), dict(request.query_params))
            except Exception as exc:  # noqa: BLE001 - what Moodle says: the answer refused
                self.refused.append((400, f"deep link: {exc}"))
                return JSONResponse({"error": "invalid_request", "detail": str(exc)}, status_code=400)
            return JSONResponse({"links": made})

    def _dl_take(self, token: str, query: dict) -> list[dict]:
        """The tool's LtiDeepLinkingResponse checked as Moodle does, then its items made into activities."""
        conf = _Conf(registration=self.registration)
        kid = jwt.get_unverified_header(token).get("kid")
        cached = self.registration.get_tool_key_set()
        if cached and not any(k.get("kid") == kid for k in cached["keys"]):
            self.registration.set_tool_key_set(None)  # as Moodle: an unknown kid, the tool's JWKS again
        items = conf.validate_deeplinking_resp({"JWT": token})  # the signature, by the tool's /lti/jwks; the type
        claims = jwt.decode(token, options={"verify_signature": False})  # verified just above
        aud = claims.get("aud")
        if self.base not in (aud if isinstance(aud, list) else [aud]):
            raise ValueError("aud is not the platform's issuer")
        if claims.get("iss") != self.client_id:
            raise ValueError("iss is not the tool's client id")
        if not all(isinstance(claims.get(k), int) for k in ("iat", "exp")):
            raise ValueError("iat and exp are required")
        if claims.get(_LTI + "deployment_id") != self.deployment:
            raise ValueError("deployment_id")
        if claims.get(_LTI + "message_type") != "LtiDeepLinkingResponse" or claims.get(_LTI + "version") != "1.3.0":
            raise ValueError("message_type or version")
        req = self.dl_requests.get(claims.get(_DL + "data"))
        if req is None:
            raise ValueError("data is not the request's")
        if query.get("sesskey") != req["sesskey"] or query.get("course") != req["course"]:
            raise ValueError("sesskey or course of the return URL")
        # no item is a cancel: Moodle's contentitem_return.php closes the dialogue and makes nothing
        for item in items:
            _check_item(item, self.tool_base + "/lti/launch")
        with self._lock:
            nonce = claims.get("nonce")
            if not nonce or nonce in self.dl_nonces:
                raise ValueError("nonce missing or used already")
            if req["answered"]:
                raise ValueError("this content selection was answered already")
            self.dl_nonces.add(nonce)
            req["answered"] = True
            self.dl_answers.append({"header": jwt.get_unverified_header(token), "claims": claims})
            made = []
            for item in items:
                n = len(self.dl_links) + 1
                link, li = f"dl-link-{n}", (f"dl-{n}" if item.get("lineItem") else None)
                if li:
                    got = item["lineItem"]
                    self.lineitems[li] = {"label": got["label"], "resourceId": got["resourceId"],
                                          "scoreMaximum": got["scoreMaximum"], "resourceLinkId": link}
                self.dl_links[link] = {"id": link, "title": item["title"], "text": item.get("text", ""),
                                       "url": item["url"], "custom": dict(item.get("custom") or {}), "lineitem": li,
                                       "course": req["course"]}
                made.append({"link": link, "lineitem": li})
        return made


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


# ---- deep linking (tests/test_lti_deeplink.py) ----
_LTI = "https://purl.imsglobal.org/spec/lti/claim/"
_DL = "https://purl.imsglobal.org/spec/lti-dl/claim/"


def _check_item(item: dict, launch_url: str) -> None:
    """A content item as Moodle makes an activity of it: a resource link at the tool's launch URL, a title,
    string custom parameters naming the worksheet, and a line item with a label, a resource id and a
    positive maximum."""
    if item.get("type") != "ltiResourceLink":
        raise ValueError(f"content item type {item.get('type')!r}")
    if not isinstance(item.get("title"), str) or not item["title"].strip():
        raise ValueError("content item without a title")
    if item.get("url") != launch_url:
        raise ValueError(f"content item url {item.get('url')!r} is not the tool's launch URL")
    custom = item.get("custom")
    if (not isinstance(custom, dict) or not all(isinstance(v, str) for v in custom.values())
            or not custom.get("worksheet")):
        raise ValueError(f"content item custom {custom!r}")
    li = item.get("lineItem")
    if li is not None:
        if not isinstance(li, dict) or not isinstance(li.get("label"), str) or not li["label"].strip():
            raise ValueError("line item without a label")
        if not isinstance(li.get("resourceId"), str) or not li["resourceId"]:
            raise ValueError("line item without a resourceId")
        top = li.get("scoreMaximum")
        if isinstance(top, bool) or not isinstance(top, (int, float)) or top <= 0:
            raise ValueError(f"line item scoreMaximum {top!r}")


def _forms(page: str) -> list[dict]:
    """The forms of an HTML page (action, method, the inputs' names and values), as a browser reads them."""
    from html.parser import HTMLParser

    forms: list[dict] = []

    class P(HTMLParser):
        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "form":
                forms.append({"action": a.get("action") or "", "method": (a.get("method") or "get").lower(),
                              "inputs": {}})
            elif tag == "input" and forms and a.get("name"):
                forms[-1]["inputs"][a["name"]] = a.get("value") or ""

    P().feed(page)
    return forms
