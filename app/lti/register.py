"""LTI Dynamic Registration 1.0 (IMS): Moodle's "Add LTI Advantage" with the lab's URL registers the lab by itself.

The flow (the spec's section 3; Moodle 4.x ``mod/lti/startltiadvregistration.php``, ``openid-registration.php``):

1. an instructor logged in on the lab makes a registration URL on ``/lti/config``, ``<base>/lti/register?key=...``
   (:func:`new_registration_url`: a random key, kept hashed, good for one hour and once);
2. the Moodle admin pastes it in "Tool URL" and presses "Add LTI Advantage"; Moodle opens it in a frame of its
   admin page with ``openid_configuration`` (the URL of its OpenID configuration) and ``registration_token`` (a
   JWT of an hour) added to the query;
3. :func:`register` consumes the key first (one DELETE: :meth:`app.lti.store.LtiStore.consume_register_key`).
   Without a key made on the lab nothing is fetched and nothing registered: whoever finds the lab's address
   cannot make it trust their LMS, nor make it fetch URLs of their choice;
4. it fetches the configuration and checks that its ``issuer`` has the configuration URL's origin (the spec's
   "issuer and OpenID configuration URL match": else a configuration served by one site could name another
   site's issuer, and its launches would pass as that site's);
5. it POSTs the lab's client registration (:func:`client_registration`) to ``registration_endpoint``, the token
   as Bearer;
6. it keeps the answer's client id and deployment id with the configuration's URLs (``lti_registrations``),
   trusts the platform at once (:meth:`app.lti.LtiService.add_registration`) and the route answers a page that
   posts ``{subject: 'org.imsglobal.lti.close'}`` to Moodle, which closes its frame.

Moodle leaves a tool registered so "Pending" until the admin activates it (docs/lms.md, "Registro dinâmico").
Every failure is a :class:`RegistrationRefused`: one line in pt and en for the admin, the cause for the log.
"""

from __future__ import annotations

import json
import logging
import re
import secrets
from dataclasses import dataclass
from urllib.parse import urlsplit

import requests
import sqlalchemy as sa

from app.lti.config import Platform
from app.lti.tool import HTTP_TIMEOUT, USER_AGENT

log = logging.getLogger("maglev.lti")

TOOL_CONF = "https://purl.imsglobal.org/spec/lti-tool-configuration"
PLATFORM_CONF = "https://purl.imsglobal.org/spec/lti-platform-configuration"
SCOPES = (  # what the lab asks of the platform: grades (AGS) and the course's roster (NRPS)
    "https://purl.imsglobal.org/spec/lti-ags/scope/lineitem",
    "https://purl.imsglobal.org/spec/lti-ags/scope/score",
    "https://purl.imsglobal.org/spec/lti-ags/scope/result.readonly",
    "https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly",
)
CLAIMS = ("iss", "sub", "name", "given_name", "family_name", "email")  # Moodle then shares name and e-mail "Always"
MAX_DOCUMENT = 256 * 1024  #: [bytes] a platform's configuration or registration answer, at most
CLOSE_MESSAGE = "org.imsglobal.lti.close"  #: the spec's message: the platform closes its frame or window


class RegistrationRefused(Exception):
    """A registration that did not happen: :attr:`pt` and :attr:`en` say why in one line (shown to the Moodle
    admin), :attr:`cause` is for the log, :attr:`status` the page's HTTP status."""

    def __init__(self, pt: str, en: str, cause: str = "", status: int = 400):
        super().__init__(en)
        self.pt, self.en, self.cause, self.status = pt, en, cause, status


@dataclass(frozen=True)
class Registered:
    platform: Platform  #: the platform in use for the (issuer, client id): the file's when the file names it
    deployment_id: str
    from_file: bool  #: the platforms file names this client id too: its values are used, not the registration's


def new_registration_url(store, base: str) -> tuple[str, float]:
    """A registration URL (``<base>/lti/register?key=<random>``) and when it expires. The key (192 bits) is kept
    hashed only, and never logged: the URL is shown once, to the instructor who asked for it."""
    key = secrets.token_urlsafe(24)
    expires = store.add_register_key(key)
    log.info("LTI: a dynamic registration URL was made (one use, valid 1 h)")
    return f"{base}/lti/register?key={key}", expires


