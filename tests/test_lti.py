"""LTI 1.3 end to end on loopback: the lab (pylti1p3 behind app/lti/) launched by an
independent platform (``lti1p3platform`` with Moodle's checks, tests/lti_platform.py) on another host name,
an httpx client with a cookie jar as the browser.

Each failure case of the issue is a test: no state cookie, a replayed launch, a bad signature, a wrong
``aud``, an unknown deployment, an expired token, the platform's clock 3 s ahead (accepted) and 120 s
(refused, naming the clock), a rotated platform key, the platform's JWKS down while keys are cached, the
token endpoint answering 503 (the score arrives later, once), two scores in the same second (no 409).
"""

from __future__ import annotations

import threading
import time

import httpx
import pytest

from tests.conftest import free_port, until
from tests.lti_platform import Platform

# the fast tier (`make check`) leaves this module out: ~14 s of servers, processes or long runs
pytestmark = pytest.mark.slow

WS = "pabst-1-malha-aberta"
STEP, QUESTION = "equilibrio", "ie"


class Lab:
    """The lab on 127.0.0.1 (no live lab: LTI and worksheets only), registered with one platform on localhost."""

    def __init__(self, tmp_path, platforms_file: bool = True, platform: dict | None = None, **settings):
        """``platforms_file``: the platform in MAGLEV_LTI_PLATFORMS (else none: dynamic registration's tests);
        ``platform``: the stand-in LMS's arguments (client id, deployment); ``settings``: more of the lab's."""
        import uvicorn

        from app.main import create_app
        from app.server import uvicorn_options
        from app.settings import Settings

        self.port, plat_port = free_port(), free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.platform = Platform(f"http://localhost:{plat_port}", self.base, **(platform or {}))
        if platforms_file:
            (tmp_path / "platforms.toml").write_text(self.platform.toml(), encoding="utf-8")
            settings["lti_platforms"] = tmp_path / "platforms.toml"
        self.settings = Settings(host="127.0.0.1", port=self.port, database_url=f"sqlite:///{tmp_path}/p.db",
                                 lab_workers=0, compute_slots=1, **settings)
        self.app = create_app(self.settings, live_lab=False)
        self.app.state.lti.grades.period = 0.2
        self.servers = [uvicorn.Server(uvicorn.Config(self.app, **{**uvicorn_options(self.settings),
                                                                   "log_level": "warning"})),
                        uvicorn.Server(uvicorn.Config(self.platform.app, host="127.0.0.1", port=plat_port,
                                                      log_level="warning"))]
        self.threads = [threading.Thread(target=s.run, daemon=True) for s in self.servers]

    def __enter__(self):
        for t in self.threads:
            t.start()
        until(lambda: _up(self.base + "/healthz") and _up(self.platform.base + "/jwks"), "the lab and the LMS", 60)
        return self

    def __exit__(self, *exc):
        for s in self.servers:
            s.should_exit = True
        for t in self.threads:
            t.join(timeout=10)

    def browser(self) -> httpx.Client:
        return httpx.Client(base_url=self.base, timeout=30, trust_env=False)

    def expected(self) -> float:
        from app.labs import get_worksheet

        return float(get_worksheet(self.settings, WS).expected(STEP, QUESTION))

    def total(self) -> float:
        from app.labs import get_worksheet

        ws = get_worksheet(self.settings, WS)
        return sum(float(q.points) for st in ws.header.steps for q in st.questions)


def _up(url: str) -> bool:
    try:
        return httpx.get(url, timeout=1, trust_env=False).status_code == 200
    except httpx.HTTPError:
        return False


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from tests.conftest import warm_core

    warm_core()
    with Lab(tmp_path_factory.mktemp("lti")) as lab:
        yield lab


@pytest.fixture(autouse=True)
def _reset(lab):
    p = lab.platform
    p.clock_skew, p.mutate, p.jwks_down, p.token_failures = 0.0, None, False, 0
    yield


def _launch(lab, browser, user: str, **kw):
    return lab.platform.launch(browser, lab.platform.start_url(user, worksheet=WS, **kw))


def _scores_of(lab, user: str, item: str = "li-1") -> list[dict]:
    return [s for s in lab.platform.scores.get(item, []) if s["userId"] == user]


