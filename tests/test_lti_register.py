"""LTI Dynamic Registration end to end on loopback: a lab WITHOUT a platforms file registered by a stand-in of
Moodle 4's registration (its OpenID configuration and ``openid-registration.php``, with the checks Moodle's
``registration_helper`` makes), then launched by the independent stand-in platform of tests/lti_platform.py
with the client id and deployment id that registration gave. One app serves both sides of the LMS, so the
issuer of the configuration is the platform that launches.

Cases: a registration with a valid key (stored, trusted at once, the LMS's origin allowed to frame the lab, a
launch opens the worksheet and its score reaches the line item: the grades thread starts with the first
platform); the key used twice; no key and a wrong one (nothing fetched, nothing stored); an issuer on
another origin than its configuration; the registration endpoint answering 4xx; only the logged-in
instructor makes a URL (and not from another site); the key out of the logs. Unit cases: the file wins
over a stored registration of the same client id; a registration made by another replica is found on the
next lookup; an expired key.
"""

from __future__ import annotations

import logging
import re
import secrets
import uuid
from urllib.parse import urlencode, urlsplit

import httpx
import pytest
from fastapi import Request
from fastapi.responses import JSONResponse

from tests.conftest import until
from tests.lti_platform import Platform
from tests.test_lti import Lab

WS = "pabst-1-malha-aberta"
STEP, QUESTION = "equilibrio", "ie"
TOKEN = "prof-token-" + "x" * 16  #: the lab's instructor token
TOOL_CONF = "https://purl.imsglobal.org/spec/lti-tool-configuration"
SCORE_SCOPE = "https://purl.imsglobal.org/spec/lti-ags/scope/score"


class MoodleRegistration:
    """Moodle 4's side of dynamic registration, added to the stand-in platform's app: its OpenID configuration
    (``mod/lti/openid-configuration.php``) and registration endpoint (``openid-registration.php``), which takes
    the registration token once and checks what Moodle's ``registration_helper::registration_to_config``
    checks, and the exact URLs the stand-in's launches then need; it answers as ``config_to_registration``
    does: the registration echoed with ``client_id`` and the tool's ``deployment_id``."""

    CONF = "/mod/lti/openid-configuration.php"
    REGISTER = "/mod/lti/openid-registration.php"

    def __init__(self, platform: Platform):
        self.platform = platform
        self.issuer: str | None = None  #: what the configuration says (None: the platform's base, as Moodle)
        self.fail: tuple[int, str] | None = None  #: (status, body) the registration endpoint answers instead
        self.configs = 0  #: configuration requests seen
        self.posts: list[dict] = []  #: registration requests seen (taken or not)
        self.new_token()
        self._add_routes(platform.app)

    def new_token(self) -> None:
        """What each "Add LTI Advantage" click makes (Moodle: a JWT of an hour naming a new client id)."""
        self.token, self.token_used = "reg." + secrets.token_urlsafe(24), False

    def start(self, register_url: str) -> str:
        """The URL Moodle's frame opens: the tool's URL with Moodle's two parameters added (moodle_url::param)."""
        return register_url + "&" + urlencode({"openid_configuration": self.platform.base + self.CONF,
                                               "registration_token": self.token})

    def _add_routes(self, app) -> None:
        p = self.platform

        @app.get(self.CONF)
        async def configuration():
            self.configs += 1
            return JSONResponse({
                "issuer": self.issuer or p.base, "token_endpoint": p.base + "/token",
                "token_endpoint_auth_methods_supported": ["private_key_jwt"],
                "token_endpoint_auth_signing_alg_values_supported": ["RS256"], "jwks_uri": p.base + "/jwks",
                "authorization_endpoint": p.base + "/auth", "registration_endpoint": p.base + self.REGISTER,
                "scopes_supported": [SCORE_SCOPE, "openid"], "response_types_supported": ["id_token"],
                "subject_types_supported": ["public", "pairwise"], "id_token_signing_alg_values_supported": ["RS256"],
                "claims_supported": ["sub", "iss", "name", "given_name", "family_name", "email"],
                "https://purl.imsglobal.org/spec/lti-platform-configuration": {
                    "product_family_code": "moodle", "version": "4.3.2",
                    "messages_supported": [{"type": "LtiResourceLinkRequest"},
                                           {"type": "LtiDeepLinkingRequest", "placements": ["ContentArea"]}]}})

        @app.post(self.REGISTER)
        async def register(request: Request):
            body = await request.json()
            self.posts.append({"authorization": request.headers.get("authorization", ""), "body": body})
            auth = request.headers.get("authorization", "")
            if not auth.startswith("Bearer "):
                return JSONResponse("missing_registration_token", status_code=401)
            if auth.removeprefix("Bearer ") != self.token or self.token_used:
                return JSONResponse("token_already_used", status_code=401)
            if self.fail:
                return JSONResponse(self.fail[1], status_code=self.fail[0])
            problem = _moodle_refuses(body, p.tool_base)
            if problem:
                return JSONResponse(problem, status_code=400)
            self.token_used = True
            tool = body[TOOL_CONF]
            return JSONResponse({**{k: v for k, v in body.items() if k != TOOL_CONF}, "client_id": p.client_id,
                                 TOOL_CONF: {"deployment_id": p.deployment, "target_link_uri": tool["target_link_uri"],
                                             "domain": tool["domain"], "description": tool.get("description", ""),
                                             "claims": ["sub", "iss", "name", "family_name", "middle_name", "email"]}})


