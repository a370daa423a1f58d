"""Every label of the lab has both languages, and every one the view asks for exists."""

import math
import re
from pathlib import Path

import pytest

from app.live.i18n import _T
from maglev.controls import CONTROLS, GROUPS
from maglev.measurements import READOUTS


def test_every_translation_has_both_languages():
    for key, (pt, en) in _T.items():
        assert pt.strip() and en.strip(), key
    for c in CONTROLS:
        assert c.pt.strip() and c.en.strip() and all(ch.pt and ch.en for ch in c.choices), c.key
        assert (c.hint_pt == "") == (c.hint_en == ""), c.key
    for r in READOUTS:
        assert r.pt.strip() and r.en.strip(), r.key
    assert all(pt and en for pt, en in GROUPS.values())


def test_every_label_the_view_asks_for_exists():
    live = Path(__file__).resolve().parent.parent / "app" / "live"
    src = "\n".join(p.read_text(encoding="utf-8") for p in [live / "view.py", *sorted((live / "panels").glob("*.py"))])
    # L("key"), ctx.L("key"), self._L("key") and t("key", lang): whole keys, not prefixes
    asked = set(re.findall(r"""(?:\b_?L|\bt)\(\s*["']([a-z0-9_]+)["']\s*[,)]""", src))
    assert asked and not (asked - set(_T)), sorted(asked - set(_T))


def test_every_name_a_design_report_gives_is_translated():
    """The Projeto tab names pole sets and figures in the student's language, never by a raw key."""
    from app.live.i18n import name_of
    from app.live.zplane import format_pole as _pole
    from maglev.config import load_config
    from maglev import design_report

    for preset in ("pabst-pid", "pabst-pd", "pabst-inner", "specht-state-feedback", "specht-observer"):
        rep = design_report(load_config(preset))
        for name in list(rep.poles) + [k for k, v in rep.figures.items() if isinstance(v, dict) and ("omega" in v or "overshoot" in v)]:
            assert ("name_" + name) in _T, (preset, name)
    assert _pole({"re": -16.0, "im": -1.339e-4}, "pt") == "-16"  # eigen-solver round-off: a real pole
    assert _pole({"re": -1.25, "im": 3.5}, "pt") == "-1,25+3,5j"
    assert _pole({"re": -1.25, "im": -3.5}, "en") == "-1.25−3.5j"


ENGLISH = re.compile(r"\b(the|of|from|with|is|and|not|gain|pole|printed|ours|right|free|term|coefficient|observer|"
                     r"bandwidth|inner|loop|filter|table|section|figure|theorem|start|rounding|misprint)\b", re.I)


def test_the_paper_check_speaks_portuguese():
    """Every entry of every source's paper check has its quantity, place and note in pt-BR too (the lab's
    Projeto tab and the worksheet pages show them), and the design panel picks the student's language."""
    from app.live.panels.design import paper_check_lines
    from maglev.config import load_config
    from maglev import design_report

    seen = 0
    for preset in ("pabst-pid", "specht-observer", "elias-ts-fuzzy"):
        entries = design_report(load_config(preset)).paper_check
        assert entries, preset
        for e in entries:
            for name in ("quantity", "where", "note"):
                en, pt = e.text(name, "en"), e.text(name, "pt")
                assert bool(en) == bool(pt), (preset, e.quantity, name)
                assert not ENGLISH.search(pt), (preset, e.quantity, name, pt)
            seen += 1
        doc = [dict(vars(e)) for e in entries]
        for lang in ("pt", "en"):
            table = "\n".join(paper_check_lines(doc, lang))
            first = entries[0]
            assert first.text("quantity", lang).replace("|", "\\|") in table
            wrong = [e for e in entries if not e.agrees][:1]
            assert not wrong or wrong[0].text("note", lang)[:40] in table
    assert seen > 60


def test_the_design_panel_explains_the_margins_and_the_z_poles():
    """GM and PM named, with where they are read and what they mean (pabst-pid's outer loop is
    conditionally stable: GM < 0 dB), and the largest |z| of a digital pole set judged."""
    from app.live.panels.context import fmt as _fmt
    from app.live.panels.design import margin_lines
    from app.live.session import design_of_dict
    from app.live.zplane import largest_z as _largest_z
    from maglev.config import load_config

    rep = design_of_dict(load_config("pabst-pid").model_dump(mode="json"))
    bode = rep["figures"]["outer_bode"]
    pm, gm = margin_lines(bode, "pt")

    fc = _fmt(bode["w_gain_crossover"] / (2 * math.pi), 4, lang="pt")
    assert pm.startswith(f"Margem de fase PM = {_fmt(bode['phase_margin_deg'], 3, lang='pt')}° em f_c = {fc} Hz")
    assert bode["gain_margin_db"] < 0  # the outer loop with its double integrator: conditionally stable
    g = _fmt(bode["gain_margin_db"], 3, lang="pt")
    assert f"GM = {g} dB" in gm and f"reduzido em {g.lstrip('-')} dB" in gm and "condicionalmente estável" in gm
    assert _largest_z(rep["poles"]["inner_discrete_z"]) < 1.0
    assert _largest_z([{"re": 0.0, "im": 1.2}, 0.5]) == 1.2


def test_every_table_of_texts_has_one_shape():
    """The tables of texts a student or instructor reads are one kind, key -> (pt-BR, English),
    checked when made (maglev/texts.py), not five tables in four shapes."""
    import importlib

    from maglev.texts import Texts

    tables = [("app.routes.worksheets", "T"), ("app.routes.worksheets", "_MEASURE_T"), ("app.routes.instructor", "GT"),
              ("app.routes.pages", "_TEXT"), ("maglev.labs.core", "_MSG"), ("maglev.labs.controller", "_T"),
              ("app.live.i18n", "_T")]
    for mod, name in tables:
        table = getattr(importlib.import_module(mod), name)
        assert isinstance(table, Texts), (mod, name)
        assert table.of("pt").keys() == table.of("en").keys() == table.keys()
    with pytest.raises(ValueError, match="needs a \\(pt, en\\) pair"):
        Texts({"oops": ("só português",)})
    assert Texts({"x": ("{n} alunos", "{n} students")})("x", "pt", n=3) == "3 alunos"
