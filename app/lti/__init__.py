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
    """(points, the worksheet's points, waits for hand grading) of a student, as /instructor counts them
    (:meth:`app.progress.ProgressStore.worksheet_score`); None when the worksheet is gone."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, worksheet)
    if ws is None:
        return None
    points = {(st.id, q.id): float(q.points) for st in ws.header.steps for q in st.questions}
    got, pending = progress.worksheet_score(student_id, worksheet, points)
    return got, sum(points.values()), pending