# ---- the happy path --------------------------------------------------------------------------------
def test_a_student_launch_opens_the_worksheet_and_a_correct_answer_reaches_the_line_item(lab):
    with lab.browser() as b:
        r = _launch(lab, b, "u-ana", name="Ana Souza", email="ana@escola.br")
        assert r.status_code == 303 and r.headers["location"] == f"/worksheet/{WS}", (r.status_code, r.text[:300])
        page = b.get(r.headers["location"])
        assert page.status_code == 200 and "Ana Souza" in page.text
        # Moodle named her and brings her back: no personal code to note, no name to change
        assert "id='code-show'" not in page.text and "data-locked='1'" in page.text, page.text[:2000]
        ans = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION,
                                                            "answer": lab.expected(), "lang": "pt"})
        assert ans.status_code == 200 and ans.json()["feedback"]["correct"], ans.text[:300]
    # the launch sent the score as it was (0: nothing answered yet), the answer its new one
    s = until(lambda: next((x for x in _scores_of(lab, "u-ana") if x.get("scoreGiven")), None), "the score at the LMS", 15)
    assert s["gradingProgress"] == "FullyGraded" and s["activityProgress"] == "Completed"
    assert s["scoreGiven"] == pytest.approx(1.0) and s["scoreMaximum"] == pytest.approx(lab.total())
    assert s["timestamp"].endswith("Z") and "." in s["timestamp"]  # microseconds


def test_the_same_lms_user_on_another_computer_is_the_same_student(lab):
    with lab.browser() as one:
        _launch(lab, one, "u-bia", name="Bia Lima")
        r = one.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": 1.234})
        assert r.status_code == 200, r.text[:300]
        mine = one.get(f"/api/worksheets/{WS}/answers").json()
    with lab.browser() as other:  # a new computer: no cookie at all
        r = _launch(lab, other, "u-bia", name="Bia Lima")
        assert r.status_code == 303
        again = other.get(f"/api/worksheets/{WS}/answers").json()
    assert again == mine and again, (mine, again)


def test_jwks_and_config_say_what_an_admin_enters_in_moodle(lab):
    keys = httpx.get(lab.base + "/lti/jwks", trust_env=False).json()["keys"]
    assert keys and all(k["kty"] == "RSA" and k["alg"] == "RS256" and k["kid"] for k in keys)
    assert "d" not in keys[0]  # the public half only
    cfg = httpx.get(lab.base + "/lti/config?format=json", trust_env=False).json()
    assert cfg["initiate_login_url"] == lab.base + "/lti/login"
    assert cfg["redirection_uris"] == [lab.base + "/lti/launch"] and cfg["public_keyset_url"] == lab.base + "/lti/jwks"
    page = httpx.get(lab.base + "/lti/config", trust_env=False)
    assert "URL de início de login" in page.text and lab.platform.client_id in page.text


def test_an_instructor_launch_is_shown_the_class_panel_not_a_student_record(lab):
    with lab.browser() as b:
        r = _launch(lab, b, "u-prof", name="Prof. Carla",
                    roles=["http://purl.imsglobal.org/vocab/lis/v2/membership#Instructor"])
        assert r.status_code == 303 and r.headers["location"] == "/instructor", (r.status_code, r.text[:300])
        page = b.get("/instructor")  # the course's panel, without the lab's token (tests/test_lti_roster.py)
        assert page.status_code == 200 and "Turma do Moodle" in page.text
    assert lab.app.state.lti.store.student_of(lab.platform.base, lab.platform.client_id, "u-prof") is None


def test_the_lab_may_be_framed_by_the_platform_only(lab):
    csp = httpx.get(lab.base + f"/worksheet/{WS}", trust_env=False).headers["content-security-policy"]
    assert f"frame-ancestors 'self' {lab.platform.base}" in csp


# ---- failures ----------------------------------------------------------------------------------------
def test_a_launch_without_the_state_cookie_says_open_in_a_new_window(lab):
    with lab.browser() as b:
        r = b.get(lab.platform.start_url("u-cookie", worksheet=WS), follow_redirects=False)
        form = httpx.get(r.headers["location"], trust_env=False).json()
    with lab.browser() as no_cookies:  # third-party cookies blocked: the state cookie never came back
        r = no_cookies.post(form["action"], data={"id_token": form["id_token"], "state": form["state"]})
    assert r.status_code == 400 and "nova janela" in r.text.lower()


def test_a_replayed_launch_post_is_refused(lab):
    with lab.browser() as b:
        r = b.get(lab.platform.start_url("u-replay", worksheet=WS), follow_redirects=False)
        form = httpx.get(r.headers["location"], trust_env=False).json()
        data = {"id_token": form["id_token"], "state": form["state"]}
        assert b.post(form["action"], data=data, follow_redirects=False).status_code == 303
        again = b.post(form["action"], data=data, follow_redirects=False)
    assert again.status_code == 403 and "já foi usado" in again.text