def client_registration(base: str) -> dict:
    """What the lab asks the platform to register (OpenID Connect Dynamic Client Registration with the LTI
    tool configuration claim), with the same URLs ``/lti/config`` shows for a registration by hand."""
    launch = base + "/lti/launch"
    return {
        "application_type": "web",
        "response_types": ["id_token"],
        "grant_types": ["implicit", "client_credentials"],
        "initiate_login_uri": base + "/lti/login",
        "redirect_uris": [launch],
        "client_name": "Maglev Lab",
        "jwks_uri": base + "/lti/jwks",
        "token_endpoint_auth_method": "private_key_jwt",
        "scope": " ".join(SCOPES),
        TOOL_CONF: {
            "domain": urlsplit(base).netloc,
            "description": "Laboratório virtual de controle digital de levitação magnética / virtual lab of digital"
                           " control of magnetic levitation",
            "target_link_uri": launch,
            "custom_parameters": {},  # each activity gives its own worksheet=<id> (docs/lms.md)
            "claims": list(CLAIMS),
            # both land on /lti/launch, which tells them apart (app.lti.tool.MESSAGE_TYPES). Listing deep linking
            # turns Moodle's "Selecionar conteúdo" on (the teacher picks the worksheet: app/lti/deeplink.py);
            # "ContentArea" is the placement Moodle's own configuration names for it
            "messages": [{"type": "LtiResourceLinkRequest", "target_link_uri": launch, "label": "Maglev Lab"},
                         {"type": "LtiDeepLinkingRequest", "target_link_uri": launch, "label": "Maglev Lab",
                          "placements": ["ContentArea"]}],
        },
    }


def register(svc, base: str, params: dict, http: requests.Session | None = None) -> Registered:
    """The registration Moodle's frame asked for (``params``: the query of ``/lti/register``). Raises
    :class:`RegistrationRefused`; stores nothing unless the platform took the registration."""
    try:
        svc.store.ensure_tables()
        fresh = svc.store.consume_register_key(str(params.get("key") or ""))
    except sa.exc.SQLAlchemyError as exc:
        raise RegistrationRefused("o banco de dados do laboratório está fora do ar; tente de novo em instantes",
                                  "the lab's database is away; try again shortly", str(exc)[:300], 503) from None
    if not fresh:
        raise RegistrationRefused("endereço de registro inválido, já usado ou expirado: gere outro em /lti/config",
                                  "invalid, used or expired registration URL: make another one on /lti/config",
                                  "registration key refused", 403)
    conf_url = str(params.get("openid_configuration") or "")
    if _origin(conf_url) is None:
        raise RegistrationRefused("falta o endereço da configuração da plataforma (openid_configuration): abra este"
                                  " endereço pelo botão \"Adicionar LTI Advantage\" do Moodle",
                                  "the platform's configuration URL (openid_configuration) is missing: open this URL"
                                  " with Moodle's \"Add LTI Advantage\" button", "no openid_configuration")
    token = str(params.get("registration_token") or "")
    own = http is None
    http = http or requests.Session()
    http.headers["User-Agent"] = USER_AGENT
    try:
        conf = platform_configuration(http, conf_url)
        answer = _post_registration(http, conf["registration_endpoint"], token, client_registration(base))
    finally:
        if own:
            http.close()
    client_id = answer.get("client_id")
    tool = answer.get(TOOL_CONF) if isinstance(answer.get(TOOL_CONF), dict) else {}
    deployment = tool.get("deployment_id")
    if not isinstance(client_id, (str, int)) or str(client_id) == "":
        raise RegistrationRefused("a plataforma aceitou o registro mas não deu o ID do cliente (client_id)",
                                  "the platform took the registration but gave no client_id",
                                  f"answer without client_id: {sorted(answer)}", 502)
    if not isinstance(deployment, (str, int)) or str(deployment) == "":
        # Moodle always gives it (the tool's id); without it no launch would pass the deployment check
        raise RegistrationRefused(f"a plataforma registrou o laboratório (ID do cliente {client_id}) mas não deu o ID"
                                  " de implantação (deployment_id): escreva-o no arquivo MAGLEV_LTI_PLATFORMS",
                                  f"the platform registered the lab (client id {client_id}) but gave no deployment_id:"
                                  " write it in the MAGLEV_LTI_PLATFORMS file", "answer without deployment_id", 502)
    issuer = conf["issuer"]
    family = (conf.get(PLATFORM_CONF) or {}).get("product_family_code") if isinstance(conf.get(PLATFORM_CONF),
                                                                                        dict) else None
    host = urlsplit(issuer).netloc
    try:
        platform = svc.add_registration(
            issuer=issuer, client_id=str(client_id), name=f"{host} ({family})" if family else host,
            auth_login_url=conf["authorization_endpoint"], auth_token_url=conf["token_endpoint"],
            key_set_url=conf["jwks_uri"], auth_audience=str(conf.get("authorization_server") or ""),
            deployment_id=str(deployment), openid_configuration=conf_url)
    except sa.exc.SQLAlchemyError as exc:  # the platform has the tool; the lab could not keep it
        raise RegistrationRefused(f"a plataforma registrou o laboratório (ID do cliente {client_id}, implantação"
                                  f" {deployment}) mas o banco de dados do laboratório não o guardou: apague a"
                                  " ferramenta no Moodle e registre de novo", f"the platform registered the lab"
                                  f" (client id {client_id}, deployment {deployment}) but the lab's database did not"
                                  " keep it: delete the tool in Moodle and register again", str(exc)[:300], 503) from None
    from_file = svc.conf.from_file(platform)
    log.warning("LTI: platform %s registered by dynamic registration (client id %s, deployment %s)%s", issuer,
                client_id, deployment, "; the platforms file names it too: its values are used" if from_file else "")
    return Registered(platform, str(deployment), from_file)


