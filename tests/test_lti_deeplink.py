"""LTI Deep Linking end to end on loopback: the teacher's "Selecionar conteúdo" in the stand-in Moodle
(tests/lti_platform.py: lti1p3platform's deep-linking launch, and a return URL that verifies the tool's JWT
against ``/lti/jwks`` and makes the activity with its line item), the lab's picker (app/lti/deeplink.py),
then a student's launch of the activity made and the grade at its new line item.

Failures: a learner's deep-linking launch, a forged, a stale and a replayed pick, a message type the lab
does not take; on the platform's side, an answer signed by a key the tool does not publish and an answer
posted twice.
"""

from __future__ import annotations

import httpx
import jwt
import pytest

from tests.conftest import until
from tests.lti_platform import LEARNER, _forms, rsa_pair
from tests.test_lti import WS, Lab

PICKED = "pabst-2-modelagem"  #: not the worksheet the other LTI tests launch (tests/test_lti.py WS)
STEP, QUESTION = "indutancia", "l-contato"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from tests.conftest import warm_core

    warm_core()
    with Lab(tmp_path_factory.mktemp("lti-dl")) as lab:
        yield lab


@pytest.fixture(autouse=True)
def _reset(lab):
    lab.platform.mutate = None
    yield


def _worksheet(lab, ws_id: str):
    from app.labs import get_worksheet

    return get_worksheet(lab.settings, ws_id)


def _points(lab, ws_id: str) -> float:
    return sum(float(q.points) for st in _worksheet(lab, ws_id).header.steps for q in st.questions)


def _picker(lab, browser, user: str = "u-prof", **kw) -> tuple[httpx.Response, str]:
    """The teacher's deep-linking launch: the picker page and its pick id."""
    r = lab.platform.launch(browser, lab.platform.deep_link_url(user, name="Prof. Carla", **kw))
    assert r.status_code == 200, (r.status_code, r.text[:500])
    forms = [f for f in _forms(r.text) if f["action"] == "/lti/deeplink"]
    assert len(forms) == 1 and forms[0]["method"] == "post", r.text[:500]
    return r, forms[0]["inputs"]["pick"]


def _pick(browser, pick: str, worksheet: str) -> httpx.Response:
    return browser.post("/lti/deeplink", data={"pick": pick, "worksheet": worksheet}, follow_redirects=False)


# ---- the happy path --------------------------------------------------------------------------------
def test_the_teacher_picks_a_worksheet_and_the_grade_reaches_the_line_item_it_made(lab):
    total = _points(lab, PICKED)
    with lab.browser() as b:
        page, pick = _picker(lab, b)
        for ws_id in (WS, PICKED):  # each served worksheet, its id and points, with its button
            assert f"value='{ws_id}'>Escolher / Pick</button>" in page.text and f"<code>{ws_id}</code>" in page.text
        title = _worksheet(lab, PICKED).header.title.pt
        assert title in page.text and f"{total:g} pontos / points" in page.text
        assert _worksheet(lab, PICKED).header.summary.pt in page.text
        assert page.headers["cache-control"] == "no-store"
        answer = _pick(b, pick, PICKED)
    assert answer.status_code == 200, answer.text[:500]
    # the answer's form goes to Moodle by itself, and the page's CSP lets it go there
    assert f"form-action 'self' {lab.platform.base}" in answer.headers["content-security-policy"]
    assert "document.getElementById('dl-return').submit()" in answer.text
    (form,) = _forms(answer.text)
    assert form["action"].startswith(lab.platform.base + "/deeplink/return?course=course-1&id=7&sesskey=")
    made = lab.platform.post_return_form(answer.text)
    assert made.status_code == 200, (made.text, lab.platform.refused)
    (got,) = made.json()["links"]
    assert lab.platform.lineitems[got["lineitem"]] == {"label": title, "resourceId": PICKED, "scoreMaximum": total,
                                                       "resourceLinkId": got["link"]}
    link = lab.platform.dl_links[got["link"]]
    assert link["custom"] == {"worksheet": PICKED} and link["url"] == lab.base + "/lti/launch"
    assert link["title"] == title

    # a student opens the new activity: the picked worksheet, and the grade goes to the line item made
    with lab.browser() as s:
        r = lab.platform.launch(s, lab.platform.link_start_url("u-dl-ana", got["link"], name="Ana Souza"))
        assert r.status_code == 303 and r.headers["location"] == f"/worksheet/{PICKED}", (r.status_code, r.text[:300])
        assert s.get(r.headers["location"]).status_code == 200
        right = float(_worksheet(lab, PICKED).expected(STEP, QUESTION))
        ans = s.post(f"/api/worksheets/{PICKED}/answers", json={"step": STEP, "question": QUESTION, "answer": right,
                                                                "lang": "pt"})
        assert ans.status_code == 200 and ans.json()["feedback"]["correct"], ans.text[:300]
    svc = lab.app.state.lti
    student = svc.store.student_of(lab.platform.base, lab.platform.client_id, "u-dl-ana")
    assert svc.store.link(student, PICKED)["lineitem"] == lab.platform.base + f"/lineitems/{got['lineitem']}?type_id=7"
    s = until(lambda: next((x for x in lab.platform.scores.get(got["lineitem"], []) if x["userId"] == "u-dl-ana"
                            and x.get("scoreGiven")), None),
              f"the score at the new line item ({lab.platform.refused})", 15)
    assert s["scoreGiven"] == pytest.approx(1.0) and s["scoreMaximum"] == pytest.approx(total)
    assert s["gradingProgress"] == "FullyGraded"