@pytest.mark.parametrize("mutate, says", [
    (lambda c: c, None),  # the control: signed again unchanged, accepted
    (lambda c: c | {"aud": "another-tool"}, "outra ferramenta"),
    (lambda c: c | {"https://purl.imsglobal.org/spec/lti/claim/deployment_id": "99"}, "deployment id"),
    (lambda c: c | {"exp": c["exp"] - 3600, "iat": c["iat"] - 3700}, "expirou"),
], ids=["control", "wrong-aud", "unknown-deployment", "expired"])
def test_a_launch_with_bad_claims_is_refused_with_one_line(lab, mutate, says):
    lab.platform.mutate = mutate
    with lab.browser() as b:
        r = _launch(lab, b, "u-bad")
    if says is None:
        assert r.status_code == 303, r.text[:300]
    else:
        assert r.status_code in (400, 403) and says in r.text, r.text[:500]


def test_a_bad_signature_is_refused(lab):
    from tests.lti_platform import rsa_pair

    stranger, _ = rsa_pair()

    def resign(c):  # signed by a key the platform does not publish, under the platform's kid
        import jwt

        lab.platform._forged = jwt.encode(c, stranger, algorithm="RS256", headers={"kid": lab.platform.registration.get_kid()})
        return c

    lab.platform.mutate = resign
    with lab.browser() as b:
        r = b.get(lab.platform.start_url("u-forged", worksheet=WS), follow_redirects=False)
        form = httpx.get(r.headers["location"], trust_env=False).json()
        r = b.post(form["action"], data={"id_token": lab.platform._forged, "state": form["state"]})
    assert r.status_code == 403 and "assinatura" in r.text


@pytest.mark.parametrize("skew, ok", [(3.0, True), (120.0, False)])
def test_the_platform_clock_ahead(lab, skew, ok):
    lab.platform.clock_skew = skew
    with lab.browser() as b:
        r = _launch(lab, b, f"u-clock-{int(skew)}")
    if ok:
        assert r.status_code == 303, r.text[:300]
    else:
        assert r.status_code == 403 and "relógio" in r.text and "adiantado" in r.text, r.text[:500]


def test_a_rotated_platform_key_is_fetched_again(lab):
    with lab.browser() as b:
        assert _launch(lab, b, "u-rot-1").status_code == 303  # the old key cached
    lab.platform.rotate_key()
    with lab.browser() as b:
        assert _launch(lab, b, "u-rot-2").status_code == 303  # a new kid: the JWKS fetched again


def test_the_platform_jwks_down_while_keys_are_cached(lab):
    with lab.browser() as b:
        assert _launch(lab, b, "u-jwks-1").status_code == 303
    lab.platform.jwks_down = True
    with lab.browser() as b:
        assert _launch(lab, b, "u-jwks-2").status_code == 303


def test_the_token_endpoint_down_keeps_the_score_queued_and_it_arrives_once(lab):
    lab.platform.token_failures = 2
    lab.app.state.lti.grades.tokens._cache.clear()  # a token must be asked for
    with lab.browser() as b:
        _launch(lab, b, "u-down", name="Davi Rocha")
        r = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": lab.expected()})
        assert r.status_code == 200, r.text[:300]
    row = until(lambda: next((r for r in lab.app.state.lti.store.outbox_rows()
                              if r["last_error"] and r["sent_at"] is None), None), "the failed try noted", 15)
    assert "503" in row["last_error"]
    try:
        got = until(lambda: [x for x in _scores_of(lab, "u-down") if x.get("scoreGiven")], "the score after the LMS"
                    " came back", 40)
    except AssertionError as exc:
        raise AssertionError(f"{exc}: outbox {lab.app.state.lti.store.outbox_rows()}; LMS {lab.platform.scores};"
                             f" refused {lab.platform.refused}") from None
    time.sleep(1.0)
    given = [x for x in _scores_of(lab, "u-down") if x.get("scoreGiven")]
    assert len(given) == len(got) == 1, lab.platform.scores  # once: the newest score alone, not each try


def test_two_scores_in_the_same_second_are_both_taken(lab):
    with lab.browser() as b:
        _launch(lab, b, "u-fast", name="Flávia Reis")
        for a in (1.0, lab.expected()):
            r = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": a})
            assert r.status_code == 200, r.text[:300]
    svc = lab.app.state.lti
    student = svc.store.student_of(lab.platform.base, lab.platform.client_id, "u-fast")
    for _ in range(3):  # three changes within a second: each a newer timestamp
        svc.grades.changed(student, WS)
        svc.grades.send_due()
    assert not [x for x in lab.platform.refused if x[0] == 409], lab.platform.refused
    assert _scores_of(lab, "u-fast")[-1]["scoreGiven"] == pytest.approx(1.0)


