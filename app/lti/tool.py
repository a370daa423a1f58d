"""The LTI 1.3 tool: pylti1p3 (``pylti1p3next``) behind a small adapter of ours for FastAPI.

pylti1p3 has adapters for Django and Flask, none for FastAPI, and leaves open what its users trip
over most (../shared/notes/stack-notes.md). This module gives it a request, cookies and a launch
storage of ours and closes those gaps, each with a test in tests/test_lti.py:

- **clock skew**: ``iat``/``exp``/``nbf`` checked with :data:`LEEWAY` (60 s; Moodle and NTP drift, and
  PyJWT's "The token is not yet valid (iat)" is the most reported failure). A token further off is
  refused with a message that names the clock;
- **audience**: ``aud`` checked against the registration's client id (pylti1p3 turns it off);
- **nonce**: consumed in one INSERT (:meth:`app.lti.store.LtiStore.consume_nonce`): a replayed launch
  POST fails, also on another replica; and only a nonce our own login issued is accepted;
- **platform keys**: fetched with a timeout and a User-Agent, cached :data:`JWKS_TTL`, fetched again
  when a token names a ``kid`` the cache lacks (key rotation), and the cached keys used while the
  platform's JWKS cannot be reached.

The blocking parts (a JWKS fetch, the database) run in the thread pool (:mod:`app.routes.lti`).
"""

from __future__ import annotations

import threading
import time
import typing as t

import jwt
import requests
from pylti1p3.cookie import CookieService
from pylti1p3.deployment import Deployment
from pylti1p3.exception import LtiException, OIDCException
from pylti1p3.launch_data_storage.base import LaunchDataStorage
from pylti1p3.message_launch import MessageLaunch
from pylti1p3.oidc_login import OIDCLogin
from pylti1p3.redirect import Redirect
from pylti1p3.registration import Registration
from pylti1p3.request import Request
from pylti1p3.session import SessionService
from pylti1p3.tool_config.abstract import ToolConfAbstract

from app.lti.config import Platform
from app.lti.keys import ToolKeys
from app.lti.store import LtiStore

LEEWAY = 60  #: [s] clock difference accepted between the platform and us
JWKS_TTL = 3600.0  #: [s] a platform's keys are kept this long (fetched again sooner on an unknown kid)
HTTP_TIMEOUT = 10.0  #: [s] every call to a platform
USER_AGENT = "maglev-lab-lti/1.0"

CLAIM = "https://purl.imsglobal.org/spec/lti/claim/"
AGS = "https://purl.imsglobal.org/spec/lti-ags/claim/endpoint"
NRPS = "https://purl.imsglobal.org/spec/lti-nrps/claim/namesroleservice"
INSTRUCTOR_ROLES = ("membership#Instructor", "membership#Administrator", "membership/Instructor#TeachingAssistant",
                    "institution/person#Administrator", "membership#ContentDeveloper")
#: a resource link's launch, and the teacher's content selection (app/lti/deeplink.py); pylti1p3 also takes
#: privacy and submission-review launches, for which the lab has no page
MESSAGE_TYPES = ("LtiResourceLinkRequest", "LtiDeepLinkingRequest")


class LaunchRefused(Exception):
    """A login or launch we refuse: :attr:`pt` and :attr:`en` say why in one line, :attr:`cause` for the admin."""

    def __init__(self, pt: str, en: str, cause: str = ""):
        super().__init__(en)
        self.pt, self.en, self.cause = pt, en, cause


# ---- pylti1p3's services on FastAPI's request data -----------------------------------------------
class FastAPIRequest(Request):
    """A request as pylti1p3 reads it: the query (GET) or form (POST) parameters and the cookies."""

    def __init__(self, params: t.Mapping[str, str], cookies: t.Mapping[str, str], secure: bool):
        super().__init__()
        self._params, self._cookies, self._secure = dict(params), dict(cookies), secure

    @property
    def session(self):
        return {}

    def get_param(self, key: str):
        return self._params.get(key)

    def get_cookie(self, key: str):
        return self._cookies.get(key)

    def is_secure(self) -> bool:
        return self._secure


class Cookies(CookieService):
    """pylti1p3's cookies, collected to be set on our response (:meth:`apply`)."""

    def __init__(self, request: FastAPIRequest):
        self._request = request
        self.to_set: dict[str, tuple[str, int | None]] = {}

    def _key(self, name: str) -> str:
        return f"{self._cookie_prefix}-{name}"

    def get_cookie(self, name: str):
        return self._request.get_cookie(self._key(name))

    def set_cookie(self, name: str, value, exp: int | None = 3600):
        self.to_set[self._key(name)] = (str(value), exp)

    def apply(self, response) -> None:
        """Inside Moodle's iframe a cookie is third-party: ``SameSite=None; Secure; Partitioned`` (CHIPS).

        Over plain http (a test bench, an intranet) a browser takes no ``SameSite=None`` cookie, and an explicit
        ``Lax`` one never comes back with the launch, which is the LMS's form POSTed from another site: even a
        launch in a new window was refused (seen in Chromium, tests/test_lti_browser.py). Without the attribute
        Chromium still sends a cookie this young with a top-level cross-site POST (and Firefox and Safari
        always do); the state cookie lives five minutes and only matches the ``state`` of one login."""
        from app.security import set_cookie

        secure = self._request.is_secure()
        for key, (value, exp) in self.to_set.items():
            set_cookie(response, key, value, cross_site=secure, plain=None, max_age=exp, path="/", httponly=True)


