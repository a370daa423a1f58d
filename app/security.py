"""Signed ids, the login back-off, request-size limits and the security headers (docs/security.md).

Keys. Every signed value (a live session id, a student id, the instructor's login) is an HMAC with a
key derived from one master secret: ``MAGLEV_SECRET`` when set; else a random key kept with the answers:
with SQLite in a file beside the database (``x.db`` -> ``x.key``, mode 0640), with PostgreSQL in a row
every replica reads (so a value signed by one replica verifies on every other); else random per process.
A restart or a new container on the same volume keeps every student's id (a key per process made the
students of a restarted container new students, their stored answers out of their reach), and so does a
new instructor token (the token once derived the key: changing it made every student new).

Why signed ids and not a server-side table: the replicas share only PostgreSQL, and a lab websocket
must be checked on whichever replica nginx hashes it to. An HMAC needs no look-up: 16 base64
characters (96 bits) of mac cannot be guessed in any number of requests a class service answers.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import logging
import math
import os
import secrets
import threading
import time

log = logging.getLogger("maglev.security")

_lock = threading.Lock()
_master: bytes | None = None
_master_origin = ""

SID_RANDOM = 12  # characters of randomness in a session id (72 bits)
SID_MAC = 16  # characters of mac (96 bits); a session id is SID_RANDOM + SID_MAC = 28 characters


def configure(settings) -> str:
    """Take the master secret from the settings (called by :func:`app.main.create_app`); returns its origin.

    ``MAGLEV_SECRET`` when set; else the key kept with the answers (:func:`_kept_key`: a file beside the SQLite
    database, a row of PostgreSQL that every replica reads); else random per process. The instructor's token
    never signs an identity (else adding or changing it would make every student new); it only
    authorizes the instructor (a login cookie carries an HMAC of it, so a new token logs the teacher out)."""
    global _master, _master_origin
    secret = getattr(settings, "secret", None)
    token = getattr(settings, "instructor_token", None)
    value = secret.get_secret_value() if secret is not None else ""
    legacy = _token_master(token.get_secret_value()) if token is not None and token.get_secret_value() else None
    with _lock:
        if value:
            _master, _master_origin = hashlib.sha256(b"maglev-secret-v1\0" + value.encode()).digest(), "MAGLEV_SECRET"
        elif (kept := _kept_key(getattr(settings, "database_url", ""), legacy)) is not None:
            _master, _master_origin = kept
        elif _master is None or _master_origin != "random":
            _master, _master_origin = secrets.token_bytes(32), "random"
        return _master_origin


def _token_master(token: str) -> bytes:
    """The key earlier releases derived from ``MAGLEV_INSTRUCTOR_TOKEN``: a deployment that ran with a token
    keeps its students when the kept key is first made (it is made equal to this one), and never again after."""
    return hashlib.sha256(b"maglev-token-derived-v1\0" + token.encode()).digest()


def _from_text(text: str) -> bytes | None:
    """A kept key's text: 64 hex digits (a random key) or ``m1:`` and 64 hex digits (a master as it is)."""
    text = text.strip()
    try:
        if len(text) == 64:
            return hashlib.sha256(b"maglev-kept-v1\0" + bytes.fromhex(text)).digest()
        if text.startswith("m1:") and len(text) == 67:
            return bytes.fromhex(text[3:])
    except ValueError:
        return None
    return None


def _new_text(legacy: bytes | None) -> str:
    return f"m1:{legacy.hex()}" if legacy is not None else secrets.token_hex(32)


def _kept_key(database_url: str, legacy: bytes | None = None) -> tuple[bytes, str] | None:
    """The key kept with the answers, made on first use (from ``legacy``, the token's key, when given)."""
    from app.progress import sqlite_file

    if database_url.startswith(("postgres://", "postgresql")):
        return _kept_in_postgres(database_url, legacy)
    db = sqlite_file(database_url or "")
    if db is None:
        return None
    path = db.with_name(db.stem + ".key")
    made = False
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o640)  # the first process makes it; read by the
        # group too: the image runs any uid of group 0 on one volume, never by others
    except FileExistsError:
        pass
    except OSError as exc:  # a folder it cannot write: the ids of this run only
        log.warning("cannot keep the signing key in %s (%s): ids will not survive a restart", path, exc)
        return None
    else:
        made = True
        with os.fdopen(fd, "w") as f:
            f.write(_new_text(legacy))
            f.flush()
            os.fsync(f.fileno())
    for _ in range(50):  # another process may be writing it this moment
        try:
            key = _from_text(path.read_text())
        except OSError as exc:
            log.warning("cannot read the signing key %s (%s): ids will not survive a restart", path, exc)
            return None
        if key is not None:
            if legacy is not None and not made and key != legacy:
                key = _live_key(db, path, key, legacy)
            return key, str(path)
        time.sleep(0.02)
    log.warning("the signing key file %s is damaged: ids will not survive a restart", path)
    return None


