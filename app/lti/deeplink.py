"""LTI Deep Linking 2.0: the teacher picks the activity's worksheet inside Moodle's activity chooser.

Moodle's *Adicionar uma atividade → Ferramenta externa → Selecionar conteúdo* launches the tool with an
``LtiDeepLinkingRequest``: its ``deep_linking_settings`` claim says where to answer
(``deep_link_return_url``), what it takes (``accept_types``) and an opaque ``data`` to echo. An instructor
is shown the served worksheets (:func:`choices`); the pick goes back as an ``LtiDeepLinkingResponse``
signed by the tool's active key (:mod:`app.lti.keys`, the key ``/lti/jwks`` publishes): one
``ltiResourceLink`` whose custom parameter ``worksheet`` is what a student's launch opens, with a
``lineItem`` (the worksheet's title, its id, its points), so the teacher types neither the id nor the
maximum grade and the grade column cannot disagree with what the lab sends (``scoreMaximum``).

The pick is bound to its launch: the settings stay on the server (``lti_states``, :func:`offer`) and the
page's form carries only a random id, good for :data:`app.lti.store.STATE_TTL` (10 min) and once
(:func:`answer`: one INSERT in ``lti_nonces``, atomic across replicas like a launch's nonce). A pick
forged, stale or sent twice gets no signed answer, so nobody but the teacher who launched can place a
worksheet in that course. No cookie is needed: the page sits in Moodle's iframe, where the lab's
cookies are third-party.
"""

from __future__ import annotations

import html
import re
import secrets
import time
from dataclasses import dataclass
from urllib.parse import urlsplit

import jwt

from app.lti.tool import CLAIM, LaunchRefused

SETTINGS = "https://purl.imsglobal.org/spec/lti-dl/claim/deep_linking_settings"
CONTENT_ITEMS = "https://purl.imsglobal.org/spec/lti-dl/claim/content_items"
DATA = "https://purl.imsglobal.org/spec/lti-dl/claim/data"
REQUEST, RESPONSE = "LtiDeepLinkingRequest", "LtiDeepLinkingResponse"
RESOURCE_LINK = "ltiResourceLink"
RESPONSE_LIFE = 300  #: [s] the signed answer's life: the browser posts it to the LMS as the page loads
PICK_PREFIX = "deeplink-pick-"  #: its key in lti_states and lti_nonces (pylti1p3's own keys start "lti1p3-")
PICK_ID = re.compile(r"^[A-Za-z0-9_-]{32,64}$")  #: what :func:`offer` makes (a junk id never reaches the database)
ORIGIN = re.compile(r"^[A-Za-z0-9.-]+(:[0-9]{1,5})?$")  #: a host[:port] fit for the page's CSP form-action


class PickRefused(LaunchRefused):
    """A deep-linking launch or pick we refuse, one line in each language (:attr:`status`: the HTTP status)."""

    def __init__(self, pt: str, en: str, cause: str = "", status: int = 403):
        super().__init__(pt, en, cause)
        self.status = status


@dataclass(frozen=True)
class Choice:
    """A worksheet as the picker lists it and the content item names it."""

    id: str
    title_pt: str
    title_en: str
    points: float  #: every question's, as the grade counts them (app.lti.worksheet_score)
    summary_pt: str = ""
    summary_en: str = ""


def is_deep_link(claims: dict) -> bool:
    return claims.get(CLAIM + "message_type") == REQUEST


def points_of(ws) -> float:
    return float(sum(float(q.points) for st in ws.header.steps for q in st.questions))


def choices(settings) -> list[Choice]:
    """The worksheets a student's launch can open: the served ones (a file that fails to load, or a copy
    shadowed by another file of the same id, is not offered), by file name, as ``/api/worksheets`` lists
    them; ids are the worksheets' own, under which answers and grades are kept."""
    from app.labs import library

    lib = library(settings)
    out = []
    for ws in (lib.list() if lib is not None else []):
        h = ws.header
        out.append(Choice(ws.id, h.title.pt, h.title.en, points_of(ws),
                          h.summary.pt if h.summary else "", h.summary.en if h.summary else ""))
    return out


def _client_id(claims: dict) -> str:
    aud = claims["aud"]
    if isinstance(aud, list):  # several audiences: azp names ours (OIDC)
        return claims["azp"] if claims.get("azp") in aud else aud[0]
    return aud