class DatabaseStorage(LaunchDataStorage):
    """pylti1p3's launch data (login state, issued nonces) in our ``lti_states`` table, no session cookie."""

    _session_cookie_name = ""

    def __init__(self, store: LtiStore):
        super().__init__()
        self.store = store

    def get_session_cookie_name(self):
        return None

    def can_set_keys_expiration(self) -> bool:
        return True

    def get_value(self, key: str):
        got = self.store.get_state(self._prepare_key(key))
        return None if got is None else got.get("v")

    def set_value(self, key: str, value, exp: int | None = None) -> None:
        self.store.put_state(self._prepare_key(key), {"v": value})

    def check_value(self, key: str) -> bool:
        return self.store.get_state(self._prepare_key(key)) is not None


class _Redirect(Redirect):
    def __init__(self, location: str):
        self.location = location

    def do_redirect(self):
        return self.location

    def do_js_redirect(self):
        return self.location

    def set_redirect_url(self, location: str):
        self.location = location

    def get_redirect_url(self) -> str:
        return self.location


class ToolConf(ToolConfAbstract):
    """The platforms the lab trusts (one issuer may have several client ids): those of ``MAGLEV_LTI_PLATFORMS``
    and those registered by LTI Dynamic Registration (``lti_registrations``, :mod:`app.lti.register`).

    The file's are fixed at start. The stored ones are read at start (:meth:`reload`), added live by a
    registration in this process (:meth:`add`), and read again when a lookup finds nothing (at most every
    :data:`RELOAD_EVERY`): a platform another replica registered is found without a restart. ``platforms`` is
    replaced whole under a lock, never changed in place, so a reader (a launch, the grades thread) walks a
    list that stays as it took it. ``on_change()`` is called after the list changed (the frame-ancestors)."""

    RELOAD_EVERY = 5.0  #: [s] an unknown issuer/client id reads the stored registrations again at most this often

    def __init__(self, platforms: list[Platform], keys: ToolKeys, load_stored=None, on_change=None):
        self.file_platforms = tuple(platforms)
        self.tool_keys = keys
        self.on_change = on_change
        self._load_stored = load_stored  #: () -> the stored registrations as Platforms (the database)
        self._lock = threading.Lock()
        self._stored: tuple[Platform, ...] = ()
        self._loaded_at = float("-inf")
        self.platforms: list[Platform] = list(self.file_platforms)  # the stored ones join at the first reload()

    # every issuer may have several client ids (pylti1p3 then looks a registration up by issuer and client id):
    # answered for any issuer, also one registered after start
    def check_iss_has_one_client(self, iss: str) -> bool:
        return False

    def check_iss_has_many_clients(self, iss: str) -> bool:
        return True

    def _merge(self, stored) -> list[Platform]:
        # A file platform and a stored one with the same (issuer, client id): the file's is used. The file is what
        # the admin wrote and can correct by hand; a registration (or an old one left in the database) never
        # overrides it. The stored one stays kept, unused while the file names that client id.
        in_file = {(p.issuer, p.client_id) for p in self.file_platforms}
        return [*self.file_platforms, *(p for p in stored if (p.issuer, p.client_id) not in in_file)]

    def _set_stored(self, stored) -> None:
        with self._lock:
            changed = tuple(stored) != self._stored
            self._stored = tuple(stored)
            self.platforms = self._merge(self._stored)
        if changed and self.on_change is not None:
            self.on_change()

    def reload(self) -> None:
        """The stored registrations read again (the database; raises when it is away)."""
        self._loaded_at = time.monotonic()
        self._set_stored(self._load_stored())

    def add(self, platform: Platform) -> Platform:
        """A registration this process just stored, trusted at once; returns the platform in use for its (issuer,
        client id): the file's when the file names it too."""
        with self._lock:
            stored = [p for p in self._stored if (p.issuer, p.client_id) != (platform.issuer, platform.client_id)]
        self._set_stored([*stored, platform])
        return self.platform(platform.issuer, platform.client_id) or platform

    def from_file(self, p: Platform) -> bool:
        return any((f.issuer, f.client_id) == (p.issuer, p.client_id) for f in self.file_platforms)

    def _find(self, iss: str, client_id: str | None) -> Platform | None:
        found = [p for p in self.platforms if p.issuer == iss and (client_id is None or p.client_id == client_id)]
        return found[0] if len(found) == 1 or (found and client_id) else None

    def platform(self, iss: str, client_id: str | None) -> Platform | None:
        p = self._find(iss, client_id)
        if p is None and self._load_stored is not None and time.monotonic() - self._loaded_at > self.RELOAD_EVERY:
            try:  # registered meanwhile by another replica?
                self.reload()
            except Exception:  # noqa: BLE001 - the database away: the platforms known stay
                return None
            p = self._find(iss, client_id)
        return p

    def _registration(self, p: Platform) -> Registration:
        key = self.tool_keys.active()
        reg = (Registration().set_issuer(p.issuer).set_client_id(p.client_id).set_auth_login_url(p.auth_login_url)
               .set_auth_token_url(p.auth_token_url).set_key_set_url(p.key_set_url)
               .set_tool_private_key(key.private_pem).set_tool_public_key(key.public_pem))
        if p.auth_audience:
            reg.set_auth_audience(p.auth_audience)
        return reg

    def find_registration_by_issuer(self, iss, *args, **kwargs):
        p = self.platform(iss, None)
        return self._registration(p) if p else None

    def find_registration_by_params(self, iss, client_id, *args, **kwargs):
        p = self.platform(iss, client_id)
        return self._registration(p) if p else None

    def find_deployment(self, iss, deployment_id):
        return self.find_deployment_by_params(iss, deployment_id, None)

    def find_deployment_by_params(self, iss, deployment_id, client_id, *args, **kwargs):
        p = self.platform(iss, client_id)
        if p is None or deployment_id not in p.deployment_ids:
            return None
        return Deployment().set_deployment_id(deployment_id)


