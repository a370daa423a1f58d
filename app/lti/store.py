"""What LTI 1.3 keeps, in the progress database (SQLite or PostgreSQL, SQLAlchemy Core like app/progress.py).

- ``lti_keys``: the tool's RSA keys. One is active (it signs our messages); a retired key stays in
  ``/lti/jwks`` for :data:`RETIRED_KEPT` seconds, so a platform that cached it still verifies.
- ``lti_nonces``: a launch's nonce, consumed in one statement (an INSERT on a primary key): a replayed
  launch POST fails, in one process or many.
- ``lti_states``: the OIDC login's state and nonce, until its launch (or :data:`STATE_TTL`).
- ``lti_users``: a platform's user (issuer, client id, ``sub``) to our student id, with name and e-mail.
- ``lti_links``: per student and worksheet, the launch's context, line item and roster URL (where the
  grade goes).
- ``lti_contexts``, ``lti_members``: a course (LTI context) its instructor launched from, and its roster
  as the LMS's Names and Roles service listed it at the last "sincronizar turma";
- ``lti_outbox``: scores to send, one row per (student, worksheet) holding the newest; sent in order of
  their timestamps, retried with back-off, never lost (a row leaves only once the platform said 2xx).

- ``lti_registrations``: the platforms registered by LTI Dynamic Registration (:mod:`app.lti.register`):
  issuer, client id, URLs, deployments, as the platform answered. A platform may instead be written in the
  TOML file (``MAGLEV_LTI_PLATFORMS``, :mod:`app.lti.config`); the file wins on the same (issuer, client id);
- ``lti_register_keys``: the one-time keys of the dynamic registration URL, hashed (SHA-256: the database
  never holds a usable key), each good for :data:`REGISTER_KEY_TTL` and consumed in one DELETE.
"""

from __future__ import annotations

import json
import time

import sqlalchemy as sa

STATE_TTL = 600.0  #: [s] an OIDC login must come back as a launch within this
NONCE_TTL = 7200.0  #: [s] a nonce is remembered this long (the id_token's own life is minutes)
RETIRED_KEPT = 7 * 86400.0  #: [s] a retired key is still published this long
REGISTER_KEY_TTL = 3600.0  #: [s] a dynamic registration URL is good this long (and once)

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

contexts = sa.Table(  # a course of the LMS (an LTI context), as its instructor's launch told it
    "lti_contexts", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),  # what the course cookie names
    sa.Column("issuer", sa.String(255), nullable=False),
    sa.Column("client_id", sa.String(255), nullable=False),
    sa.Column("context_id", sa.String(255), nullable=False),
    sa.Column("title", sa.String(255), nullable=True),
    sa.Column("roster_url", sa.Text, nullable=True),  # NRPS context_memberships_url
    sa.Column("synced_at", sa.Float, nullable=True),  # the last "sincronizar turma"
    sa.Column("sync_error", sa.Text, nullable=True),  # why the last sync failed (None: it worked)
    sa.Column("updated_at", sa.Float, nullable=False),
    sa.UniqueConstraint("issuer", "client_id", "context_id", name="uq_lti_context"),
)

members = sa.Table(  # a course's members as the LMS's roster (NRPS) listed them at the last sync
    "lti_members", metadata,
    sa.Column("context", sa.Integer, primary_key=True),  # lti_contexts.id
    sa.Column("sub", sa.String(255), primary_key=True),
    sa.Column("name", sa.String(255), nullable=True),
    sa.Column("email", sa.String(255), nullable=True),
    sa.Column("roles", sa.Text, nullable=True),
    sa.Column("status", sa.String(32), nullable=True),  # Active, Inactive (Deleted members are dropped)
    sa.Column("synced_at", sa.Float, nullable=False),
)

