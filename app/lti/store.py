"""What LTI 1.3 keeps, in the progress database (SQLite or PostgreSQL, SQLAlchemy Core like app/progress.py).

- ``lti_keys``: the tool's RSA keys. One is active (it signs our messages); a retired key stays in
  ``/lti/jwks`` for :data:`RETIRED_KEPT` seconds, so a platform that cached it still verifies.
- ``lti_nonces``: a launch's nonce, consumed in one statement (an INSERT on a primary key): a replayed
  launch POST fails, in one process or many.
- ``lti_states``: the OIDC login's state and nonce, until its launch (or :data:`STATE_TTL`).
- ``lti_users``: a platform's user (issuer, client id, ``sub``) to our student id, with name and e-mail.
- ``lti_links``: per student and worksheet, the launch's context, line item and roster URL (where the
  grade goes).
- ``lti_outbox``: scores to send, one row per (student, worksheet) holding the newest; sent in order of
  their timestamps, retried with back-off, never lost (a row leaves only once the platform said 2xx).

Registrations (a platform's issuer, client id, URLs, deployments) are read from a TOML file
(``MAGLEV_LTI_PLATFORMS``, :mod:`app.lti.config`), not kept here: an admin edits one file.
"""

from __future__ import annotations

import json
import time

import sqlalchemy as sa

STATE_TTL = 600.0  #: [s] an OIDC login must come back as a launch within this
NONCE_TTL = 7200.0  #: [s] a nonce is remembered this long (the id_token's own life is minutes)
RETIRED_KEPT = 7 * 86400.0  #: [s] a retired key is still published this long

metadata = sa.MetaData()