def _moodle_refuses(body: dict, tool_base: str) -> str:
    """What Moodle answers 400 to (its message), or "" for a registration it takes."""
    for k in ("response_types", "initiate_login_uri", "redirect_uris", "client_name", "jwks_uri",
              "token_endpoint_auth_method", TOOL_CONF):
        if not body.get(k):
            return f"missing required attribute {k}"
    for k in ("domain", "target_link_uri"):
        if not body[TOOL_CONF].get(k):
            return f"missing required attribute {k}"
    if "id_token" not in body["response_types"]:
        return "invalid_response_types"
    if not isinstance(body["redirect_uris"], list):
        return "invalid_redirect_uris"
    if body["token_endpoint_auth_method"] != "private_key_jwt":
        return "invalid_token_endpoint_auth_method"
    if body.get("application_type") not in (None, "", "web"):
        return "invalid_application_type"
    # what the stand-in's launches and token requests check next (its exact allow-lists)
    want = {"redirect_uris": [tool_base + "/lti/launch"], "initiate_login_uri": tool_base + "/lti/login",
            "jwks_uri": tool_base + "/lti/jwks"}
    wrong = [k for k, v in want.items() if body[k] != v]
    if wrong or body[TOOL_CONF]["domain"] != urlsplit(tool_base).netloc:
        return f"unexpected {wrong or ['domain']}"
    if not {"implicit", "client_credentials"} <= set(body.get("grant_types", [])):
        return "grant_types"
    if SCORE_SCOPE not in body.get("scope", "").split():
        return "scope"
    return ""


class RegLab(Lab):
    """The lab on 127.0.0.1 with no platforms file (``MAGLEV_LTI_PLATFORMS`` unset), an instructor token, and the
    stand-in LMS on localhost with Moodle's registration (tests/test_lti.py's ``Lab`` without the file)."""

    def __init__(self, tmp_path):
        # the client id and deployment id Moodle will give (its token's random sub, the tool's id)
        super().__init__(tmp_path, platforms_file=False, platform={"client_id": secrets.token_hex(8), "deployment": "7"},
                         instructor_token=TOKEN)
        assert self.settings.lti_platforms is None
        self.moodle = MoodleRegistration(self.platform)  # its routes join the LMS's app before it serves

    def registration_url(self) -> str:
        """What the instructor's button on /lti/config makes (the Bearer token here, the login cookie in a browser)."""
        r = httpx.post(self.base + "/lti/register-url", headers={"Authorization": f"Bearer {TOKEN}"}, trust_env=False)
        assert r.status_code == 200 and r.headers["cache-control"] == "no-store", (r.status_code, r.text[:300])
        return html_unescape(re.search(r"id='lti-register-url'>([^<]+)<", r.text).group(1))

    def stored(self) -> list[dict]:
        return self.app.state.lti.store.registrations()