def platform_configuration(http: requests.Session, url: str) -> dict:
    """The platform's OpenID configuration at ``url``, checked: its issuer on the URL's origin, the endpoints the
    lab needs as http(s) URLs."""
    try:
        resp = http.get(url, timeout=HTTP_TIMEOUT, headers={"Accept": "application/json"}, stream=True)
        body = _read(resp)
    except requests.RequestException as exc:
        raise RegistrationRefused("não foi possível ler a configuração da plataforma (rede, endereço ou certificado)",
                                  "the platform's configuration could not be read (network, address or"
                                  " certificate)", f"GET {url}: {exc}", 502) from None
    if resp.status_code != 200:
        raise RegistrationRefused(f"a plataforma respondeu {resp.status_code} ao pedido da sua configuração",
                                  f"the platform answered {resp.status_code} to the request of its configuration",
                                  f"GET {url}: {resp.status_code} {_snippet(body)}", 502)
    conf = _json_object(body)
    if conf is None:
        raise RegistrationRefused("a configuração da plataforma não é um JSON legível", "the platform's configuration"
                                  " is not readable JSON", f"GET {url}: {_snippet(body)}", 502)
    issuer = conf.get("issuer")
    if not isinstance(issuer, str) or _origin(issuer) is None:
        raise RegistrationRefused("a configuração da plataforma não diz o seu emissor (issuer)", "the platform's"
                                  " configuration has no issuer", f"issuer = {issuer!r}", 502)
    if _origin(issuer) != _origin(url):
        raise RegistrationRefused(f"o emissor da plataforma ({_origin(issuer)}) não é o site da sua configuração"
                                  f" ({_origin(url)}): registro recusado", f"the platform's issuer ({_origin(issuer)})"
                                  f" is not the site of its configuration ({_origin(url)}): registration refused",
                                  f"issuer {issuer} vs openid_configuration {url}", 400)
    missing = [k for k in ("registration_endpoint", "authorization_endpoint", "token_endpoint", "jwks_uri")
               if not isinstance(conf.get(k), str) or _origin(conf[k]) is None]
    if missing:
        raise RegistrationRefused(f"a configuração da plataforma não tem {', '.join(missing)}", "the platform's"
                                  f" configuration lacks {', '.join(missing)}", f"missing {missing}", 502)
    return conf