# ---- the platforms' keys ---------------------------------------------------------------------------
class PlatformKeys:
    """Each platform's JWKS, cached; fetched again on an unknown ``kid``; the cache used while it is down."""

    def __init__(self):
        self._lock = threading.Lock()
        self._cache: dict[str, tuple[float, dict]] = {}
        self.http = requests.Session()
        self.http.headers["User-Agent"] = USER_AGENT

    def _fetch(self, url: str) -> dict:
        resp = self.http.get(url, timeout=HTTP_TIMEOUT)
        resp.raise_for_status()
        doc = resp.json()
        if not isinstance(doc, dict) or not isinstance(doc.get("keys"), list):
            raise ValueError("not a JWKS")
        with self._lock:
            self._cache[url] = (time.monotonic(), doc)
        return doc

    def key_set(self, url: str, kid: str | None) -> dict:
        with self._lock:
            cached = self._cache.get(url)
        fresh = cached is not None and time.monotonic() - cached[0] < JWKS_TTL
        if fresh and any(k.get("kid") == kid for k in cached[1]["keys"]):
            return cached[1]
        try:
            return self._fetch(url)
        except (requests.RequestException, ValueError) as exc:
            if cached is not None:  # the platform's JWKS is down: the keys we have still verify
                return cached[1]
            raise LaunchRefused("não foi possível obter as chaves da plataforma (LMS); tente de novo em instantes",
                                "the platform's keys could not be fetched; try again shortly",
                                f"JWKS {url}: {exc}") from None


# ---- login and launch ------------------------------------------------------------------------------
class Login(OIDCLogin):
    def get_redirect(self, url):
        return _Redirect(url)