# ---- what a browser needs (the walk in Chromium: tests/test_lti_browser.py) -------------------------
def test_a_login_inside_an_iframe_tries_a_cookie_before_going_to_the_lms(lab):
    """Inside the LMS's iframe (``Sec-Fetch-Dest: iframe``) the login page tries a cookie and goes on, or offers
    the same login in a new window: before the LMS's authentication, whose launch hint Moodle uses once."""
    start = lab.platform.start_url("u-frame", worksheet=WS)
    with lab.browser() as b:
        r = b.get(start, headers={"Sec-Fetch-Dest": "iframe"}, follow_redirects=False)
        assert r.status_code == 200 and "Abrir em nova janela" in r.text and "lti1p3-state-" in r.headers["set-cookie"]
        assert "/auth?" in r.text and "lti1p3_new_window=1" in r.text and "target='_blank'" in r.text
        assert "SameSite" not in r.headers["set-cookie"]  # over http: no Lax that a cross-site POST would drop
        again = r.text.split("id='lti-new-window' href='")[1].split("'")[0].replace("&amp;", "&")
        r = b.get(again, headers={"Sec-Fetch-Dest": "document"}, follow_redirects=False)
        assert r.status_code == 302 and r.headers["location"].startswith(lab.platform.base + "/auth?")
        r = b.get(again, headers={"Sec-Fetch-Dest": "iframe"}, follow_redirects=False)
        assert r.status_code == 302  # the new window's login is not checked again


def test_a_launch_on_a_shared_computer_stamps_the_activity(lab):
    """MAGLEV_SHARED_IDLE_MINUTES: without the launch's activity stamp the worksheet took the Moodle student as
    idle, and the page opened as a new anonymous record ("A sessão anterior foi encerrada...")."""
    settings = lab.app.state.settings
    before = settings.shared_idle_minutes
    object.__setattr__(settings, "shared_idle_minutes", 5)
    try:
        with lab.browser() as b:
            r = _launch(lab, b, "u-shared", name="Sara Dias")
            assert r.status_code == 303 and "maglev_active=" in ";".join(r.headers.get_list("set-cookie"))
            page = b.get(r.headers["location"])
            assert "Sara Dias" in page.text and "sem atividade" not in page.text
    finally:
        object.__setattr__(settings, "shared_idle_minutes", before)


def test_the_tools_key_rotated_from_the_command_line_is_published_with_the_old_one(lab, capsys):
    """``maglev-lab lti rotate-key``: a new active key; the old one stays on /lti/jwks (Moodle caches a tool's
    keys), and after the restart the lab reads it at, a grade's token assertion signed with it is taken."""
    from maglev.cli import main

    before = {k["kid"] for k in httpx.get(lab.base + "/lti/jwks", trust_env=False).json()["keys"]}
    assert main(["lti", "rotate-key", "--database", lab.settings.database_url]) == 0
    assert "retired" in capsys.readouterr().out
    svc = lab.app.state.lti
    svc.keys._keys = None  # what a restart does: the keys read again
    svc.grades.tokens._cache.clear()
    now = {k["kid"] for k in httpx.get(lab.base + "/lti/jwks", trust_env=False).json()["keys"]}
    assert before < now and svc.keys.active().kid in now - before
    with lab.browser() as b:
        _launch(lab, b, "u-rotated", name="Rui Prado")
        r = b.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": lab.expected()})
        assert r.status_code == 200, r.text[:300]
    until(lambda: [x for x in _scores_of(lab, "u-rotated") if x.get("scoreGiven")], "the score signed with the new"
          f" key (refused: {lab.platform.refused})", 20)


def test_the_page_script_tries_the_cookie_set_cookie_writes():
    """The iframe's cookie check (a script) and the server's cross-site cookie carry the same attributes: one
    constant, and the header set_cookie writes has each of them."""
    from starlette.responses import Response

    from app.routes.lti import _cookie_check
    from app.security import CROSS_SITE_ATTRS, set_cookie

    resp = Response()
    set_cookie(resp, "maglev_x", "1", cross_site=True)
    header = resp.headers["set-cookie"].lower()
    for attr in filter(None, (a.strip().lower() for a in CROSS_SITE_ATTRS.split(";"))):
        assert attr in header, (attr, header)
    page = _cookie_check("https://lms.example/auth?x=1", {"iss": "https://lms.example"}, secure=True).body.decode()
    assert CROSS_SITE_ATTRS in page