def html_unescape(s: str) -> str:
    import html

    return html.unescape(s)


def _open_in_moodle(lab: RegLab, url: str) -> httpx.Response:
    """Moodle's frame opening the registration URL (its admin's browser, inside the Moodle page)."""
    with lab.browser() as b:
        return b.get(url, headers={"Sec-Fetch-Dest": "iframe"})


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from tests.conftest import warm_core

    warm_core()
    with RegLab(tmp_path_factory.mktemp("lti-register")) as lab:
        yield lab


@pytest.fixture(autouse=True)
def _reset(lab):
    lab.moodle.issuer, lab.moodle.fail = None, None
    lab.moodle.new_token()
    yield


# ---- the refusals first: the lab has no platform yet ------------------------------------------------
def test_without_a_file_the_lab_has_no_platform_and_a_launch_is_refused(lab):
    assert lab.app.state.lti is not None and lab.app.state.lti.platforms == [] and lab.stored() == []
    assert lab.app.state.frame_ancestors == ()
    with lab.browser() as b:
        r = b.get(lab.platform.start_url("u-early", worksheet=WS), follow_redirects=False)
    assert r.status_code == 403 and "não está registrada" in r.text


@pytest.mark.parametrize("key", [None, "", "not-a-key-the-lab-made"], ids=["no-key", "empty", "wrong-key"])
def test_no_key_or_a_wrong_key_is_refused_and_nothing_is_fetched_or_stored(lab, key):
    register = "/lti/register" + ("" if key is None else "?" + urlencode({"key": key}))
    url = lab.moodle.start(lab.base + register + ("" if key is not None else "?x=1"))
    configs = lab.moodle.configs
    r = _open_in_moodle(lab, url)
    assert r.status_code == 403 and "gere outro em /lti/config" in r.text and "make another one" in r.text
    assert lab.moodle.configs == configs and lab.stored() == []  # not even the configuration was asked for


def test_only_the_logged_in_instructor_makes_a_registration_url(lab):
    page = httpx.get(lab.base + "/lti/config", trust_env=False)
    assert "Registro dinâmico" in page.text and "Gerar endereço de registro dinâmico" not in page.text
    assert httpx.post(lab.base + "/lti/register-url", trust_env=False).status_code == 401
    assert httpx.post(lab.base + "/lti/register-url", headers={"Authorization": "Bearer wrong-token"},
                      trust_env=False).status_code == 403
    with lab.browser() as b:  # the instructor's browser: the login cookie
        assert b.post("/instructor/login", data={"token": TOKEN}).status_code in (200, 303)
        page = b.get("/lti/config")
        assert "Gerar endereço de registro dinâmico" in page.text and "action='/lti/register-url'" in page.text
        other = b.post("/lti/register-url", headers={"Origin": "http://evil.example"})
        assert other.status_code == 403 and "outro site" in other.text and "lti/register?key=" not in other.text
        mine = b.post("/lti/register-url", headers={"Origin": lab.base})
        assert mine.status_code == 200 and f"{lab.base}/lti/register?key=" in mine.text


def test_an_issuer_on_another_origin_than_its_configuration_is_refused(lab):
    lab.moodle.issuer = "http://127.0.0.1:9"  # the configuration on localhost names another site as issuer
    posts = len(lab.moodle.posts)
    r = _open_in_moodle(lab, lab.moodle.start(lab.registration_url()))
    assert r.status_code == 400 and "não é o site da sua configuração" in r.text, r.text[:500]
    assert len(lab.moodle.posts) == posts and lab.stored() == []  # nothing sent to the platform, nothing kept


def test_the_registration_endpoint_answering_4xx_gives_a_clear_page_and_stores_nothing(lab):
    lab.moodle.fail = (400, "missing required attribute domain")
    r = _open_in_moodle(lab, lab.moodle.start(lab.registration_url()))
    assert r.status_code == 502 and "a plataforma recusou o registro (HTTP 400" in r.text, r.text[:500]
    assert "missing required attribute domain" in r.text and "the platform refused the registration" in r.text
    assert "org.imsglobal.lti.close" in r.text  # the button that closes Moodle's frame; not sent by itself
    assert " close(); })" not in r.text
    assert lab.stored() == [] and lab.app.state.lti.platforms == []


