"""Grades to the LMS (LTI Assignment and Grade Services): each change of a student's worksheet score goes
to the line item of the launch that opened it, through the outbox of :mod:`app.lti.store`.

A score is queued when an answer is checked, graded by hand or regraded (:meth:`GradeSync.changed`);
the :class:`GradeSync` thread sends what is due, oldest first, and keeps what fails for a retry with
back-off (5 s doubling to 10 min) while the LMS is down: a score leaves the outbox only once the
platform answered 2xx, so none is lost, and only the newest of a (student, worksheet) is sent, so none
twice. ``gradingProgress`` is ``FullyGraded`` only when nothing waits for hand grading
(``PendingManual`` otherwise; Moodle ignores ``scoreGiven`` unless fully graded). Timestamps strictly
increase, with microseconds: Moodle answers 409 to a score not newer than the one it has.

The access token (OAuth 2 client credentials with a JWT client assertion signed by the tool's active
key, RFC 7523) is cached until ``expires_in`` minus a minute.
"""

from __future__ import annotations

import json
import logging
import threading
import time
import uuid
from datetime import datetime, timezone
from urllib.parse import urlsplit, urlunsplit

import jwt
import requests

from app.lti.keys import ToolKeys
from app.lti.store import LtiStore
from app.lti.tool import HTTP_TIMEOUT, USER_AGENT, ToolConf

log = logging.getLogger("maglev.lti")

SCORE_SCOPE = "https://purl.imsglobal.org/spec/lti-ags/scope/score"
SCORE_TYPE = "application/vnd.ims.lis.v1.score+json"
RETRY_FIRST, RETRY_MAX = 5.0, 600.0  #: [s] back-off of a score the LMS did not take
TOKEN_MARGIN = 60.0  #: [s] a cached access token is renewed this long before it expires


def scores_url(lineitem: str) -> str:
    """The line item's ``/scores`` endpoint (its query string kept: Moodle's line items carry ``?type_id=``)."""
    u = urlsplit(lineitem)
    return urlunsplit((u.scheme, u.netloc, u.path.rstrip("/") + "/scores", u.query, ""))


class _Clock:
    """ISO 8601 timestamps with microseconds, strictly increasing in this process."""

    def __init__(self):
        self._lock = threading.Lock()
        self._last = 0.0

    def next(self) -> str:
        with self._lock:
            t = max(time.time(), self._last + 1e-6)
            self._last = t
        return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="microseconds").replace("+00:00", "Z")


class AccessTokens:
    """One token per (token URL, client id, scopes), kept until it is about to expire."""

    def __init__(self, keys: ToolKeys, http: requests.Session):
        self.keys, self.http = keys, http
        self._lock = threading.Lock()
        self._cache: dict[tuple, tuple[str, float]] = {}

    def get(self, platform, scopes: tuple[str, ...]) -> str:
        k = (platform.auth_token_url, platform.client_id, scopes)
        with self._lock:
            got = self._cache.get(k)
        if got and time.monotonic() < got[1]:
            return got[0]
        key = self.keys.active()
        now = int(time.time())
        assertion = jwt.encode({"iss": platform.client_id, "sub": platform.client_id,
                                "aud": platform.auth_audience or platform.auth_token_url, "iat": now, "exp": now + 300,
                                "jti": uuid.uuid4().hex}, key.private_pem, algorithm="RS256", headers={"kid": key.kid})
        resp = self.http.post(platform.auth_token_url, timeout=HTTP_TIMEOUT, data={
            "grant_type": "client_credentials",
            "client_assertion_type": "urn:ietf:params:oauth:client-assertion-type:jwt-bearer",
            "client_assertion": assertion, "scope": " ".join(scopes)})
        resp.raise_for_status()
        doc = resp.json()
        token, life = doc["access_token"], float(doc.get("expires_in", 3600))
        with self._lock:
            self._cache[k] = (token, time.monotonic() + max(0.0, life - TOKEN_MARGIN))
        return token

    def forget(self, platform, scopes: tuple[str, ...]) -> None:
        with self._lock:
            self._cache.pop((platform.auth_token_url, platform.client_id, scopes), None)


