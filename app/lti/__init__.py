"""LTI 1.3: the lab as a tool the school's LMS (Moodle) launches, and that sends the grades back.

- :mod:`app.lti.config`: the platforms the lab trusts (``MAGLEV_LTI_PLATFORMS``, a TOML file);
- :mod:`app.lti.store`: what LTI keeps in the progress database (keys, nonces, users, links, grade outbox);
- :mod:`app.lti.keys`: the tool's RSA keys, published on ``/lti/jwks``;
- :mod:`app.lti.tool`: pylti1p3 behind our FastAPI adapter (login, launch, the checks it leaves open);
- :mod:`app.lti.grades`: scores to the line items (AGS), retried from the outbox;
- :mod:`app.routes.lti`: the routes ``/lti/login``, ``/lti/launch``, ``/lti/jwks``, ``/lti/config``.

:class:`LtiService` holds them for one app (``app.state.lti``; None when no platform is configured).
"""

from __future__ import annotations

from pathlib import Path

from app.lti.config import Platform, load_platforms
from app.lti.grades import GradeSync
from app.lti.keys import ToolKeys
from app.lti.store import LtiStore
from app.lti.tool import PlatformKeys, ToolConf


class LtiService:
    def __init__(self, engine, platforms: list[Platform], score_of):
        self.store = LtiStore(engine)
        self.keys = ToolKeys(self.store)
        self.conf = ToolConf(platforms, self.keys)
        self.platform_keys = PlatformKeys()
        self.grades = GradeSync(self.store, self.conf, self.keys, score_of)

    @property
    def platforms(self) -> list[Platform]:
        return self.conf.platforms

    def origins(self) -> list[str]:
        """The platforms' origins (scheme://host[:port]): the pages that may frame the lab."""
        from urllib.parse import urlsplit

        out = []
        for p in self.platforms:
            u = urlsplit(p.issuer)
            if f"{u.scheme}://{u.netloc}" not in out:
                out.append(f"{u.scheme}://{u.netloc}")
        return out


def make_service(engine, platforms_file: Path | None, score_of) -> LtiService | None:
    platforms = load_platforms(platforms_file)
    return LtiService(engine, platforms, score_of) if platforms else None


def worksheet_score(progress, settings, student_id: str, worksheet: str) -> tuple[float, float, bool] | None:
    """(points, the worksheet's points, waits for hand grading) of a student, as /instructor counts them: the
    best attempt of each question, a free-text one by its hand grade; None when the worksheet is gone."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, worksheet)
    if ws is None:
        return None
    questions = {(st.id, q.id): q for st in ws.header.steps for q in st.questions}
    total = sum(float(q.points) for q in questions.values())
    best: dict[tuple, float] = {}
    texts: dict[tuple, int | None] = {}  # a text question: the id of its latest answer
    for a in progress.answers_of(student_id, worksheet):
        k = (a["step"], a["question"])
        if k not in questions:
            continue
        if a["kind"] == "text":
            texts[k] = a["id"]
        else:
            best[k] = max(best.get(k, 0.0), float(a["points"] or 0.0))
    pending = False
    for (sid, ws_id, step, q), hg in progress.hand_grades_of(student_id, worksheet).items():
        k = (step, q)
        if k in questions:
            best[k] = float(hg["points"])
            if texts.get(k) not in (None, hg["answer_id"]):
                pending = True  # answered again after the grade
            texts.pop(k, None)
    pending = pending or bool(texts)
    return sum(best.values()), total, pending
