"""LTI 1.3: the lab as a tool the school's LMS (Moodle) launches, and that sends the grades back.

- :mod:`app.lti.config`: the platforms the lab trusts (``MAGLEV_LTI_PLATFORMS``, a TOML file);
- :mod:`app.lti.register`: LTI Dynamic Registration (Moodle's "Add LTI Advantage" with the lab's URL), the
  other way a platform comes: kept in the database (``lti_registrations``);
- :mod:`app.lti.store`: what LTI keeps in the progress database (keys, nonces, users, links, grade outbox);
- :mod:`app.lti.keys`: the tool's RSA keys, published on ``/lti/jwks``;
- :mod:`app.lti.tool`: pylti1p3 behind our FastAPI adapter (login, launch, the checks it leaves open);
- :mod:`app.lti.grades`: scores to the line items (AGS), retried from the outbox;
- :mod:`app.lti.deeplink`: Deep Linking, the teacher picks a worksheet in Moodle's activity chooser;
- :mod:`app.routes.lti`: the routes ``/lti/login``, ``/lti/launch``, ``/lti/jwks``, ``/lti/config``,
  ``/lti/register``.

:class:`LtiService` holds them for one app (``app.state.lti``). It exists on every lab, also one without a
platforms file: dynamic registration is how a school without one starts. "No LTI" is a service without
platforms (``not svc.platforms``).
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path

from app.lti.config import Platform, load_platforms
from app.lti.grades import GradeSync
from app.lti.keys import ToolKeys
from app.lti.store import LtiStore
from app.lti.tool import PlatformKeys, ToolConf


log = logging.getLogger("maglev.lti")


class LtiService:
    """The LTI parts of one app. ``platforms``: the file's; the stored registrations are read here and again
    when a launch names one this process does not know (:class:`app.lti.tool.ToolConf`).

    Without a platforms file the database may be away at start (the progress store queues answers then): the
    service starts anyway and reads the registrations once it is back. With a file it must be there, as
    before (the file's platforms need the tables at once)."""

    def __init__(self, engine, platforms: list[Platform], score_of):
        import sqlalchemy as sa

        from app.progress import is_unavailable

        self.store = LtiStore(engine, lazy=True)
        #: called with no arguments after the platforms changed (a registration): app.main updates the origins
        #: allowed to frame the lab
        self.listeners: list = []
        self._running = False
        self._starting = threading.Lock()  # two registrations at once start one grades thread
        self.keys = ToolKeys(self.store)
        self.conf = ToolConf(platforms, self.keys, load_stored=self._stored_platforms, on_change=self._changed)
        self.platform_keys = PlatformKeys()
        self.grades = GradeSync(self.store, self.conf, self.keys, score_of)
        try:
            self.conf.reload()  # the tables made, the stored registrations read
        except sa.exc.SQLAlchemyError as exc:
            if platforms or not is_unavailable(exc):
                raise
            # a launch's lookup reads them once the database is back (ToolConf.platform)
            log.warning("LTI: the database is away at start (%s); stored registrations are read when it is back",
                        str(exc).splitlines()[0][:200])

    def _stored_platforms(self) -> list[Platform]:
        self.store.ensure_tables()
        return [platform_of(r) for r in self.store.registrations()]

    @property
    def platforms(self) -> list[Platform]:
        return self.conf.platforms

    def start(self) -> None:
        """The app started: the grades thread runs once there is a platform (none polls the outbox of a lab
        without LTI)."""
        with self._starting:
            self._running = True
            if self.platforms:
                self.grades.start()

    def stop(self) -> None:
        self._running = False
        self.grades.stop()

    def _changed(self) -> None:
        with self._starting:
            if self._running and self.platforms:
                self.grades.start()  # the first platform of a lab that had none
        for fn in self.listeners:
            try:
                fn()
            except Exception:  # noqa: BLE001 - a listener's failure never undoes the registration
                log.exception("LTI platforms listener")

    def add_registration(self, **fields) -> Platform:
        """A platform's dynamic registration stored (:meth:`app.lti.store.LtiStore.put_registration`) and trusted
        at once in this process; returns the platform in use for its (issuer, client id)."""
        self.store.ensure_tables()
        return self.conf.add(platform_of(self.store.put_registration(**fields)))

    def origins(self) -> list[str]:
        """The platforms' origins (scheme://host[:port]): the pages that may frame the lab."""
        from urllib.parse import urlsplit

        out = []
        for p in self.platforms:
            u = urlsplit(p.issuer)
            if f"{u.scheme}://{u.netloc}" not in out:
                out.append(f"{u.scheme}://{u.netloc}")
        return out


def platform_of(row: dict) -> Platform:
    """A stored registration (``lti_registrations``) as the platforms of the file are."""
    return Platform(issuer=row["issuer"], client_id=row["client_id"], auth_login_url=row["auth_login_url"],
                    auth_token_url=row["auth_token_url"], key_set_url=row["key_set_url"],
                    deployment_ids=tuple(str(d) for d in row["deployment_ids"]), name=row.get("name") or "",
                    auth_audience=row.get("auth_audience") or "", extra={"source": "dynamic"})


def make_service(engine, platforms_file: Path | None, score_of) -> LtiService:
    """The LTI service of an app: always one (without a file it has the stored registrations, maybe none, and
    ``/lti/register`` can add the first)."""
    return LtiService(engine, load_platforms(platforms_file), score_of)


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