def _return_origin(url: str) -> str:
    """The LMS's origin of ``deep_link_return_url`` (the answer page's CSP must let its form go there)."""
    u = urlsplit(url)
    if u.scheme not in ("http", "https") or not ORIGIN.match(u.netloc or ""):
        raise PickRefused("o endereço de retorno da seleção de conteúdo do Moodle não é válido",
                          "the LMS's deep-linking return URL is not valid", f"deep_link_return_url {url!r}", 400)
    return f"{u.scheme}://{u.netloc}"


def offer(store, settings, claims: dict) -> tuple[str, list[Choice]]:
    """A validated deep-linking launch of an instructor: its settings kept under a new pick id, and the
    worksheets to pick from. Only what the answer needs is kept (from the signed launch: the browser's form
    cannot change it); an answer the LMS could not take is refused now, before the teacher picks."""
    dl = claims.get(SETTINGS) or {}
    url = str(dl.get("deep_link_return_url") or "")
    _return_origin(url)
    if RESOURCE_LINK not in (dl.get("accept_types") or []):  # pylti1p3's validator checks it; said here in words
        raise PickRefused("esta seleção de conteúdo do Moodle não aceita links de atividade (ltiResourceLink)",
                          "this LMS content selection does not accept resource links (ltiResourceLink)",
                          f"accept_types {dl.get('accept_types')!r}", 400)
    kept = {"iss": claims["iss"], "client_id": _client_id(claims), "sub": str(claims.get("sub") or ""),
            "deployment_id": claims.get(CLAIM + "deployment_id"), "return_url": url}
    if "data" in dl:  # echoed as it came (the spec: present in the answer when it was in the request)
        kept["data"] = dl["data"]
    pick = secrets.token_urlsafe(32)
    store.put_state(PICK_PREFIX + pick, kept)
    return pick, choices(settings)


_UNKNOWN = ("esta escolha de roteiro não vale: não veio de uma seleção de conteúdo aberta agora no Moodle, ou"
            " passou de 10 minutos; clique de novo em “Selecionar conteúdo”",
            "this pick is not valid: it did not come from a content selection opened now in the LMS, or it is over"
            " 10 minutes old; click “Select content” again")
_USED = ("esta escolha de roteiro já foi enviada ao Moodle; para outra atividade, clique de novo em “Selecionar"
         " conteúdo”",
         "this pick was sent to the LMS already; for another activity, click “Select content” again")


def answer(store, keys, settings, pick: str, worksheet: str, base: str) -> tuple[str, str]:
    """The teacher's pick: (the LMS's return URL, the signed answer). The pick id is looked up, the worksheet
    checked, and only then the id consumed (a worksheet gone meanwhile leaves the teacher free to pick
    another); the consuming INSERT is the one statement two posts of one id cannot both pass."""
    from app.labs import get_worksheet

    kept = store.get_state(PICK_PREFIX + pick) if PICK_ID.match(pick or "") else None
    if kept is None:
        raise PickRefused(*_UNKNOWN, "unknown or expired pick id")
    if worksheet == CANCEL:  # the teacher went back without a pick: an answer with no item (LTI DL 1.3, 4.2)
        if not store.consume_nonce(PICK_PREFIX + pick):
            raise PickRefused(*_USED, "replayed pick id")
        return kept["return_url"], response_token(keys.active(), kept, None)
    ws = get_worksheet(settings, worksheet) if re.match(r"^[A-Za-z0-9_-]{1,64}$", worksheet or "") else None
    if ws is None:
        raise PickRefused("este roteiro não está (mais) no laboratório; escolha outro na lista",
                          "this worksheet is not (or no longer) in the lab; pick another from the list",
                          f"worksheet {worksheet!r}", 404)
    if not store.consume_nonce(PICK_PREFIX + pick):
        raise PickRefused(*_USED, "replayed pick id")
    h = ws.header
    choice = Choice(ws.id, h.title.pt, h.title.en, points_of(ws), h.summary.pt if h.summary else "")
    return kept["return_url"], response_token(keys.active(), kept, content_item(choice, base))


def _number(v: float) -> int | float:
    return int(v) if float(v).is_integer() else float(v)


def content_item(choice: Choice, base: str) -> dict:
    """One ``ltiResourceLink``: Moodle makes it the activity (``title``; ``text`` its description), launched at
    ``url`` with ``custom``; its ``lineItem`` the grade column (``label``, ``resourceId``, ``scoreMaximum``).
    In Portuguese: the class's language (the picker shows both)."""
    item = {"type": RESOURCE_LINK, "title": choice.title_pt, "url": base + "/lti/launch",
            "custom": {"worksheet": choice.id}}
    if choice.summary_pt:
        item["text"] = choice.summary_pt
    if choice.points > 0:  # AGS: scoreMaximum > 0; a worksheet worth nothing makes no grade column
        item["lineItem"] = {"label": choice.title_pt, "resourceId": choice.id, "scoreMaximum": _number(choice.points)}
    return item


