"""maglev/labs/lint.py: the warnings ``labs check`` lists for
a prediction its measurement accepts, a number shown before the question it answers, and an answer
``POST /api/design`` returns; each on small worksheets written here, flagging what it should and quiet
otherwise (the false positives a text is full of: steps, equations, years, other units, thousands)."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pytest

from maglev.labs import load_worksheet
from maglev.labs import lint
from maglev.labs.lint import in_unit, shown_numbers


def _sheet(tmp: Path, questions: str, intro_pt: str = "Introdução.", intro_en: str = "Introduction.",
           step_pt: str = "Texto do passo.", step_en: str = "Step text.", name: str = "w") -> Path:
    head = textwrap.dedent('''\
        +++
        id = "{name}"
        title.pt = "Roteiro de teste"
        title.en = "Test worksheet"
        source = "Pabst (2018)"
        section = "2.2, eq. 60"
        preset = "pabst-pid"
        open = ["reference.mean", "sampling.f0"]

        [set]
        "reference.kind" = "constant"
        "reference.mean" = 0.02
        "initial.x" = 0.02

        [[steps]]
        id = "equilibrio"
        title.pt = "Corrente de equilíbrio"
        title.en = "Equilibrium current"
        ''').format(name=name)
    body = textwrap.dedent(f'''\
        +++

        ::: intro pt
        {intro_pt}

        ::: intro en
        {intro_en}

        ::: equilibrio pt
        {step_pt}

        ::: equilibrio en
        {step_en}
        ''')
    p = tmp / f"{name}.md"
    p.write_text(head + textwrap.dedent(questions) + body, encoding="utf-8")
    return p


def _q(qid: str, x_e: float = 0.02, tol: float = 0.02, prompt_pt: str = "Calcule $i_e$.",
       prompt_en: str = "Compute $i_e$.", extra: str = "") -> str:
    """A number question: the equilibrium current at x_e (1,6402 A at 20 mm, 3,2805 A at 40 mm)."""
    return (f'\n[[steps.questions]]\nid = "{qid}"\nkind = "number"\nprompt.pt = \'{prompt_pt}\'\n'
            f"prompt.en = '{prompt_en}'\nunit = \"A\"\ntolerance = {tol}\n"
            f"answer = {{ compute = \"equilibrium_current\", args = {{ x_e = {x_e} }} }}\n{extra}")


def _lines(ws, fn) -> list[str]:
    return fn(ws)


# -- a. predictions --------------------------------------------------------------------------------------
def test_a_prediction_the_measurements_tolerance_accepts_is_flagged_with_both_values(tmp_path):
    ws = load_worksheet(_sheet(tmp_path, _q("previsao", 0.02, extra='predicts = "medida"\n')
                               + _q("medida", 0.0201, tol=0.02)))
    got = lint.prediction_warnings(ws)
    assert len(got) == 1, got
    pt, en = got[0].split(" [en: ")
    assert "a pergunta 'equilibrio/previsao' prevê 'equilibrio/medida'" in pt and "tolerância da medição (2 %)" in pt
    assert re.search(r"previsto 1,6402, medido 1,648\d A", pt), pt  # 20 and 20,1 mm: 0,5 % apart
    assert re.search(r"predicted 1\.6402, measured 1\.648\d A", en), en
    assert got[0].startswith(f"{ws.path}:")


def test_a_prediction_the_measurement_excludes_is_quiet(tmp_path):
    ws = load_worksheet(_sheet(tmp_path, _q("previsao", 0.02, extra='predicts = "medida"\n')
                               + _q("medida", 0.0201, tol=0.002)))  # 0,5 % apart, 0,2 % tolerance
    assert lint.prediction_warnings(ws) == []


def test_an_unpaired_prediction_is_flagged_by_its_id_or_its_prompt(tmp_path):
    ws = load_worksheet(_sheet(tmp_path, _q("ie-previsto", 0.02) + _q("ie", 0.0201)
                               + _q("outra", 0.04, prompt_pt="Preveja a corrente a 40 mm.",
                                    prompt_en="Predict the current at 40 mm.")))
    got = lint.prediction_warnings(ws)
    text = "\n".join(got)
    assert "a pergunta 'equilibrio/ie-previsto' parece uma previsão" in text and "predicts = 'equilibrio/ie'?" in text
    assert re.search(r"e 'equilibrio/ie' aceita o seu valor: previsto 1,6402, medido 1,648\d", text), text
    assert "a pergunta 'equilibrio/outra' parece uma previsão" in text
    assert len(got) == 3, got


def test_ordinary_questions_are_no_predictions(tmp_path):
    ws = load_worksheet(_sheet(tmp_path, _q("ie", 0.02) + _q("ie40", 0.04)))
    assert lint.prediction_warnings(ws) == []


# -- b. numbers shown before the question ----------------------------------------------------------------
def test_the_introduction_giving_a_later_answer_is_flagged_at_its_line(tmp_path):
    p = _sheet(tmp_path, _q("ie", 0.02), intro_pt="Vamos ver.\nA corrente fica em 1,64 A.",
               intro_en="Let us see.\nThe current settles at 1.64 A.")
    ws = load_worksheet(p)
    got = lint.shown_warnings(ws)
    assert len(got) == 2, got  # once per language
    lines = p.read_text(encoding="utf-8").splitlines()
    for g, lang, word in ((got[0], "pt", "1,64 A"), (got[1], "en", "1.64 A")):
        where, _, msg = g.partition(": ")
        n = int(where.rsplit(":", 1)[1])
        assert word in lines[n - 1], (n, lines[n - 1])
        assert f"a introdução mostra {word} ({lang}) antes de a pergunta 'equilibrio/ie' pedi-lo" in msg
        assert "resposta esperada é 1,6402 A" in msg and "[en: the introduction shows" in msg


def test_an_earlier_explanation_or_the_own_prompt_giving_the_answer_is_flagged(tmp_path):
    first = _q("ie", 0.02, extra="explain.pt = 'Cerca de 1,64 A; a 40 mm seriam uns 3,28 A.'\n"
                                  "explain.en = 'About 1.64 A; at 40 mm about 3.28 A.'\n")
    own = _q("ie40", 0.04, prompt_pt="Confirme que a corrente a 40 mm é 3,28 A.",
             prompt_en="Check that the current at 40 mm is 3.28 A.")
    got = lint.shown_warnings(load_worksheet(_sheet(tmp_path, first + own)))
    text = "\n".join(got)
    assert "a explicação de 'equilibrio/ie' mostra 3,28 A (pt) antes de a pergunta 'equilibrio/ie40'" in text
    assert "o enunciado de 'equilibrio/ie40' mostra 3,28 A (pt)" in text
    assert "'equilibrio/ie' pedi-lo" not in text  # its own explanation comes after it
    assert len(got) == 4, got


@pytest.mark.parametrize("pt, en", [
    ("Veja a eq. 60 e a Figura 2, da seção 1.6; Pabst (2018) usa 2 polos.",
     "See eq. 60 and Figure 2, of section 1.6; Pabst (2018) uses 2 poles."),
    ("A esfera fica a 1,64 mm da bobina.", "The sphere is 1.64 mm from the coil."),  # another unit
    ("São 1.640 amostras.", "That is 1,640 samples."),  # thousands, not 1,64
    ("Uma corrente de $1{,}7$ A seria alta demais.", "A current of $1.7$ A would be too high."),  # outside 2 %
])
def test_numbers_that_answer_nothing_are_not_flagged(tmp_path, pt, en):
    ws = load_worksheet(_sheet(tmp_path, _q("ie", 0.02), intro_pt=pt, intro_en=en))
    assert lint.shown_warnings(ws) == []


def test_a_small_integer_answers_only_with_the_questions_unit():
    assert [v for _, v, *_ in shown_numbers("De 2 em 2 passos, 3 vezes", "pt")] == [2, 2, 3]
    q = type("Q", (), {"rel_tol": 0.02, "abs_tolerance": 0.0, "unit": "V"})()
    assert lint._answering("ajuste 3 vezes", "pt", 3.0, q) is None
    assert lint._answering("a tensão cai a 3 V", "pt", 3.0, q)[2] == "3 V"


def test_numbers_are_read_as_a_student_reads_them():
    def vals(t, lang):
        return [(v, u) for _, v, u, *_ in shown_numbers(t, lang)]
    assert vals("1.364,5 Hz e 0,170 s", "pt") == [(1364.5, "Hz"), (0.170, "s")]
    assert vals("1,364.5 Hz and 0.170 s", "en") == [(1364.5, "Hz"), (0.170, "s")]
    assert vals(r"$2{,}5237\times10^{-2}$ A", "pt") == [(pytest.approx(0.025237), "A")]
    assert vals("0,035, 0,19 e 0,11 mm", "pt") == [(0.035, "mm"), (0.19, "mm"), (0.11, "mm")]
    assert vals("−611,875", "pt") == [(-611.875, "")]
    assert in_unit(2.0, "kHz", "Hz") == 2000.0 and in_unit(20.0, "mm", "m") == pytest.approx(0.02)
    assert in_unit(0.02, "m", "A") is None and in_unit(1.2, "", "") == 1.2 and in_unit(1.2, "s", "") is None


# -- c. answers POST /api/design returns -------------------------------------------------------------------
def _design_q(qid: str, lab: str | None) -> str:
    return (f'\n[[steps.questions]]\nid = "{qid}"\nkind = "number"\nprompt.pt = \'O ganho $K_p$ da malha interna?\'\n'
            f"prompt.en = 'The inner loop gain $K_p$?'\nunit = \"V/A\"\n"
            f'answer = {{ design = "gains.inner.kp" }}\n' + (f'lab = "{lab}"\n' if lab else ""))


def test_an_answer_the_design_route_returns_is_listed_with_its_path_and_who_reads_it(tmp_path):
    ws = load_worksheet(_sheet(tmp_path, _design_q("kp", "read") + _q("ie", 0.02), name="a"))
    got = lint.design_route_warnings(ws)
    assert len(got) == 1, got  # the equilibrium current is no number of the report
    pt, en = got[0].split(" [en: ")
    assert "pergunta 'equilibrio/kp'" in pt and 'POST /api/design {"preset": "pabst-pid"' in pt
    assert "a devolve em gains.inner.kp = " in pt and "os alunos podem lê-lo lá (lab = 'read')" in pt
    assert "returns it at gains.inner.kp" in en and "students can read it there" in en
    ws = load_worksheet(_sheet(tmp_path, _design_q("kp", "conceal"), name="b"))
    got = lint.design_route_warnings(ws)
    assert len(got) == 1 and "negado aos alunos enquanto este roteiro estiver aberto" in got[0], got


def test_labs_check_lists_the_lints_as_notes_and_still_passes(tmp_path):
    import io

    from maglev.labs import labs_check

    _sheet(tmp_path, _q("previsao", 0.02, extra='predicts = "medida"\n') + _q("medida", 0.0201),
           intro_pt="A corrente fica em 1,64 A.", intro_en="The current settles at 1.64 A.")
    out = io.StringIO()
    assert labs_check(tmp_path, out=out) == 0, out.getvalue()
    text = out.getvalue()
    assert "aviso: " in text and "prevê 'equilibrio/medida'" in text and "a introdução mostra 1,64 A" in text
