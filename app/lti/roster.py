"""A course's roster from the LMS (LTI Names and Role Provisioning Services 2.0): "sincronizar turma".

The instructor's launch gives the course's ``context_memberships_url``; :func:`sync` asks it with an access
token of the NRPS scope (the one :class:`app.lti.grades.AccessTokens` caches for grades, another scope) and
follows the ``Link: <...>; rel="next"`` pages until the last, so a class of 200 arrives whole from an LMS
that pages by 50. Every enrolled person is kept with their name, e-mail and roles, also those who never
opened the lab (they have no student id yet; :meth:`app.lti.store.LtiStore.members_of` says so); members
the LMS marks ``Deleted`` are dropped.

What the LMS lists is its choice: Moodle lists a course's enrolled users, but it shares names and e-mails
only when the tool's privacy settings say so ("Compartilhar nome/e-mail do usuário com a ferramenta:
Sempre"), and a student whose enrolment is suspended comes as ``Inactive`` (docs/lms.md).
"""

from __future__ import annotations

import requests

from app.lti.tool import HTTP_TIMEOUT

NRPS_SCOPE = "https://purl.imsglobal.org/spec/lti-nrps/scope/contextmembership.readonly"
NRPS_TYPE = "application/vnd.ims.lti-nrps.v2.membershipcontainer+json"
MAX_PAGES = 200  #: a loop guard: 200 pages of Moodle's default 50 are 10 000 members
LEARNER = "membership#Learner"


class RosterError(Exception):
    """The roster could not be read: :attr:`pt` / :attr:`en`, one line each."""

    def __init__(self, pt: str, en: str):
        super().__init__(en)
        self.pt, self.en = pt, en


def sync(store, tokens, http: requests.Session, platform, cid: int) -> list[dict]:
    """Read the roster of course ``cid`` from its LMS and keep it; returns the members kept."""
    ctx = store.context(cid)
    if ctx is None or not ctx.get("roster_url"):
        raise RosterError("o Moodle não informou a lista da turma desta atividade (serviço de nomes e papéis"
                          " desligado na ferramenta)", "the LMS gave no roster for this activity (Names and Roles"
                          " service off in the tool's settings)")
    url, got, pages = ctx["roster_url"], [], 0
    scopes = (NRPS_SCOPE,)
    while url and pages < MAX_PAGES:
        pages += 1
        try:
            resp = _get(http, tokens, platform, scopes, url)
        except requests.RequestException as exc:
            raise RosterError(f"o Moodle não respondeu à lista da turma ({type(exc).__name__}); tente de novo",
                              f"the LMS did not answer the roster request ({exc})") from None
        if resp.status_code in (401, 403):
            raise RosterError("o Moodle recusou a lista da turma: ative \"Serviços de nomes e papéis\" na"
                              " configuração da ferramenta", "the LMS refused the roster: turn on Names and Role"
                              f" Provisioning in the tool's settings (HTTP {resp.status_code})")
        if resp.status_code >= 400:
            raise RosterError(f"o Moodle respondeu {resp.status_code} à lista da turma; tente de novo",
                              f"the LMS answered {resp.status_code} to the roster request")
        doc = resp.json()
        for m in doc.get("members", []):
            if m.get("status") == "Deleted" or not m.get("user_id"):
                continue
            name = m.get("name") or " ".join(x for x in (m.get("given_name"), m.get("family_name")) if x)
            got.append({"sub": str(m["user_id"]), "name": (name or None), "email": m.get("email"),
                        "roles": " ".join(m.get("roles", [])), "status": m.get("status", "Active")})
        url = resp.links.get("next", {}).get("url")
    seen, rows = set(), []
    for r in got:  # one row per person (a page boundary moved by an enrolment during the sync repeats one)
        if r["sub"] not in seen:
            seen.add(r["sub"])
            rows.append(r)
    store.put_members(cid, rows)
    return store.members_of(cid)


def _get(http, tokens, platform, scopes, url):
    for again in (False, True):
        token = tokens.get(platform, scopes)
        resp = http.get(url, timeout=HTTP_TIMEOUT, headers={"Authorization": f"Bearer {token}", "Accept": NRPS_TYPE})
        if resp.status_code == 401 and not again:  # a token revoked or expired early: one new one
            tokens.forget(platform, scopes)
            continue
        return resp
    return resp


def is_learner(member: dict) -> bool:
    return any(r.endswith(LEARNER) for r in (member.get("roles") or "").split())