keys = sa.Table(
    "lti_keys", metadata,
    sa.Column("kid", sa.String(64), primary_key=True),
    sa.Column("private_pem", sa.Text, nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("retired_at", sa.Float, nullable=True),
)

nonces = sa.Table(
    "lti_nonces", metadata,
    sa.Column("nonce", sa.String(255), primary_key=True),
    sa.Column("expires_at", sa.Float, nullable=False, index=True),
)

states = sa.Table(
    "lti_states", metadata,
    sa.Column("state", sa.String(255), primary_key=True),
    sa.Column("data", sa.Text, nullable=False),
    sa.Column("expires_at", sa.Float, nullable=False, index=True),
)

users = sa.Table(
    "lti_users", metadata,
    sa.Column("issuer", sa.String(255), primary_key=True),
    sa.Column("client_id", sa.String(255), primary_key=True),
    sa.Column("sub", sa.String(255), primary_key=True),
    sa.Column("student_id", sa.String(64), nullable=False, unique=True),
    sa.Column("name", sa.String(255), nullable=True),
    sa.Column("email", sa.String(255), nullable=True),
    sa.Column("updated_at", sa.Float, nullable=False),
)

links = sa.Table(
    "lti_links", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("worksheet", sa.String(120), primary_key=True),
    sa.Column("issuer", sa.String(255), nullable=False),
    sa.Column("client_id", sa.String(255), nullable=False),
    sa.Column("context_id", sa.String(255), nullable=True),
    sa.Column("lineitem", sa.Text, nullable=True),
    sa.Column("scopes", sa.Text, nullable=True),
    sa.Column("roster_url", sa.Text, nullable=True),
    sa.Column("updated_at", sa.Float, nullable=False),
)

outbox = sa.Table(
    "lti_outbox", metadata,
    sa.Column("student_id", sa.String(64), primary_key=True),
    sa.Column("worksheet", sa.String(120), primary_key=True),
    sa.Column("score", sa.Text, nullable=False),  # the JSON body of the score, timestamp included
    sa.Column("queued_at", sa.Float, nullable=False),
    sa.Column("attempts", sa.Integer, nullable=False, default=0),
    sa.Column("next_try", sa.Float, nullable=False),
    sa.Column("last_error", sa.Text, nullable=True),
    sa.Column("sent_at", sa.Float, nullable=True),  # None: waiting; else when the platform took it
    sa.Column("sent_score", sa.Text, nullable=True),  # the body the platform took last
)


class LtiStore:
    """The LTI tables on an engine (the progress store's); every method one short transaction."""

    def __init__(self, engine: sa.Engine):
        self.engine = engine
        with engine.begin() as c:
            metadata.create_all(c)

    # -- keys ----------------------------------------------------------------------------------
    def keys(self) -> list[dict]:
        with self.engine.begin() as c:
            rows = c.execute(sa.select(keys).order_by(keys.c.created_at)).mappings().all()
        return [dict(r) for r in rows]

    def add_key(self, kid: str, private_pem: str, retire_others: bool) -> None:
        now = time.time()
        with self.engine.begin() as c:
            if retire_others:
                c.execute(keys.update().where(keys.c.retired_at.is_(None)).values(retired_at=now))
            c.execute(keys.insert().values(kid=kid, private_pem=private_pem, created_at=now, retired_at=None))

    # -- login state and nonces ------------------------------------------------------------------
    def put_state(self, state: str, data: dict) -> None:
        now = time.time()
        with self.engine.begin() as c:
            c.execute(states.delete().where(states.c.expires_at < now))
            c.execute(states.insert().values(state=state, data=json.dumps(data), expires_at=now + STATE_TTL))

    def get_state(self, state: str) -> dict | None:
        with self.engine.begin() as c:
            row = c.execute(sa.select(states.c.data, states.c.expires_at).where(states.c.state == state)).first()
        if row is None or row.expires_at < time.time():
            return None
        return json.loads(row.data)

    def consume_nonce(self, nonce: str) -> bool:
        """True the first time ``nonce`` is seen (one INSERT on its primary key: atomic across replicas)."""
        now = time.time()
        try:
            with self.engine.begin() as c:
                c.execute(nonces.delete().where(nonces.c.expires_at < now))
                c.execute(nonces.insert().values(nonce=nonce, expires_at=now + NONCE_TTL))
            return True
        except sa.exc.IntegrityError:
            return False

    # -- users and links ---------------------------------------------------------------------------
    def student_of(self, issuer: str, client_id: str, sub: str) -> str | None:
        with self.engine.begin() as c:
            return c.execute(sa.select(users.c.student_id).where(
                users.c.issuer == issuer, users.c.client_id == client_id, users.c.sub == sub)).scalar()

    def put_user(self, issuer: str, client_id: str, sub: str, student_id: str, name: str | None,
                 email: str | None) -> str:
        """The student id of this platform user: the one stored, else ``student_id`` (stored now)."""
        now = time.time()
        with self.engine.begin() as c:
            have = c.execute(sa.select(users.c.student_id).where(
                users.c.issuer == issuer, users.c.client_id == client_id, users.c.sub == sub)).scalar()
            if have is not None:
                c.execute(users.update().where(users.c.student_id == have).values(name=name, email=email,
                                                                                  updated_at=now))
                return have
            c.execute(users.insert().values(issuer=issuer, client_id=client_id, sub=sub, student_id=student_id,
                                            name=name, email=email, updated_at=now))
            return student_id

    def user_of_student(self, student_id: str) -> dict | None:
        with self.engine.begin() as c:
            row = c.execute(sa.select(users).where(users.c.student_id == student_id)).mappings().first()
        return dict(row) if row else None

    def put_link(self, student_id: str, worksheet: str, **fields) -> None:
        now = time.time()
        with self.engine.begin() as c:
            done = c.execute(links.update().where(links.c.student_id == student_id, links.c.worksheet == worksheet)
                             .values(updated_at=now, **fields)).rowcount
            if not done:
                c.execute(links.insert().values(student_id=student_id, worksheet=worksheet, updated_at=now, **fields))

    def link(self, student_id: str, worksheet: str) -> dict | None:
        with self.engine.begin() as c:
            row = c.execute(sa.select(links).where(links.c.student_id == student_id,
                                                   links.c.worksheet == worksheet)).mappings().first()
        return dict(row) if row else None

    # -- the grade outbox --------------------------------------------------------------------------
    def queue_score(self, student_id: str, worksheet: str, score: dict) -> None:
        """The newest score of (student, worksheet) waits to be sent (an older one waiting is replaced)."""
        now = time.time()
        body = json.dumps(score, sort_keys=True)
        with self.engine.begin() as c:
            done = c.execute(outbox.update().where(outbox.c.student_id == student_id, outbox.c.worksheet == worksheet)
                             .values(score=body, queued_at=now, next_try=now, sent_at=None, attempts=0,
                                     last_error=None)).rowcount
            if not done:
                c.execute(outbox.insert().values(student_id=student_id, worksheet=worksheet, score=body,
                                                 queued_at=now, attempts=0, next_try=now))

    def due(self, now: float, limit: int = 20) -> list[dict]:
        with self.engine.begin() as c:
            rows = c.execute(sa.select(outbox).where(outbox.c.sent_at.is_(None), outbox.c.next_try <= now)
                             .order_by(outbox.c.queued_at).limit(limit)).mappings().all()
        return [dict(r) for r in rows]

    def mark_sent(self, student_id: str, worksheet: str, body: str) -> None:
        """Sent, unless a newer score was queued meanwhile (its body differs: it stays waiting)."""
        with self.engine.begin() as c:
            c.execute(outbox.update().where(outbox.c.student_id == student_id, outbox.c.worksheet == worksheet,
                                            outbox.c.score == body)
                      .values(sent_at=time.time(), sent_score=body, last_error=None))

    def mark_failed(self, student_id: str, worksheet: str, body: str, error: str, next_try: float) -> None:
        with self.engine.begin() as c:
            c.execute(outbox.update().where(outbox.c.student_id == student_id, outbox.c.worksheet == worksheet,
                                            outbox.c.score == body)
                      .values(attempts=outbox.c.attempts + 1, last_error=error[:500], next_try=next_try))

    def outbox_rows(self) -> list[dict]:
        with self.engine.begin() as c:
            rows = c.execute(sa.select(outbox).order_by(outbox.c.queued_at)).mappings().all()
        return [dict(r) for r in rows]