# ---- the registration ---------------------------------------------------------------------------------
def test_a_registration_with_a_valid_key_is_stored_and_the_platform_launches_at_once(lab, caplog):
    caplog.set_level(logging.INFO, logger="maglev.lti")
    url = lab.registration_url()
    key = url.split("key=")[1]
    r = _open_in_moodle(lab, lab.moodle.start(url))
    assert r.status_code == 200 and "Laboratório registrado no Moodle" in r.text, r.text[:600]
    assert "(window.opener || window.parent).postMessage({subject: 'org.imsglobal.lti.close'}, '*')" in r.text
    assert "id='lti-close'" in r.text and "Pendente" in r.text and lab.platform.client_id in r.text
    # Moodle's admin page frames it
    assert f"frame-ancestors 'self' {lab.platform.base}" in r.headers["content-security-policy"]
    # what the lab sent: the token as Bearer, the fields Moodle requires (its checks passed: 200)
    sent = lab.moodle.posts[-1]
    assert sent["authorization"] == f"Bearer {lab.moodle.token}"
    body = sent["body"]
    assert body["client_name"] == "Maglev Lab" and body["grant_types"] == ["implicit", "client_credentials"]
    assert {m["type"] for m in body[TOOL_CONF]["messages"]} == {"LtiResourceLinkRequest", "LtiDeepLinkingRequest"}
    assert all(m["target_link_uri"] == lab.base + "/lti/launch" for m in body[TOOL_CONF]["messages"])
    assert set(body["scope"].split()) >= {SCORE_SCOPE, "https://purl.imsglobal.org/spec/lti-ags/scope/lineitem",
                                          "https://purl.imsglobal.org/spec/lti-ags/scope/result.readonly",
                                          "https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly"}
    assert set(body[TOOL_CONF]["claims"]) == {"iss", "sub", "name", "given_name", "family_name", "email"}
    # stored as the platform answered
    (row,) = lab.stored()
    assert (row["issuer"], row["client_id"], row["deployment_ids"]) == (lab.platform.base, lab.platform.client_id,
                                                                        ["7"])
    assert (row["auth_login_url"], row["auth_token_url"], row["key_set_url"]) == (
        lab.platform.base + "/auth", lab.platform.base + "/token", lab.platform.base + "/jwks")
    # trusted at once: the LMS may frame the lab, and a launch opens the worksheet
    assert lab.app.state.frame_ancestors == (lab.platform.base,)
    csp = httpx.get(lab.base + f"/worksheet/{WS}", trust_env=False, timeout=60).headers["content-security-policy"]
    assert f"frame-ancestors 'self' {lab.platform.base}" in csp
    with lab.browser() as b:
        r = lab.platform.launch(b, lab.platform.start_url("u-dyn", worksheet=WS, name="Dora Nunes"))
        assert r.status_code == 303 and r.headers["location"] == f"/worksheet/{WS}", (r.status_code, r.text[:300])
        page = b.get(r.headers["location"])
        assert page.status_code == 200 and "Dora Nunes" in page.text
        from app.labs import get_worksheet

        right = float(get_worksheet(lab.settings, WS).expected(STEP, QUESTION))
        ans = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": right})
        assert ans.status_code == 200 and ans.json()["feedback"]["correct"], ans.text[:300]
    # the grades thread started with the first platform: the score reaches the line item
    until(lambda: [s for s in lab.platform.scores.get("li-1", []) if s["userId"] == "u-dyn" and s.get("scoreGiven")],
          f"the score at the LMS (refused: {lab.platform.refused})", 20)
    # the config page lists it; the JWKS the platform fetches is there
    cfg = httpx.get(lab.base + "/lti/config?format=json", trust_env=False).json()
    assert {"name": f"{urlsplit(lab.platform.base).netloc} (moodle)", "issuer": lab.platform.base,
            "client_id": lab.platform.client_id, "source": "dynamic"} in cfg["platforms"]
    page = httpx.get(lab.base + "/lti/config", trust_env=False).text
    assert lab.platform.client_id in page and "registro dinâmico / dynamic registration" in page
    assert httpx.get(lab.base + "/lti/jwks", trust_env=False).json()["keys"]
    # the key is in no log line
    assert not [rec for rec in caplog.records if key in rec.getMessage()]