def _signs(master: bytes, student_id: str) -> bool:
    """Did ``master`` sign this student id (:func:`student_valid` with another key)?"""
    r, _, m = student_id.partition(".")
    return len(student_id) == 33 and hmac.compare_digest(m, mac("student", r, 10, master))


def _live_key(db, path, kept: bytes, legacy: bytes) -> bytes:
    """A key file made while the service ran without a token, then a release that signed with the token: the
    key that signed the class's latest students wins, once, and is kept (``m1:``) so the token no longer matters."""
    import sqlite3

    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as c:
            ids = [r[0] for r in c.execute("SELECT id FROM students ORDER BY updated_at DESC LIMIT 50")]
    except sqlite3.Error:
        return kept
    if sum(_signs(legacy, i) for i in ids) <= sum(_signs(kept, i) for i in ids):
        return kept
    tmp = path.with_name(path.name + ".new")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640)
        with os.fdopen(fd, "w") as f:
            f.write(_new_text(legacy))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        log.warning("the signing key in %s is now the one the instructor's token gave (the class's students were"
                    " signed by it); changing the token no longer changes any student", path)
    except OSError as exc:
        log.warning("cannot rewrite the signing key %s (%s)", path, exc)
    return legacy


def _kept_in_postgres(database_url: str, legacy: bytes | None) -> tuple[bytes, str] | None:
    """The replicas' one key, a row of PostgreSQL (``maglev_signing_key``): the first replica inserts it."""
    import sqlalchemy as sa

    from app.progress import create_tables, make_engine

    meta = sa.MetaData()
    table = sa.Table("maglev_signing_key", meta, sa.Column("id", sa.Integer, primary_key=True),
                     sa.Column("value", sa.String(80), nullable=False))
    try:
        eng = make_engine(database_url)
        try:
            create_tables(eng, meta)  # replicas starting together: under the tables' advisory lock
            with eng.begin() as c:
                from sqlalchemy.dialects.postgresql import insert

                c.execute(insert(table).values(id=1, value=_new_text(legacy)).on_conflict_do_nothing())
                text = c.execute(sa.select(table.c.value).where(table.c.id == 1)).scalar_one()
        finally:
            eng.dispose()
    except Exception as exc:  # noqa: BLE001 - the database away at start: ids of this run (logged)
        log.warning("cannot read the signing key from the database (%s): ids will not survive a restart",
                    str(exc).splitlines()[0][:200])
        return None
    key = _from_text(text)
    return (key, "database") if key is not None else None


def _key(purpose: str, master: bytes | None = None) -> bytes:
    if master is None:
        if _master is None:  # used before create_app (a test, a benchmark): from the environment
            from app.settings import Settings

            configure(Settings())
        master = _master
    return hmac.new(master, purpose.encode(), hashlib.sha256).digest()


def mac(purpose: str, value: str, n: int = SID_MAC, master: bytes | None = None) -> str:
    """``n`` base64 characters of HMAC(key of ``purpose``, value), with this service's master (or ``master``)."""
    d = hmac.new(_key(purpose, master), value.encode("utf-8", "surrogatepass"), hashlib.sha256).digest()
    return base64.urlsafe_b64encode(d).decode().rstrip("=")[:n]


# -- live session ids: random + mac(random, browser id) --------------------------------------------
def new_session_id(client: str = "") -> str:
    """A session id issued by this service for the browser whose id (cookie) is ``client``.

    ``client=""`` binds the id to a request without that cookie (the service's own tests and
    benchmarks connect without cookies; a browser always gets one with its first lab page).
    """
    r = secrets.token_urlsafe(9)[:SID_RANDOM]
    return r + mac("sid", f"{r}\0{client}")


def session_bound(sid: str, client: str | None) -> bool:
    """Was ``sid`` issued by this service (any replica) for the browser ``client``?"""
    if not isinstance(sid, str) or len(sid) != SID_RANDOM + SID_MAC:
        return False
    r, m = sid[:SID_RANDOM], sid[SID_RANDOM:]
    return hmac.compare_digest(m, mac("sid", f"{r}\0{client or ''}"))


