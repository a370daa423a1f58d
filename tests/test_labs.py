"""Lab worksheets: every file in labs/ passes check, its questions are answered right by their own
reference configuration, wrong answers get feedback, schema errors name file and line, an
instructor's edit changes the expected answer, and nothing in a file is ever executed."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest

from maglev import labs
from maglev.labs import LabError, LabLibrary, folder_signature, labs_check, labs_new, load_worksheet
from maglev.labs.compute import evaluate

# the fast tier (`make check`) leaves this module out: ~10 s of servers, processes or long runs
pytestmark = pytest.mark.slow

LABS = Path(__file__).resolve().parent.parent / "labs"
FILES = sorted(LABS.glob("*.md"))


@pytest.fixture(scope="module")
def sheets():
    return {f.name: load_worksheet(f) for f in FILES}


def test_there_is_a_worksheet_per_chapter_and_source():
    names = {f.stem for f in FILES}
    assert {f"pabst-{n}" for n in range(1, 8)} <= {"-".join(n.split("-")[:2]) for n in names}
    assert any(n.startswith("elias") for n in names) and any(n.startswith("specht") for n in names)
    assert len(FILES) >= 9


def test_every_worksheet_passes_check():
    out = io.StringIO()
    assert labs_check(LABS, out=out) == 0, out.getvalue()
    assert "all" in out.getvalue()


@pytest.mark.parametrize("name", [f.name for f in FILES])
def test_questions_answered_right_by_their_own_reference_configuration(sheets, name):
    ws = sheets[name]
    assert not ws.problems
    assert len(ws.questions) >= 4
    for (step, qid), cq in ws.questions.items():
        q = cq.q
        if q.kind == "controller":  # its solution passes (wrong laws: tests/test_law_worksheets.py)
            assert q.solution, (name, step, qid, "a controller question without a solution")
            for lang in ("pt", "en"):
                fb = ws.check(step, qid, q.solution_text(), lang=lang)
                assert fb.correct and fb.points == q.points, (name, step, qid, fb.message)
            continue
        if q.kind == "text":  # graded by hand: no expected answer; stored as awaiting the instructor
            assert cq.expected is None and ws.expected(step, qid) is None
            fb = ws.check(step, qid, "uma explicação", lang="pt")
            assert not fb.correct and fb.valid and fb.points == 0 and "aguardando" in fb.message
            continue
        if q.kind == "choice":
            ans = cq.expected
        else:
            # the student's "run": the question's own reference configuration, evaluated afresh
            ans = evaluate(q.answer, ws.config(step, q.answer.set), ws.header.duration)
        for lang in ("pt", "en"):
            fb = ws.check(step, qid, ans, lang=lang)
            assert fb.correct, (name, step, qid, fb)
            assert fb.points == q.points


@pytest.mark.parametrize("name", [f.name for f in FILES])
def test_wrong_answers_fail_with_feedback(sheets, name):
    ws = sheets[name]
    for (step, qid), cq in ws.questions.items():
        q = cq.q
        if q.kind in ("controller", "text"):
            continue  # tests/test_law_worksheets.py; a text question has no wrong answer (graded by hand)
        if q.kind == "choice":
            wrong = next(c.id for c in q.choices if c.id != cq.expected)
            fb = ws.check(step, qid, wrong, lang="en", attempt=1)
            assert not fb.correct and fb.message
            continue
        e = cq.expected
        wrong = e * 1.5 + (1.0 if e == 0 else 0.0)
        fb = ws.check(step, qid, wrong, lang="pt")
        assert not fb.correct and fb.message and fb.valid
        if e != 0:
            assert fb.direction == ("high" if wrong > e else "low")
            assert abs(fb.relative_error) == pytest.approx(0.5, rel=1e-6)
        assert "expected" not in fb.to_json()  # not revealed to the browser unless asked


def test_feedback_says_how_far_off_and_shows_hints(sheets):
    ws = sheets["pabst-1-malha-aberta.md"]
    e = ws.questions[("equilibrio", "ie")].expected
    low = ws.check("equilibrio", "ie", f"{e * 0.9:.6f}".replace(".", ","), lang="pt", attempt=1)
    assert not low.correct and low.direction == "low" and "um pouco baixo" in low.message  # a band, no %
    assert low.relative_error == pytest.approx(-0.1, abs=1e-5)
    assert low.hint and "sqrt" in low.hint  # first hint, LaTeX intact
    second = ws.check("equilibrio", "ie", e * 0.9, lang="en", attempt=2)
    assert second.hint != low.hint and "Buoyancy" in second.hint
    milli = ws.check("equilibrio", "ie", e * 1000, lang="en")
    # the factor is the instructor's (on the object); the student's message names none
    assert milli.factor == pytest.approx(1000) and "1000" not in milli.message and "much too high" in milli.message
    ok = ws.check("equilibrio", "ie", f"{e:.4g}", lang="en")
    assert ok.correct and ok.to_json()["expected"] == pytest.approx(e)
    # a measurement read 28 % off (or sqrt(2) off) is no unit slip: no factor on a measure question
    m = next((s_.id, q.id) for s_ in ws.header.steps for q in s_.questions if q.kind == "measure")
    me = ws.questions[m].expected
    for k in (1.28, 2 ** 0.5, 1000):
        assert ws.check(*m, me * k, lang="en").factor is None
    bad = ws.check("equilibrio", "ie", "abc", lang="en")
    assert not bad.correct and not bad.valid


def test_to_json_keeps_latex_and_hides_answers(sheets):
    ws = sheets["pabst-5-malha-interna.md"]
    page = ws.to_json("en")
    assert page["title"].startswith("The inner current loop")
    assert any(s["kind"] == "math_display" for s in page["intro"]["segments"])
    q = page["steps"][1]["questions"][0]
    assert "\\zeta" in q["prompt"]["markdown"] and "expected" not in q
    assert "expected" in ws.to_json("pt", answers=True)["steps"][1]["questions"][0]
    assert page["steps"][2]["reproduce"] == "pabst-table-2"
    assert "sampling.f0" in page["open"]


def test_a_step_reproduces_a_table_of_its_source(sheets):
    tab = sheets["pabst-5-malha-interna.md"].reproduce("discretizacoes")
    assert tab["kind"] == "table" and len(tab["rows"]) == 9
    d3_2k = next(r for r in tab["rows"] if r[0] == 3 and r[1] == 2.0)
    assert d3_2k[4] == pytest.approx(1.0466, rel=0.1)  # eq. 53 as printed: the thesis's P_ei
    fig = sheets["pabst-1-malha-aberta.md"].reproduce("modelo-e-fonte")  # shown once the contact is predicted and measured
    assert fig["kind"] == "series" and len(fig["x"]["values"]) == len(fig["series"][0]["values"]) > 100


def _copy(tmp_path, name):
    dst = tmp_path / name
    shutil.copy(LABS / name, dst)
    return dst


def test_an_instructor_edit_of_a_parameter_changes_the_expected_answer(tmp_path):
    f = _copy(tmp_path, "pabst-1-malha-aberta.md")
    before = load_worksheet(f).questions[("equilibrio", "ie")].expected
    text = f.read_text(encoding="utf-8")
    f.write_text(text.replace('"inner.open_loop_x_e" = 0.02', '"inner.open_loop_x_e" = 0.02\n"plant.mass" = 0.002'),
                 encoding="utf-8")
    after = load_worksheet(f).questions[("equilibrio", "ie")].expected
    assert after == pytest.approx(before * (0.002 / 1.0448e-3) ** 0.5, rel=1e-3)
    g = _copy(tmp_path, "pabst-5-malha-interna.md")
    ws = load_worksheet(g)
    kp = ws.questions[("projeto", "kp")].expected
    g.write_text(g.read_text(encoding="utf-8").replace('"inner.discretization" = 2\n',
                                                       '"inner.discretization" = 2\n"inner.settling_time" = 0.008\n', 1),
                 encoding="utf-8")
    assert load_worksheet(g).questions[("projeto", "kp")].expected != pytest.approx(kp, rel=1e-3)


def test_schema_errors_name_file_and_line(tmp_path):
    f = _copy(tmp_path, "pabst-2-modelagem.md")
    lines = f.read_text(encoding="utf-8").splitlines()
    n = next(i for i, ln in enumerate(lines) if ln.startswith('kind = "number"'))
    lines[n] = 'kind = "numero"'
    f.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(LabError) as exc:
        load_worksheet(f)
    assert f"{f}:{n + 1}:" in str(exc.value) and "kind" in str(exc.value)
    # a TOML syntax error, an unknown control, a missing translation
    bad = tmp_path / "bad.md"
    bad.write_text(lines_text := (LABS / "pabst-2-modelagem.md").read_text(encoding="utf-8").replace(
        'open = ["reference.mean"', 'open = ["reference.meen"'), encoding="utf-8")
    with pytest.raises(LabError) as exc:
        load_worksheet(bad)
    line = next(i for i, ln in enumerate(lines_text.splitlines(), 1) if "reference.meen" in ln)
    assert f"{bad}:{line}:" in str(exc.value) and "reference.meen" in str(exc.value)
    bad.write_text(lines_text.replace("title.en = \"The inductance depends on the position\"\n", ""), encoding="utf-8")
    with pytest.raises(LabError) as exc:
        load_worksheet(bad)
    assert "title.en" in str(exc.value) and "translation" in str(exc.value)
    bad.write_text((LABS / "pabst-2-modelagem.md").read_text(encoding="utf-8").replace("::: forca en", "::: forca_x en"),
                   encoding="utf-8")
    with pytest.raises(LabError) as exc:
        load_worksheet(bad)
    assert "missing translation" in str(exc.value) and "forca_x" in str(exc.value)
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 1 and "bad.md:" in out.getvalue()


def test_latex_in_a_double_quoted_string_is_reported(tmp_path):
    f = tmp_path / "q.md"
    labs_new("q", tmp_path, out=io.StringIO())
    text = f.read_text(encoding="utf-8")
    f.write_text(text.replace("prompt.en = 'Compute", 'prompt.en = "$\\frac{1}{2}$ Compute').replace(
        "(eq. 60).'\nunit", '(eq. 60)."\nunit', 1), encoding="utf-8")
    with pytest.raises(LabError) as exc:
        load_worksheet(f)
    assert "single quotes" in str(exc.value)


def test_failing_computed_answers_are_reported(tmp_path):
    f = tmp_path / "q.md"
    labs_new("q", tmp_path, out=io.StringIO())
    f.write_text(f.read_text(encoding="utf-8").replace('compute = "equilibrium_current"', 'design = "gains.inner.nope"'),
                 encoding="utf-8")
    ws = load_worksheet(f)
    assert ws.problems and "nope" in ws.problems[0] and f"{f}:" in ws.problems[0]
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 1


def test_no_code_execution_from_a_file(tmp_path):
    sentinel = tmp_path / "pwned"
    payloads = [
        f'compute = "__import__(\'os\').system(\'touch {sentinel}\')"',
        f'simulate = "__import__(\'os\').system(\'touch {sentinel}\')"',
        f'design = "__class__.__init__.__globals__"',
        f'simulate = "eval(x)"',
    ]
    for i, payload in enumerate(payloads):
        f = tmp_path / f"evil{i}.md"
        labs_new(f"evil{i}", tmp_path, out=io.StringIO())
        text = f.read_text(encoding="utf-8")
        f.write_text(text.replace('compute = "equilibrium_current", args = { x_e = 0.02 }', payload), encoding="utf-8")
        try:
            ws = load_worksheet(f)
        except LabError:
            continue
        assert ws.problems, payload  # rejected as an unknown computation, path or statistic
        assert ws.questions[("equilibrio", "ie")].error
    assert not sentinel.exists()


def test_labs_new_scaffolds_a_worksheet_that_passes_check(tmp_path):
    out = io.StringIO()
    assert labs_new("meu-roteiro", tmp_path / "novos", out=out) == 0
    assert labs_check(tmp_path / "novos", out=io.StringIO()) == 0
    assert labs_new("meu-roteiro", tmp_path / "novos", out=io.StringIO()) == 1  # never overwrites
    assert labs_new("Mau Nome!", tmp_path, out=io.StringIO()) == 2


def test_library_picks_up_a_changed_file_without_restart(tmp_path):
    labs_new("a", tmp_path, out=io.StringIO())
    lib = LabLibrary(tmp_path)
    assert [w.id for w in lib.list()] == ["a"]
    sig = folder_signature(tmp_path)
    assert not lib.changed()
    f = tmp_path / "a.md"
    before = lib.get("a").questions[("equilibrio", "ie")].expected
    text = f.read_text(encoding="utf-8").replace("x_e = 0.02", "x_e = 0.03")
    f.write_text(text, encoding="utf-8")
    import os
    st = f.stat()
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    assert folder_signature(tmp_path) != sig and lib.changed()
    assert lib.get("a").questions[("equilibrio", "ie")].expected == pytest.approx(before * 1.5)
    f.write_text("+++\nbroken", encoding="utf-8")
    os.utime(f, ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000))
    assert lib.get("a").id == "a"  # the last good version stays served
    assert "a.md" in lib.errors
    labs_new("b", tmp_path, out=io.StringIO())
    assert {w.id for w in lib.list()} == {"a", "b"}


def test_parse_number_accepts_how_students_type():
    for text, v in [("0,5", 0.5), ("1.5e-3", 1.5e-3), ("1,5e-3", 1.5e-3), ("2 x 10^-3", 2e-3), ("-3", -3.0),
                    ("4,7772×10⁸", 4.7772e8)]:
        assert labs.parse_number(text) == pytest.approx(v)
    for bad in ("", "1.000,5", "abc", "nan", "inf"):
        with pytest.raises(ValueError):
            labs.parse_number(bad)
