"""Start-up transients are not read as behaviour.

Every simulated answer of the shipped worksheets is computed again with the first 50 ms dropped (a window
that starts before 50 ms starts at 50 ms; a run metric averaged from t = 0 is averaged from
``metrics.t_start`` = 50 ms). An answer that moves by more than its tolerance is listed; each listed one
must say in its worksheet why the start is what it measures (the phrase of :data:`JUSTIFIED`), else the
worksheet must start at the reference (``initial.x = "reference"``) or average after the start.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import maglev
from maglev.config import with_overrides
from maglev.labs.compute import answers as A
from maglev.labs.core import load_worksheet
from maglev.measurements import measure

LABS = Path(__file__).resolve().parent.parent / "labs"
DROP = 0.05  #: [s]

#: (worksheet, step, question) -> the words of the worksheet that say the start is the point
JUSTIFIED = {
    ("pabst-4a-amostragem-plano-z", "shannon", "espectro"): "o par de polos oscila excitado pela partida e depois se apaga",
    ("pabst-4a-amostragem-plano-z", "shannon", "espectro-previsto"): "logo depois da partida?",
    ("pabst-5-malha-interna", "discretizacoes", "pei"): "inclui a partida com os filtros em zero, que domina o número",
    # D1 against D2: the start is the point (after it the two forms are one algorithm)
    ("pabst-5-malha-interna", "discretizacoes", "prever-pei-d1"): "o degrau de 1 A satura $v$ na partida",
    ("pabst-5-malha-interna", "discretizacoes", "pei-d1"): "inclui a partida com os filtros em zero, que domina o número",
    # Table 3 is averaged from t = 0 under the thesis's start; the explanation gives the numbers from 0,25 s on
    ("pabst-6-malha-externa", "amostragem", "pex-1k"): "E a partida da tese domina esses números",
    ("pabst-6-malha-externa", "amostragem", "pex-4k"): "E a partida da tese domina esses números",
}


def _later(spec, cfg):
    if spec.window:
        if spec.window[0] >= DROP:
            return None, cfg
        s = spec.model_copy(deep=True)
        s.window = [DROP, *spec.window[1:]]
        return s, cfg
    return spec, with_overrides(cfg, {"metrics.t_start": max(cfg.metrics.t_start, DROP)})


def _moved() -> list[tuple[str, str, str, object, object]]:
    out = []
    for f in sorted(LABS.glob("*.md")):
        ws = load_worksheet(f)
        for st in ws.header.steps:
            for q in st.questions:
                picked = q.kind == "choice" and q.pick
                specs = [(c.id, c.value) for c in q.choices if c.value is not None] if picked else [(None, q.answer)]
                now, later = {}, {}
                for cid, spec in specs:
                    if spec is None or isinstance(spec, str) or spec.simulate is None:  # a fixed choice (answer = "id"): no run
                        continue
                    cfg = ws.config(st.id, dict(spec.set), {})
                    s1, cfg1 = _later(spec, cfg)
                    if s1 is None:
                        continue
                    now[cid] = A.evaluate(spec, cfg, ws.header.duration)
                    later[cid] = A.evaluate(s1, cfg1, ws.header.duration)
                if not now:
                    continue
                if picked:
                    pick = min if q.pick == "min" else max
                    a, b = pick(now, key=now.get), pick(later, key=later.get)
                    if a != b:
                        out.append((ws.id, st.id, q.id, a, b))
                    continue
                v0, v1 = now[None], later[None]
                if isinstance(v0, bool) or isinstance(v1, bool):
                    if v0 != v1:
                        out.append((ws.id, st.id, q.id, v0, v1))
                    continue
                tol = q.tolerance if q.tolerance is not None else (0.10 if q.kind == "measure" else 0.02)
                if abs(v1 - v0) > tol * abs(v0) + (q.abs_tolerance or 0.0):
                    out.append((ws.id, st.id, q.id, v0, v1))
    return out


def test_no_answer_reads_the_start_unless_its_worksheet_says_the_start_is_the_point():
    moved = _moved()
    unexplained = []
    for ws_id, step, qid, v0, v1 in moved:
        why = JUSTIFIED.get((ws_id, step, qid))
        text = (LABS / f"{ws_id}.md").read_text(encoding="utf-8")
        if why is None or why not in text:
            unexplained.append((ws_id, step, qid, v0, v1))
    assert not unexplained, unexplained
    assert {(w, s, q) for w, s, q, *_ in moved} == set(JUSTIFIED), moved  # a justification no longer needed goes


def test_pabst7_starting_at_the_reference_hz_leaves_no_contact():
    """The "one contact left" with H_z was the start at 17,6 ms (the square starts at 25 mm, the sphere sat at
    20 mm); started at the reference, H_z leaves none, the first-order filter one, no filter three."""
    text = (LABS / "pabst-7-conclusoes.md").read_text(encoding="utf-8")
    assert "o $H_z$ não deixa nenhum contato, o de primeira ordem deixa um e sem filtro são três" in text
    ws = load_worksheet(LABS / "pabst-7-conclusoes.md")
    got = {}
    for pf in ("none", "first_order", "hz"):
        cfg = ws.config("desafio", {"reference.prefilter": pf}, {})
        assert cfg.initial.x == pytest.approx(0.025) and cfg.initial.at_reference
        got[pf] = measure(maglev.simulate(cfg).signals, "contacts", (0.0, cfg.duration))
    assert got == {"none": 3.0, "first_order": 1.0, "hz": 0.0}, got