registrations = sa.Table(  # a platform registered by LTI Dynamic Registration (app/lti/register.py)
    "lti_registrations", metadata,
    sa.Column("issuer", sa.String(255), primary_key=True),
    sa.Column("client_id", sa.String(255), primary_key=True),
    sa.Column("name", sa.String(255), nullable=True),
    sa.Column("auth_login_url", sa.Text, nullable=False),  # the platform's authorization_endpoint
    sa.Column("auth_token_url", sa.Text, nullable=False),  # token_endpoint
    sa.Column("key_set_url", sa.Text, nullable=False),  # jwks_uri
    sa.Column("auth_audience", sa.Text, nullable=True),  # authorization_server, when the platform names one
    sa.Column("deployment_ids", sa.Text, nullable=False),  # a JSON list: Moodle adds one per registration
    sa.Column("openid_configuration", sa.Text, nullable=True),  # where it came from (for the admin)
    sa.Column("registered_at", sa.Float, nullable=False),
    sa.Column("updated_at", sa.Float, nullable=False),
)

register_keys = sa.Table(  # the one-time keys of /lti/register, hashed
    "lti_register_keys", metadata,
    sa.Column("key_hash", sa.String(64), primary_key=True),  # SHA-256 hex of the key
    sa.Column("expires_at", sa.Float, nullable=False, index=True),
)


