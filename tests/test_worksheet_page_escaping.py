"""What a student or an instructor typed is text on the worksheet's page, never markup: the name, a free-text answer
and the instructor's comment on it, with ``<script>`` in each, come back escaped in pt and en (the page's templates,
app/templates/, autoescape), and the only scripts of the page are its own file."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.main import create_app
from app.settings import Settings

LABS = Path(__file__).resolve().parent.parent / "labs"
WS, STEP, QUESTION = "pabst-7-conclusoes", "incerteza", "por-que"  # a free-text question
TOKEN = "s3cret-instructor-token"
NAME = "Ana <script>alert('nome')</script>"
ANSWER = "</textarea><script>alert('resposta')</script>"
COMMENT = "<script>alert('comentario')</script> & <b>bom</b>"


class _Page(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.scripts, self.bold, self.text = [], 0, []

    def handle_starttag(self, tag, attrs):
        if tag == "script":
            self.scripts.append(dict(attrs).get("src"))
        self.bold += tag == "b"

    def handle_data(self, data):
        self.text.append(data)


def _parse(html: str) -> _Page:
    p = _Page()
    p.feed(html)
    return p


@pytest.fixture()
def app(tmp_path):
    a = create_app(Settings(database_url=f"sqlite:///{tmp_path / 'p.db'}", instructor_token=TOKEN, labs=LABS),
                   live_lab=False)
    yield a
    a.state.progress.close()


def test_typed_script_is_text_on_the_worksheet_page(app):
    student = TestClient(app)
    assert student.post("/api/student", json={"name": NAME}).status_code == 200
    r = student.post(f"/api/worksheets/{WS}/answers", json={"step": STEP, "question": QUESTION, "answer": ANSWER})
    assert r.status_code == 200, r.text
    teacher = TestClient(app)
    auth = {"Authorization": f"Bearer {TOKEN}"}
    grade_link = next(x for x in teacher.get("/instructor", headers=auth).text.split("'")
                      if x.startswith("/instructor/grade?"))
    from urllib.parse import parse_qsl, urlsplit

    form = dict(parse_qsl(urlsplit(grade_link.replace("&amp;", "&")).query))
    saved = teacher.post("/instructor/grade", headers=auth, follow_redirects=False,
                         data={**form, "points": "1", "comment": COMMENT, "then": "stay"})
    assert saved.status_code == 303, saved.text
    for lang in ("pt", "en"):
        page = student.get(f"/worksheet/{WS}?lang={lang}").text
        assert "<script>alert" not in page and "<b>bom</b>" not in page
        parsed = _parse(page)
        assert parsed.scripts == ["/static/worksheet.js"]  # the page's own script, nothing the student typed
        assert parsed.bold == 0
        text = "".join(parsed.text)
        assert NAME in text and ANSWER in text and COMMENT in text  # shown as typed, as text