# -- the browser / student id (cookie maglev_student) ---------------------------------------------
def new_student_id() -> str:
    """``<random 22>.<mac 10>`` (33 characters): what :func:`student_valid` accepts, nothing else."""
    r = secrets.token_urlsafe(16)[:22]
    return f"{r}.{mac('student', r, 10)}"


def student_valid(value: str | None) -> bool:
    if not value or len(value) != 33 or value[22] != ".":
        return False
    r, m = value[:22], value[23:]
    return all(c.isalnum() or c in "-_" for c in r) and hmac.compare_digest(m, mac("student", r, 10))


# -- the instructor's login: nonce.expiry.mac --------------------------------------------------------
def new_login(token: str, lifetime: float) -> str:
    nonce = secrets.token_urlsafe(12)
    exp = str(int(time.time() + lifetime))
    return f"{nonce}.{exp}.{mac('login', nonce + '.' + exp + '.' + token, 22)}"


def login_valid(value: str | None, token: str) -> str | None:
    """The login's nonce if ``value`` is a login this service signed for ``token`` and not expired."""
    parts = (value or "").split(".")
    if len(parts) != 3:
        return None
    nonce, exp, m = parts
    if not exp.isdigit() or len(exp) > 12 or int(exp) < time.time():
        return None
    if not hmac.compare_digest(m, mac("login", nonce + "." + exp + "." + token, 22)):
        return None
    return nonce


# -- a course instructor's login from the LMS: course.expiry.mac ------------------------------------------
def new_course(course: int, lifetime: float) -> str:
    """The cookie of an instructor the LMS launched from course ``course`` (an ``lti_contexts`` row): it opens
    /instructor for that course's students alone, without the lab's token."""
    exp = str(int(time.time() + lifetime))
    return f"{int(course)}.{exp}.{mac('course', f'{int(course)}.{exp}', 22)}"


def course_valid(value: str | None) -> int | None:
    """The course of a cookie :func:`new_course` signed and not expired, else None."""
    parts = (value or "").split(".")
    if len(parts) != 3 or not parts[0].isdigit() or len(parts[0]) > 12 or not parts[1].isdigit() or len(parts[1]) > 12:
        return None
    if int(parts[1]) < time.time() or not hmac.compare_digest(parts[2], mac("course", f"{parts[0]}.{parts[1]}", 22)):
        return None
    return int(parts[0])


class RevokedLogins:
    """The logins logged out before their end (their nonces, app/routes/instructor.py), each kept until the time it
    would have expired anyway and then forgotten; one per app (``app.state.revoked_logins``)."""

    def __init__(self, clock=time.time):
        self._until: dict[str, float] = {}
        self._lock = threading.Lock()
        self._clock = clock

    def revoke(self, nonce: str, seconds: float) -> None:
        now = self._clock()
        with self._lock:
            for k, exp in list(self._until.items()):
                if exp < now:
                    del self._until[k]
            self._until[nonce] = now + seconds

    def __contains__(self, nonce: str) -> bool:
        with self._lock:
            return nonce in self._until


class Claims:
    """One at a time per key (a worksheet being regraded): ``claim`` is True for the first asker until ``release``;
    one per app (``app.state.regrading``)."""

    def __init__(self):
        self._held: set = set()
        self._lock = threading.Lock()

    def claim(self, key) -> bool:
        with self._lock:
            if key in self._held:
                return False
            self._held.add(key)
            return True

    def release(self, key) -> None:
        with self._lock:
            self._held.discard(key)


class RecentLimit:
    """At most ``per_window`` events per key in any ``window`` seconds (a sliding window), for one app: ``wait(key)``
    reads the key's past events and counts the new one under one lock, so two requests at once cannot both pass
    on the same last free place; at most ``keys`` keys kept, the least recently used dropped first."""

    def __init__(self, per_window: int, window: float = 60.0, keys: int = 20_000, clock=time.monotonic):
        from collections import OrderedDict

        self.per_window, self.window, self.keys, self._clock = per_window, window, keys, clock
        self._times: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def wait(self, key) -> float:
        """Seconds before another event of ``key`` may happen (0: now, and it is counted)."""
        now = self._clock()
        with self._lock:
            recent = [t for t in self._times.get(key, ()) if now - t < self.window]
            if len(recent) >= self.per_window:
                self._times[key] = recent
                self._times.move_to_end(key)
                return max(1.0, self.window - (now - recent[0]))
            self._times[key] = recent + [now]
            self._times.move_to_end(key)
            while len(self._times) > self.keys:
                self._times.popitem(last=False)
            return 0.0