CANCEL = "-cancel"  #: the picker's "Cancelar" (not a worksheet id: those start with a letter or digit)


def response_token(key, kept: dict, item: dict | None) -> str:
    """The ``LtiDeepLinkingResponse``, signed RS256 by the tool's active key (``kid`` in the header: the LMS
    finds it on ``/lti/jwks``); from the tool (``iss`` = our client id) to the platform (``aud`` = its issuer)."""
    now = int(time.time())
    claims = {"iss": kept["client_id"], "aud": kept["iss"], "iat": now, "exp": now + RESPONSE_LIFE,
              "nonce": secrets.token_urlsafe(24), CLAIM + "deployment_id": kept["deployment_id"],
              CLAIM + "message_type": RESPONSE, CLAIM + "version": "1.3.0",
              CONTENT_ITEMS: [item] if item is not None else []}
    if "data" in kept:
        claims[DATA] = kept["data"]
    return jwt.encode(claims, key.private_pem, algorithm="RS256", headers={"kid": key.kid})


def _pt_num(v: float) -> str:
    return f"{v:g}".replace(".", ",")


def picker_html(items: list[Choice], pick: str) -> str:
    """The instructor's page: each worksheet (title, id, points, summary) with its "Escolher / Pick" button,
    all in one form that carries the pick id (the settings stay on the server)."""
    rows = []
    for c in items:
        summary = (f"<br>{html.escape(c.summary_pt)} <small lang='en'>{html.escape(c.summary_en)}</small>"
                   if c.summary_pt else "")
        rows.append(f"<li class='dl-worksheet' data-id='{html.escape(c.id)}' style='margin-bottom:.9rem'>"
                    f"<b>{html.escape(c.title_pt)}</b> <small lang='en'>({html.escape(c.title_en)})</small><br>"
                    f"<small><code>{html.escape(c.id)}</code>"
                    f" · {_pt_num(c.points)} pontos / points</small>{summary}<br>"
                    f"<button type='submit' name='worksheet' value='{html.escape(c.id)}'>Escolher / Pick</button></li>")
    listing = "".join(rows) or "<li>nenhum roteiro na pasta de laboratórios / no worksheet in the labs folder</li>"
    return ("<h1>Escolha o roteiro da atividade</h1><p lang='en'>Pick the activity's worksheet.</p>"
            "<p>O Moodle cria a atividade com o roteiro escolhido e uma coluna de nota com o nome dele e, como nota"
            " máxima, a soma dos seus pontos. <span lang='en'>The LMS creates the activity with the worksheet picked"
            " and a grade column with its name and, as maximum, its points.</span></p>"
            f"<form method='post' action='/lti/deeplink'><input type='hidden' name='pick' value='{html.escape(pick)}'>"
            f"<ul class='dl-worksheets'>{listing}</ul><p><button type='submit' name='worksheet' value='{CANCEL}'"
            " class='secondary'>Cancelar: voltar ao Moodle sem escolher / Cancel</button></p></form>"
            "<p class='note'>Esta página vale 10 minutos e uma escolha. <span lang='en'>This page is good for 10"
            " minutes and one pick.</span></p>")


def return_html(return_url: str, token: str) -> str:
    """The answer as the spec has it: a form that posts ``JWT`` to the LMS's return URL by itself (a button
    without JavaScript)."""
    return (f"<p>Enviando o roteiro ao Moodle… <span lang='en'>(sending the worksheet to the LMS)</span></p>"
            f"<form id='dl-return' method='post' action='{html.escape(return_url)}'>"
            f"<input type='hidden' name='JWT' value='{html.escape(token)}'>"
            "<noscript><button type='submit'>Continuar / Continue</button></noscript></form>"
            "<script>document.getElementById('dl-return').submit();</script>")


def csp_for(return_url: str) -> str:
    """The lab's CSP with the LMS's origin in ``form-action``: with ``'self'`` alone a browser would not post
    the answer to Moodle (and Chromium checks form-action on the redirects after a post, too)."""
    from app.security import CSP

    return CSP.replace("form-action 'self'", f"form-action 'self' {_return_origin(return_url)}")