class LtiStore:
    """The LTI tables on an engine (the progress store's); every method one short transaction."""

    def __init__(self, engine: sa.Engine, lazy: bool = False):
        """``lazy``: the tables are made by the first :meth:`ensure_tables` (the service of a lab without a platforms
        file starts while its database is away, as the progress store does)."""
        self.engine = engine
        self._ready = False
        if not lazy:
            self.ensure_tables()

    def ensure_tables(self) -> None:
        """The LTI tables made, once per process. Every replica makes them since LTI is always on (dynamic
        registration): on PostgreSQL under the progress store's advisory lock, so replicas starting together
        on an empty database wait for the first one's tables instead of failing on a duplicate type
        (app.progress.ProgressStore._ensure_tables)."""
        if self._ready:
            return
        from app.progress import create_tables

        create_tables(self.engine, metadata)
        self._ready = True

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

    # -- courses (LTI contexts) and their rosters --------------------------------------------------
    def put_context(self, issuer: str, client_id: str, context_id: str, title: str | None,
                    roster_url: str | None) -> int:
        """The course's row id (made at its first instructor launch; title and roster URL kept current)."""
        now = time.time()
        key = (contexts.c.issuer == issuer, contexts.c.client_id == client_id, contexts.c.context_id == context_id)
        with self.engine.begin() as c:
            have = c.execute(sa.select(contexts.c.id).where(*key)).scalar()
            if have is not None:
                fields = {"title": title, "updated_at": now} | ({"roster_url": roster_url} if roster_url else {})
                c.execute(contexts.update().where(contexts.c.id == have).values(**fields))
                return int(have)
            return int(c.execute(contexts.insert().values(issuer=issuer, client_id=client_id, context_id=context_id,
                                                          title=title, roster_url=roster_url, updated_at=now))
                       .inserted_primary_key[0])

    def context(self, cid: int) -> dict | None:
        with self.engine.begin() as c:
            row = c.execute(sa.select(contexts).where(contexts.c.id == cid)).mappings().first()
        return dict(row) if row else None

    def course_students(self, cid: int) -> set[str]:
        """The student ids of a course: those whose launch came from it, and the roster's members who have
        launched once (a member who never opened the lab has no student id yet)."""
        ctx = self.context(cid)
        if ctx is None:
            return set()
        with self.engine.begin() as c:
            launched = c.execute(sa.select(links.c.student_id).where(
                links.c.issuer == ctx["issuer"], links.c.client_id == ctx["client_id"],
                links.c.context_id == ctx["context_id"])).scalars().all()
            listed = c.execute(sa.select(users.c.student_id).join(members, sa.and_(
                members.c.sub == users.c.sub, members.c.context == cid)).where(
                users.c.issuer == ctx["issuer"], users.c.client_id == ctx["client_id"])).scalars().all()
        return set(launched) | set(listed)

    def put_members(self, cid: int, rows: list[dict]) -> None:
        """The roster of the course as the LMS gave it now (the previous sync's rows replaced)."""
        now = time.time()
        with self.engine.begin() as c:
            c.execute(members.delete().where(members.c.context == cid))
            if rows:
                c.execute(members.insert(), [{"context": cid, "synced_at": now, **r} for r in rows])
            c.execute(contexts.update().where(contexts.c.id == cid).values(synced_at=now, sync_error=None))

    def sync_failed(self, cid: int, why: str) -> None:
        with self.engine.begin() as c:
            c.execute(contexts.update().where(contexts.c.id == cid).values(sync_error=why[:500]))

    def members_of(self, cid: int) -> list[dict]:
        """The course's roster, each with the student id of the member who launched (None: not yet)."""
        ctx = self.context(cid)
        if ctx is None:
            return []
        j = members.outerjoin(users, sa.and_(users.c.sub == members.c.sub, users.c.issuer == ctx["issuer"],
                                             users.c.client_id == ctx["client_id"]))
        with self.engine.begin() as c:
            rows = c.execute(sa.select(members, users.c.student_id).select_from(j).where(members.c.context == cid)
                             .order_by(members.c.name)).mappings().all()
        return [dict(r) for r in rows]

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

    # -- dynamic registration (app/lti/register.py) ----------------------------------------------------
    def add_register_key(self, key: str) -> float:
        """Keep ``key`` (hashed) for :data:`REGISTER_KEY_TTL`; returns when it expires. Expired keys go now."""
        now = time.time()
        with self.engine.begin() as c:
            c.execute(register_keys.delete().where(register_keys.c.expires_at < now))
            c.execute(register_keys.insert().values(key_hash=_key_hash(key), expires_at=now + REGISTER_KEY_TTL))
        return now + REGISTER_KEY_TTL

    def consume_register_key(self, key: str) -> bool:
        """True once for a key :meth:`add_register_key` kept and not expired: one DELETE of its row, so two
        requests with the same URL (a double click, another replica) cannot both register."""
        if not key:
            return False
        with self.engine.begin() as c:
            return c.execute(register_keys.delete().where(register_keys.c.key_hash == _key_hash(key),
                                                          register_keys.c.expires_at >= time.time())).rowcount == 1

    def put_registration(self, *, issuer: str, client_id: str, name: str, auth_login_url: str, auth_token_url: str,
                         key_set_url: str, auth_audience: str, deployment_id: str, openid_configuration: str) -> dict:
        """The platform's registration, made or brought up to date (Moodle registers an updated tool again under
        its client id, with a deployment id that may be new: the ids are merged). Returns the stored row."""
        now = time.time()
        fields = dict(name=name, auth_login_url=auth_login_url, auth_token_url=auth_token_url, key_set_url=key_set_url,
                      auth_audience=auth_audience or None, openid_configuration=openid_configuration, updated_at=now)
        key = (registrations.c.issuer == issuer, registrations.c.client_id == client_id)
        for attempt in range(2):  # two first registrations of one client id at once: the second one updates
            try:
                with self.engine.begin() as c:
                    have = c.execute(sa.select(registrations.c.deployment_ids).where(*key)).scalar()
                    if have is None:
                        c.execute(registrations.insert().values(issuer=issuer, client_id=client_id, registered_at=now,
                                                                deployment_ids=json.dumps([deployment_id]), **fields))
                    else:
                        deps = json.loads(have)
                        deps += [deployment_id] if deployment_id not in deps else []
                        c.execute(registrations.update().where(*key).values(deployment_ids=json.dumps(deps), **fields))
                break
            except sa.exc.IntegrityError:
                if attempt:
                    raise
        return next(r for r in self.registrations() if r["issuer"] == issuer and r["client_id"] == client_id)

    def registrations(self) -> list[dict]:
        """Every stored registration, oldest first, ``deployment_ids`` as a list."""
        with self.engine.begin() as c:
            rows = c.execute(sa.select(registrations).order_by(registrations.c.registered_at)).mappings().all()
        return [dict(r) | {"deployment_ids": json.loads(r["deployment_ids"])} for r in rows]


def _key_hash(key: str) -> str:
    import hashlib

    return hashlib.sha256(key.encode("utf-8")).hexdigest()