def test_the_key_used_twice_is_refused(lab):
    url = lab.registration_url()
    first = _open_in_moodle(lab, lab.moodle.start(url))
    assert first.status_code == 200, first.text[:500]  # Moodle registered the tool again (its update: same client)
    before, posts = lab.stored(), len(lab.moodle.posts)
    lab.moodle.new_token()
    again = _open_in_moodle(lab, lab.moodle.start(url))
    assert again.status_code == 403 and "já usado" in again.text
    assert len(lab.moodle.posts) == posts and lab.stored() == before


def test_the_access_log_hides_the_key_and_the_registration_token():
    from app.lti.register import _HideKeys

    rec = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1, '%s - "%s %s HTTP/%s" %d',
                            ("127.0.0.1:5", "GET", "/lti/register?key=SECRET1&openid_configuration=http%3A%2F%2Fm"
                             "&registration_token=SECRET2", "1.1", 200), None)
    _HideKeys().filter(rec)
    line = rec.getMessage()
    assert "SECRET" not in line and "key=***" in line and "registration_token=***" in line
    assert "openid_configuration=http" in line


# ---- ToolConf and the keys without a server -----------------------------------------------------------
def _platform(client_id="c1", jwks="https://m.example/jwks", source=None):
    from app.lti.config import Platform as P

    return P(issuer="https://m.example", client_id=client_id, auth_login_url="https://m.example/auth",
             auth_token_url="https://m.example/token", key_set_url=jwks, deployment_ids=("1",),
             extra={"source": source} if source else {})


def test_the_file_wins_over_a_stored_registration_of_the_same_client_id():
    from app.lti.tool import ToolConf

    conf = ToolConf([_platform()], keys=None, load_stored=lambda: [_platform(jwks="https://other/jwks", source="dynamic"),
                                                                   _platform("c2", source="dynamic")])
    conf.reload()
    assert conf.platform("https://m.example", "c1").key_set_url == "https://m.example/jwks"
    assert conf.from_file(conf.platform("https://m.example", "c1"))
    assert conf.platform("https://m.example", "c2").extra == {"source": "dynamic"}
    assert len(conf.platforms) == 2


def test_a_registration_of_another_replica_is_found_on_the_next_lookup():
    from app.lti.tool import ToolConf

    stored, changes = [], []
    conf = ToolConf([], keys=None, load_stored=lambda: list(stored), on_change=lambda: changes.append(1))
    conf.reload()
    assert conf.platform("https://m.example", "c1") is None
    stored.append(_platform())  # the other replica wrote it
    conf._loaded_at -= ToolConf.RELOAD_EVERY + 1
    assert conf.platform("https://m.example", "c1") is not None and changes == [1]
    assert conf.platform("https://m.example", "c9") is None  # read again at most every RELOAD_EVERY s


def test_a_registration_key_is_good_once_and_for_an_hour(tmp_path, monkeypatch):
    import time

    import sqlalchemy as sa

    from app.lti import store as store_mod

    store = store_mod.LtiStore(sa.create_engine(f"sqlite:///{tmp_path}/k.db"))
    a, b = uuid.uuid4().hex, uuid.uuid4().hex
    store.add_register_key(a)
    store.add_register_key(b)
    with store.engine.begin() as c:  # hashed: the key itself is not in the database
        assert a not in str(c.execute(sa.select(store_mod.register_keys)).all())
    assert store.consume_register_key(a) and not store.consume_register_key(a)
    later = time.time() + store_mod.REGISTER_KEY_TTL + 1
    monkeypatch.setattr(store_mod.time, "time", lambda: later)
    assert not store.consume_register_key(b)