def _post_registration(http: requests.Session, endpoint: str, token: str, body: dict) -> dict:
    headers = {"Content-Type": "application/json", "Accept": "application/json"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    try:  # no redirect followed: the registration token goes to the endpoint the configuration named, only
        resp = http.post(endpoint, data=json.dumps(body).encode(), headers=headers, timeout=HTTP_TIMEOUT,
                         allow_redirects=False, stream=True)
        text = _read(resp)
    except requests.RequestException as exc:
        raise RegistrationRefused("não foi possível enviar o registro à plataforma (rede)", "the registration could"
                                  " not be sent to the platform (network)", f"POST {endpoint}: {exc}", 502) from None
    if not 200 <= resp.status_code < 300:
        said = _snippet(text, 160)
        raise RegistrationRefused(f"a plataforma recusou o registro (HTTP {resp.status_code}{': ' + said if said else ''})"
                                  "; gere um novo endereço em /lti/config e tente de novo",
                                  f"the platform refused the registration (HTTP {resp.status_code}"
                                  f"{': ' + said if said else ''}); make a new URL on /lti/config and try again",
                                  f"POST {endpoint}: {resp.status_code} {_snippet(text)}", 502)
    answer = _json_object(text)
    if answer is None:
        raise RegistrationRefused("a resposta da plataforma ao registro não é um JSON legível", "the platform's answer"
                                  " to the registration is not readable JSON", f"POST {endpoint}: {_snippet(text)}",
                                  502)
    return answer


def _read(resp: requests.Response) -> bytes:
    """The body, at most :data:`MAX_DOCUMENT` bytes (a configuration is a few KB; a huge answer is no platform's)."""
    body = resp.raw.read(MAX_DOCUMENT + 1, decode_content=True)
    resp.close()
    if len(body) > MAX_DOCUMENT:
        raise requests.RequestException(f"answer over {MAX_DOCUMENT} bytes")
    return body


def _json_object(body: bytes) -> dict | None:
    try:
        doc = json.loads(body.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _snippet(body: bytes, n: int = 300) -> str:
    return " ".join(body.decode("utf-8", "replace").split())[:n]


def _origin(url: str) -> str | None:
    """``scheme://host[:port]`` of an http(s) URL, the default port left out (``https://m:443`` is
    ``https://m``), else None."""
    try:
        u = urlsplit(url)
        port = u.port
    except ValueError:
        return None
    if u.scheme not in ("http", "https") or not u.hostname:
        return None
    host = u.hostname.lower()
    host = f"[{host}]" if ":" in host else host
    default = {"http": 80, "https": 443}[u.scheme]
    return f"{u.scheme}://{host}" + (f":{port}" if port and port != default else "")


def frame_origin(params: dict) -> str | None:
    """The origin that may frame ``/lti/register``'s answer: the configuration URL's (Moodle shows the page in its
    admin page). Unchecked on a refusal, which does nothing a framing site could misuse."""
    return _origin(str(params.get("openid_configuration") or ""))


# ---- the access log ----------------------------------------------------------------------------------
_SECRETS = re.compile(r"(?<=[?&])(key|registration_token)=[^&\s]*")


class _HideKeys(logging.Filter):
    """uvicorn's access log line of ``/lti/register`` with the one-time key and Moodle's registration token
    replaced by ``***``: a log is read by more people than the lab's admin."""

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if isinstance(args, tuple) and len(args) >= 3 and isinstance(args[2], str) and "/lti/register" in args[2]:
            record.args = (*args[:2], _SECRETS.sub(r"\1=***", args[2]), *args[3:])
        return True


def hide_keys_in_access_log() -> None:
    """Install :class:`_HideKeys` on ``uvicorn.access`` (once; uvicorn's logging config keeps a logger's filters)."""
    logger = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, _HideKeys) for f in logger.filters):
        logger.addFilter(_HideKeys())