class Launch(MessageLaunch):
    """pylti1p3's launch with our checks (module text)."""

    def __init__(self, request: FastAPIRequest, conf: ToolConf, store: LtiStore, platform_keys: PlatformKeys,
                 cookies: Cookies):
        storage = DatabaseStorage(store)
        session = SessionService(request)
        session.set_data_storage(storage)
        super().__init__(request, conf, session_service=session, cookie_service=cookies)
        self.store = store
        self.platform_keys = platform_keys

    def _get_request_param(self, key):
        return self._request.get_param(key)

    def validate_message(self):
        kind = self._get_jwt_body().get(CLAIM + "message_type")
        if kind not in MESSAGE_TYPES:
            raise LtiException(f"message type {kind!r} not accepted")
        return super().validate_message()

    def validate_nonce(self):
        nonce = self._get_jwt_body().get("nonce")
        if not nonce or not self._session_service.check_nonce(nonce):
            raise LaunchRefused("o pedido de entrada não veio do nosso login (nonce desconhecido)",
                                "the launch did not come from our login (unknown nonce)", "nonce")
        if not self.store.consume_nonce(nonce):
            raise LaunchRefused("este pedido de entrada já foi usado; abra a atividade de novo no Moodle",
                                "this launch was used already; open the activity again from the LMS", "replayed nonce")
        return self

    def get_public_key(self):
        kid = self._jwt.get("header", {}).get("kid")
        self._registration.set_key_set(self.platform_keys.key_set(self._registration.get_key_set_url(), kid))
        try:
            return super().get_public_key()
        except LtiException as exc:
            raise LaunchRefused("a assinatura do pedido usa uma chave que a plataforma não publica",
                                "the launch is signed with a key the platform does not publish", str(exc)) from None

    def validate_jwt_signature(self):
        public_key, alg = self.get_public_key()
        try:
            jwt.decode(self._get_id_token(), public_key, algorithms=[alg], audience=self._registration.get_client_id(),
                       leeway=LEEWAY, options={"require": ["iat", "exp", "aud", "iss"]})
        except jwt.ImmatureSignatureError as exc:
            raise LaunchRefused(f"o relógio do Moodle está adiantado mais de {LEEWAY} s em relação ao do laboratório;"
                                " peça ao administrador que acerte o relógio (NTP)",
                                f"the LMS's clock is more than {LEEWAY} s ahead of the lab's; ask the admin to set"
                                " the clocks (NTP)", str(exc)) from None
        except jwt.ExpiredSignatureError as exc:
            raise LaunchRefused("o pedido de entrada expirou (ou o relógio do Moodle está atrasado); abra a atividade"
                                " de novo", "the launch expired (or the LMS's clock is behind); open the activity again",
                                str(exc)) from None
        except jwt.InvalidAudienceError as exc:
            raise LaunchRefused("o pedido de entrada é para outra ferramenta (client id)",
                                "the launch is for another tool (client id)", str(exc)) from None
        except jwt.InvalidTokenError as exc:
            raise LaunchRefused("a assinatura do pedido de entrada não confere", "the launch's signature does not"
                                " verify", str(exc)) from None
        return self


def run_login(conf: ToolConf, store: LtiStore, request: FastAPIRequest, launch_url: str) -> tuple[str, Cookies]:
    """The platform's OIDC login request answered: the URL to redirect to, and the state cookie."""
    cookies = Cookies(request)
    session = SessionService(request)
    session.set_data_storage(DatabaseStorage(store))
    login = Login(request, conf, session_service=session, cookie_service=cookies)
    try:
        target = request.get_param("target_link_uri") or ""
        login.pass_params_to_launch({"target_link_uri": target})
        url = login.get_redirect_object(launch_url).get_redirect_url()
    except (LtiException, OIDCException) as exc:  # pylti1p3's "Could not find registration details" is an OIDCException
        raise LaunchRefused("esta plataforma (LMS) não está registrada no laboratório", "this platform (LMS) is not"
                            " registered with the lab", str(exc)) from None
    return url, cookies


def run_launch(conf: ToolConf, store: LtiStore, keys: PlatformKeys, request: FastAPIRequest) -> tuple[dict, Cookies]:
    """The launch validated: its claims (raises :class:`LaunchRefused`)."""
    cookies = Cookies(request)
    launch = Launch(request, conf, store, keys, cookies)
    launch.set_auto_validation(False)  # each check below once (pylti1p3 would run them all again on a read)
    try:
        launch.validate_state()
    except LtiException as exc:
        raise LaunchRefused("o navegador não devolveu o cookie do login (bloqueio de cookies de terceiros dentro do"
                            " Moodle): abra a atividade em nova janela", "the browser did not send back the login's"
                            " cookie (third-party cookies blocked inside the LMS): open the activity in a new window",
                            f"state: {exc}") from None
    steps = (  # each check with what it means to the person who reads the refusal
        (launch.validate_jwt_format, "o pedido de entrada não é um token LTI legível", "the launch is not a readable LTI token"),
        (launch.validate_nonce, "", ""),
        (launch.validate_registration, "o pedido de entrada é para outra ferramenta (client id) ou de uma plataforma não"
         " registrada", "the launch is for another tool (client id) or from a platform not registered"),
        (launch.validate_jwt_signature, "", ""),
        (launch.validate_deployment, "esta implantação (deployment id) da plataforma não está registrada no laboratório",
         "this deployment (deployment id) of the platform is not registered with the lab"),
        (launch.validate_message, "o tipo de mensagem LTI não é aceito (só lançamentos de recurso e seleção de"
         " conteúdo)", "the LTI message type is not accepted (resource link launches and deep linking only)"),
    )
    for step, pt, en in steps:
        try:
            step()
        except LaunchRefused:
            raise
        except LtiException as exc:
            raise LaunchRefused(pt or "o pedido de entrada do Moodle foi recusado", en or "the LMS's launch was refused",
                                str(exc)) from None
    return dict(launch._jwt["body"]), cookies


def is_instructor(claims: dict) -> bool:
    return any(r.endswith(INSTRUCTOR_ROLES) for r in claims.get(CLAIM + "roles", []))