class Backoff:
    """Failed logins per address: ``free`` failures, then each one doubles the wait (1 s, 2 s, ... ``cap``).

    A wrong guess inside the wait is refused with 429 unchecked (the token is never compared), so a
    guesser gets at most about one try per ``cap`` seconds after the first few; a success forgets the
    address. Memory: at most ``max_addresses`` entries (the oldest forgotten first).
    """

    def __init__(self, free: int = 5, cap: float = 300.0, forget: float = 3600.0, max_addresses: int = 10000):
        self.free, self.cap, self.forget, self.max = free, cap, forget, max_addresses
        self._d: dict[str, list[float]] = {}  # address -> [failures, blocked until, last failure]
        self._lock = threading.Lock()

    def retry_after(self, addr: str) -> float:
        """Seconds this address must still wait before its next try (0: may try now)."""
        with self._lock:
            e = self._d.get(addr)
            if e is None:
                return 0.0
            return max(0.0, e[1] - time.monotonic())

    def failed(self, addr: str) -> float:
        now = time.monotonic()
        with self._lock:
            e = self._d.get(addr)
            if e is None or now - e[2] > self.forget:
                e = [0, 0.0, now]
            e[0] += 1
            e[2] = now
            over = e[0] - self.free
            if over > 0:
                e[1] = now + min(self.cap, 2.0 ** (over - 1))
            self._d.pop(addr, None)
            self._d[addr] = e
            while len(self._d) > self.max:
                self._d.pop(next(iter(self._d)))
            return max(0.0, e[1] - now)

    def succeeded(self, addr: str) -> None:
        with self._lock:
            self._d.pop(addr, None)


def client_address(scope_or_request) -> str:
    """The peer's address (uvicorn already took X-Forwarded-For from a trusted proxy: forwarded_allow_ips)."""
    client = getattr(scope_or_request, "client", None)
    if client is None and isinstance(scope_or_request, dict):
        client = scope_or_request.get("client")
    return (client[0] if client else "") or ""


def retry_after_header(seconds: float) -> dict:
    return {"Retry-After": str(max(1, math.ceil(seconds)))}


# -- request size -----------------------------------------------------------------------------------
class BodyLimit:
    """ASGI middleware: an HTTP request body over ``max_bytes`` gets 413, by Content-Length before it
    is read and, without one (chunked), as soon as the bytes received pass the limit.

    Measured without it: 8 parallel 200 MB bodies to /api/simulate took the public
    process from 639 MB to 4.9 GB. The API's bodies are small (an answer, a simulation's overrides:
    under 2 KB); 64 KB leaves room for any honest request."""

    def __init__(self, app, max_bytes: int = 64 * 1024):
        self.app, self.max = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        for k, v in scope.get("headers") or ():
            if k == b"content-length":
                try:
                    n = int(v)
                except ValueError:
                    n = -1
                if n < 0 or n > self.max:
                    return await self._too_large(send)
        seen = 0
        started = refused = False

        async def limited_receive():
            # over the limit while streaming: answer 413 now and tell the app the client left (an
            # exception here would reach FastAPI's body parser, which turns any error into a 400)
            nonlocal seen, refused
            if refused:
                return {"type": "http.disconnect"}
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > self.max:
                    refused = True
                    if not started:
                        await self._too_large(send)
                    return {"type": "http.disconnect"}
            return msg

        async def tracking_send(msg):
            nonlocal started
            if refused:
                return  # the 413 went out; what the app says after it is dropped
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        await self.app(scope, limited_receive, tracking_send)

    async def _too_large(self, send):
        body = (b'{"detail":[{"loc":["body"],"msg":"request body too large; allowed: <= %d bytes '
                b'(corpo da requisi\xc3\xa7\xc3\xa3o grande demais)","type":"too_large"}]}' % self.max)
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})