class GradeSync:
    """Queues each changed score and sends the outbox (a thread: :meth:`start`, :meth:`stop`)."""

    def __init__(self, store: LtiStore, conf: ToolConf, keys: ToolKeys, score_of, period: float = 1.0):
        self.store, self.conf = store, conf
        self.score_of = score_of  #: (student_id, worksheet) -> (points, max_points, pending_manual) or None
        self.http = requests.Session()
        self.http.headers["User-Agent"] = USER_AGENT
        self.tokens = AccessTokens(keys, self.http)
        self.clock = _Clock()
        self.period = period
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._sending = threading.Lock()
        self._thread: threading.Thread | None = None

    # -- queue -----------------------------------------------------------------------------------
    def changed(self, student_id: str, worksheet: str) -> bool:
        """The student's score on ``worksheet`` changed: queued for the LMS when an LTI launch opened it."""
        link = self.store.link(student_id, worksheet)
        user = self.store.user_of_student(student_id)
        if not link or not link.get("lineitem") or not user:
            return False
        got = self.score_of(student_id, worksheet)
        if got is None:
            return False
        points, max_points, pending = got
        score = {"userId": user["sub"], "scoreGiven": round(float(points), 6), "scoreMaximum": float(max_points),
                 "activityProgress": "Submitted" if pending else "Completed",
                 "gradingProgress": "PendingManual" if pending else "FullyGraded", "timestamp": self.clock.next()}
        self.store.queue_score(student_id, worksheet, score)
        self._wake.set()
        return True

    # -- send ------------------------------------------------------------------------------------
    def send_due(self) -> int:
        """Send what is due now; returns how many the LMS took. One sender at a time: two would post one
        score twice, and the second get 409."""
        with self._sending:
            return self._send_due()

    def _send_due(self) -> int:
        sent = 0
        for row in self.store.due(time.time()):
            link = self.store.link(row["student_id"], row["worksheet"])
            platform = self.conf.platform(link["issuer"], link["client_id"]) if link else None
            if platform is None:
                self.store.mark_failed(row["student_id"], row["worksheet"], row["score"],
                                       "the platform is no longer registered", time.time() + RETRY_MAX)
                continue
            try:
                self._post(platform, link["lineitem"], row["score"])
            except Exception as exc:  # noqa: BLE001 - any failure keeps the score for a retry
                wait = min(RETRY_MAX, RETRY_FIRST * 2 ** row["attempts"])
                self.store.mark_failed(row["student_id"], row["worksheet"], row["score"],
                                       f"{type(exc).__name__}: {exc}"[:500], time.time() + wait)
                log.warning("LTI score for %s/%s not taken (%s); again in %.0f s", row["student_id"][:6],
                            row["worksheet"], exc, wait)
                continue
            self.store.mark_sent(row["student_id"], row["worksheet"], row["score"])
            sent += 1
        return sent

    def _post(self, platform, lineitem: str, body: str) -> None:
        scopes = (SCORE_SCOPE,)
        for again in (False, True):
            token = self.tokens.get(platform, scopes)
            resp = self.http.post(scores_url(lineitem), data=body.encode(), timeout=HTTP_TIMEOUT,
                                  headers={"Authorization": f"Bearer {token}", "Content-Type": SCORE_TYPE})
            if resp.status_code == 401 and not again:  # the token was revoked or expired early: a new one
                self.tokens.forget(platform, scopes)
                continue
            if resp.status_code == 409:  # the LMS has this score or a newer one (our timestamps only increase)
                log.info("LTI score already at the LMS (409): %s", lineitem)
                return
            resp.raise_for_status()
            return

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="lti-grades", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.send_due()
            except Exception:  # noqa: BLE001 - the database away: the next round tries again
                log.exception("LTI grades")
            self._wake.wait(self.period)
            self._wake.clear()