def test_the_answer_is_signed_by_the_tools_published_key_with_the_claims_moodle_checks(lab):
    with lab.browser() as b:
        _, pick = _picker(lab, b)
        answer = _pick(b, pick, WS)
    (form,) = _forms(answer.text)
    token = form["inputs"]["JWT"]
    header = jwt.get_unverified_header(token)
    assert header["alg"] == "RS256" and header["kid"] == lab.app.state.lti.keys.active().kid
    published = {k["kid"] for k in httpx.get(lab.base + "/lti/jwks", trust_env=False).json()["keys"]}
    assert header["kid"] in published

    # signed by a key the tool does not publish, under the tool's kid: the platform refuses it
    claims = jwt.decode(token, options={"verify_signature": False})
    stranger, _ = rsa_pair()
    forged = jwt.encode(claims, stranger, algorithm="RS256", headers={"kid": header["kid"]})
    r = httpx.post(form["action"], data={"JWT": forged}, trust_env=False)
    assert r.status_code == 400 and "signature" in r.json()["detail"].lower(), r.text

    # the real one is taken, with what the platform asked for echoed
    taken = len(lab.platform.dl_answers)
    assert lab.platform.post_return_form(answer.text).status_code == 200, lab.platform.refused
    got = lab.platform.dl_answers[taken]["claims"]
    lti, dl = "https://purl.imsglobal.org/spec/lti/claim/", "https://purl.imsglobal.org/spec/lti-dl/claim/"
    assert got["iss"] == lab.platform.client_id and got["aud"] == lab.platform.base and got["nonce"]
    assert 0 < got["exp"] - got["iat"] <= 600
    assert got[lti + "deployment_id"] == lab.platform.deployment
    assert got[lti + "message_type"] == "LtiDeepLinkingResponse" and got[lti + "version"] == "1.3.0"
    assert got[dl + "data"] in lab.platform.dl_requests
    (item,) = got[dl + "content_items"]
    assert item["type"] == "ltiResourceLink" and item["custom"] == {"worksheet": WS}
    assert item["lineItem"]["resourceId"] == WS and item["lineItem"]["scoreMaximum"] == _points(lab, WS)

    # the same answer posted again (its nonce used): refused
    again = lab.platform.post_return_form(answer.text)
    assert again.status_code == 400 and "nonce" in again.json()["detail"], again.text


# ---- failures -----------------------------------------------------------------------------------------
def test_a_learners_deep_link_launch_is_refused_in_one_line(lab):
    with lab.browser() as b:
        r = lab.platform.launch(b, lab.platform.deep_link_url("u-aluno", roles=[LEARNER]))
    assert r.status_code == 403 and "só o professor" in r.text and "only the course&#x27;s teacher" in r.text
    assert "/lti/deeplink" not in r.text


def test_a_forged_pick_is_refused(lab):
    with lab.browser() as b:
        for pick in ("x" * 43, "", "../../etc/passwd"):
            r = _pick(b, pick, PICKED)
            assert r.status_code == 403 and "não vale" in r.text and "not valid" in r.text, r.text[:500]
            assert "dl-return" not in r.text


def test_a_replayed_pick_is_refused_and_a_bad_worksheet_leaves_the_pick_usable(lab):
    with lab.browser() as b:
        _, pick = _picker(lab, b)
        r = _pick(b, pick, "no-such-worksheet")
        assert r.status_code == 404 and "não está" in r.text, r.text[:500]
        assert _pick(b, pick, PICKED).status_code == 200  # the pick was not spent on the worksheet that is not
        again = _pick(b, pick, PICKED)
    assert again.status_code == 403 and "já foi enviada" in again.text and "sent to the LMS already" in again.text
    assert "dl-return" not in again.text


def test_a_pick_older_than_ten_minutes_is_refused(lab):
    from app.lti.deeplink import PICK_PREFIX
    from app.lti.store import states

    with lab.browser() as b:
        _, pick = _picker(lab, b)
        with lab.app.state.lti.store.engine.begin() as c:  # what ten minutes do to the kept settings
            c.execute(states.update().where(states.c.state == PICK_PREFIX + pick).values(expires_at=0.0))
        r = _pick(b, pick, PICKED)
    assert r.status_code == 403 and "10 minutos" in r.text, r.text[:500]


def test_a_message_type_other_than_resource_link_or_deep_linking_is_refused(lab):
    lti = "https://purl.imsglobal.org/spec/lti/claim/"
    lab.platform.mutate = lambda c: c | {lti + "message_type": "LtiSubmissionReviewRequest"}
    with lab.browser() as b:
        r = lab.platform.launch(b, lab.platform.start_url("u-review", worksheet=WS))
    assert r.status_code == 403 and "tipo de mensagem" in r.text, r.text[:500]


def test_the_teacher_may_cancel_and_go_back_to_the_lms_without_a_pick(lab):
    """The picker's "Cancelar": a signed answer with no content item (Moodle closes its dialogue and makes no
    activity), the pick id used up as a pick would."""
    with lab.browser() as b:
        page, pick = _picker(lab, b)
        assert "Cancelar" in page.text
        answer = _pick(b, pick, "-cancel")
        assert answer.status_code == 200, answer.text[:300]
        links_before = len(lab.platform.dl_links)
        assert lab.platform.post_return_form(answer.text).status_code == 200, lab.platform.refused
        assert len(lab.platform.dl_links) == links_before  # nothing made
        claims = lab.platform.dl_answers[-1]["claims"]
        assert claims["https://purl.imsglobal.org/spec/lti-dl/claim/content_items"] == []
        again = _pick(b, pick, WS)  # the page is good for one answer
        assert again.status_code != 200 or "JWT" not in again.text