# -- headers ----------------------------------------------------------------------------------------
# viser's bundled client (one index.html) runs inline module scripts and styles, makes workers and
# images from blob: and data: URLs and compiles WebGL shaders (no eval): this policy is what it needs,
# checked in headless Chromium with no CSP violation reported (tests/test_security_headers.py).
CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline' 'wasm-unsafe-eval' blob:; "
       "style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; font-src 'self' data:; "
       "connect-src 'self' ws: wss: data: blob:; worker-src 'self' blob: data:; child-src 'self' blob:; "
       "frame-src 'self'; object-src 'none'; base-uri 'self'; form-action 'self'; frame-ancestors 'self'")

# The lab page (viser's client) also evaluates code (a bundled library calls eval: a violation of
# "script-src eval" at line 5058 of its index.html without it, seen in Chromium); only that page gets it.
CSP_LAB = CSP.replace("script-src 'self' 'unsafe-inline'", "script-src 'self' 'unsafe-inline' 'unsafe-eval'")

HEADERS = [
    (b"content-security-policy", CSP.encode()),
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"SAMEORIGIN"),
    (b"referrer-policy", b"same-origin"),
]


class SecurityHeaders:
    """ASGI middleware: :data:`HEADERS` on every HTTP response (a route's own value of one is kept)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        https = scope.get("scheme") == "https"  # uvicorn set it from a trusted proxy's X-Forwarded-Proto
        # the LMS platforms that show the lab in their iframe (LTI: app.state.frame_ancestors)
        framers = getattr(getattr(scope.get("app"), "state", None), "frame_ancestors", ())

        async def with_headers(msg):
            if msg["type"] == "http.response.start":
                headers = list(msg.get("headers") or ())
                have = {k.lower() for k, _ in headers}
                if https:  # every cookie Secure when the browser came over https
                    headers = [(k, v + b"; Secure") if k.lower() == b"set-cookie" and b"secure" not in v.lower()
                               else (k, v) for k, v in headers]
                headers = headers + [h for h in HEADERS if h[0] not in have]
                if framers:  # CSP frame-ancestors names them; X-Frame-Options (one origin only) is dropped
                    extra = (" ".join(framers)).encode()
                    headers = [(k, v.replace(b"frame-ancestors 'self'", b"frame-ancestors 'self' " + extra))
                               if k.lower() == b"content-security-policy" else (k, v)
                               for k, v in headers if k.lower() != b"x-frame-options"]
                msg = dict(msg, headers=headers)
            await send(msg)

        await self.app(scope, receive, with_headers)


def is_https(request) -> bool:
    """Did the request come over https (directly, or through a trusted proxy's X-Forwarded-Proto)?"""
    return request.url.scheme in ("https", "wss")


def origin_allowed(headers) -> bool:
    """A websocket's Origin (when a browser sends one) must name the host it asked for (no cross-site lab)."""
    origin = headers.get("origin")
    if not origin:
        return True  # not a browser (probes, tests); a browser always sends Origin on a websocket
    host = headers.get("host") or ""  # nginx passes the browser's Host (deploy/nginx.conf)
    from urllib.parse import urlsplit

    try:
        o = urlsplit(origin)
    except ValueError:
        return False
    return bool(o.netloc) and o.netloc.lower() == host.split(",")[0].strip().lower()


# -- the browser's id cookie (also the student's id on worksheets) -----------------------------------
BROWSER_COOKIE = "maglev_student"


def public_id(student: str) -> str:
    """The id an instructor sees and exports for a student: one-way from the identity (whoever gets the CSV
    cannot pose as the student: the cookie value is never shown or exported)."""
    digest = hashlib.sha256(b"maglev-public-id\0" + str(student).encode("utf-8")).digest()
    return "a" + base64.b32encode(digest).decode("ascii")[:11].lower()


def browser_of(cookies) -> str:
    """The browser's signed id from its cookie, or "" (none, or one this service did not sign)."""
    v = cookies.get(BROWSER_COOKIE)
    return v if student_valid(v) else ""


#: the attributes :func:`set_cookie` gives a ``cross_site`` cookie, for a page's own script that tries one
CROSS_SITE_ATTRS = "; SameSite=None; Secure; Partitioned"


def set_cookie(resp, key: str, value: str, *, cross_site: bool, plain: str | None = "lax", **kw) -> None:
    """The one place a cookie's SameSite rule is written. ``cross_site``: it must come back inside an LMS's
    iframe, where a Lax cookie is third-party and refused: ``SameSite=None; Secure; Partitioned`` (CHIPS;
    Starlette has no Partitioned flag, so it is appended to the header just written). Else ``SameSite``
    = ``plain`` (None: no attribute)."""
    resp.set_cookie(key, value, samesite="none" if cross_site else plain, secure=cross_site or kw.pop("secure", False),
                    **kw)
    if cross_site:
        name, raw = resp.raw_headers[-1]
        resp.raw_headers[-1] = (name, raw + b"; Partitioned")


def delete_cookie(resp, key: str, *, cross_site: bool, **kw) -> None:
    """Delete ``key`` as :func:`set_cookie` set it (a browser keeps a partitioned copy apart)."""
    set_cookie(resp, key, "", cross_site=cross_site, max_age=0, expires=0, **kw)


def set_site_cookie(resp, request, key: str, value: str, **kw) -> None:
    """A cookie of the lab's pages: cross-site (:func:`set_cookie`) when LTI is on over https, where the
    pages may be inside an LMS's iframe; else ``Lax``."""
    framed = request.url.scheme == "https" and bool(getattr(request.app.state, "frame_ancestors", ()))
    set_cookie(resp, key, value, cross_site=framed, **kw)


def set_browser_cookie(resp, value: str) -> None:
    """HttpOnly, two years, the whole site (``Secure`` is added over https: :class:`SecurityHeaders`)."""
    resp.set_cookie(BROWSER_COOKIE, value, max_age=2 * 365 * 86400, httponly=True, samesite="lax", path="/")


# -- personal codes: a student's way back to their identity on any computer ----------------
# 31 symbols, none of the pairs read or typed alike (no 0/O, no 1/I/L): 8 of them are 39.6 bits, shown
# and printed as XXXX-XXXX. Entry is rate-limited per address (Backoff, MAGLEV_CODE_FREE_FAILURES): at
# one guess per 300 s after the free ones, a guesser needs ~10^9 tries per student of a class of 400.
CODE_ALPHABET = "23456789ABCDEFGHJKMNPQRSTUVWXYZ"
CODE_LEN = 8


def personal_code(student: str, generation: int) -> str:
    """The personal code of ``student`` in its ``generation`` (a reissue is the next generation).

    Derived, not stored: an HMAC of the id and the generation with the service's key, so the page can
    show it again and the instructor can download the class's codes, while the database keeps only its
    hash (app/progress.py ``student_codes``). Whoever holds the key can sign any student id anyway."""
    d = hmac.new(_key("personal-code"), f"{student}\0{int(generation)}".encode(), hashlib.sha256).digest()
    n = int.from_bytes(d[:16], "big")  # 128 bits mod 31^8: no measurable bias
    out = []
    for _ in range(CODE_LEN):
        n, r = divmod(n, len(CODE_ALPHABET))
        out.append(CODE_ALPHABET[r])
    return "".join(out[:4]) + "-" + "".join(out[4:])


def normalize_code(text: str | None) -> str | None:
    """What a student typed as ``XXXX-XXXX`` (case, spaces, dashes and dots ignored), or None when it cannot
    be a code (another length, a letter the alphabet does not use)."""
    if not isinstance(text, str) or len(text) > 40:
        return None
    s = "".join(c for c in text.upper() if c not in " -._\t\u00a0\u2010\u2011\u2012\u2013\u2014")
    if len(s) != CODE_LEN or any(c not in CODE_ALPHABET for c in s):
        return None
    return s[:4] + "-" + s[4:]


def code_hash(code: str) -> str:
    """What the database keeps of a code (SHA-256, unkeyed: a printed code keeps working if the key changes;
    the database already holds the ids the cookies carry, so a keyed hash would protect nothing more)."""
    return hashlib.sha256(b"maglev-personal-code-v1\0" + code.encode("ascii")).hexdigest()


# -- the last activity of a student on a shared computer (MAGLEV_SHARED_IDLE_MINUTES) -----------------
ACTIVE_COOKIE = "maglev_active"


def new_active(student: str, now: float | None = None) -> str:
    """``<unix time>.<mac>``: this browser's student was active at that time (signed: it cannot be moved on)."""
    t = str(int(now if now is not None else time.time()))
    return f"{t}.{mac('active', t + chr(0) + student, 16)}"


def active_age(value: str | None, student: str) -> float | None:
    """Seconds since the stamp ``value`` of ``student`` was made, or None (none, forged, another student's)."""
    t, _, m = (value or "").partition(".")
    if not t.isdigit() or len(t) > 12 or not hmac.compare_digest(m, mac("active", t + chr(0) + student, 16)):
        return None
    return max(0.0, time.time() - int(t))
