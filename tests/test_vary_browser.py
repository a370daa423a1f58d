"""A real browser (Debian chromium, headless, Portuguese) on the shipped per-student worksheet
pabst-2b-sua-esfera: each student reads their own values at the top of the page, computes eq. 60 by hand
from them and is graded right; a classmate typing that answer is graded wrong on their own values; the
step's lab opens with the student's values; the instructor's class grid shows each student's values.
Screenshots: artifacts/vary-student.png, artifacts/vary-instructor.png."""

from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path

import httpx
import pytest

from tests.conftest import ARTIFACTS, CHROMIUM, LiveServer, browser_headers, loopback_context, until

LABS = Path(__file__).resolve().parent.parent / "labs"
WS = "pabst-2b-sua-esfera"
TOKEN = "browser-vary-token"

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


def _ie(mass: float, x_e: float) -> float:
    """Eq. 60 as the student computes it from the prompt's numbers: i_e = x_e sqrt((m g - f_e) / k)."""
    g, k, D, rho = 9.81, 1.5236e-6, 6.34e-3, 1.2928
    return x_e * math.sqrt((mass * g - rho * g * math.pi * D ** 3 / 6) / k)


def _read_values(page) -> tuple[float, float]:
    """(mass [kg], x_e [m]) as the page's "Os seus valores" box writes them (decimal comma)."""
    box = page.locator("#my-values")
    box.wait_for()
    text = box.inner_text()
    assert "Os seus valores" in text and "cada aluno tem os seus" in text
    m = re.search(r"Massa da esfera m: ([\d,]+) g", text)
    x = re.search(r"Ponto de equilíbrio x_e \(o Valor médio da referência\): ([\d,]+) mm", text)
    assert m and x, text
    return float(m.group(1).replace(",", ".")) / 1000, float(x.group(1).replace(",", ".")) / 1000


def _answer(page, q: str, text: str) -> str:
    f = page.locator(f"form.question[data-step='equilibrio'][data-question='{q}']")
    f.scroll_into_view_if_needed()
    f.evaluate("f => { const b = f.querySelector('.feedback'); b.className = 'feedback'; b.textContent = ''; }")
    f.locator("input[type=text]").fill(text)
    f.get_by_role("button", name="Verificar").click()
    box = f.locator(".feedback.ok, .feedback.no, .feedback.invalid")
    box.wait_for()
    return box.get_attribute("class").split()[-1]


def _student(ctx, srv, name: str):
    page = ctx.new_page()
    page.goto(f"{srv.base}/worksheet/{WS}?lang=pt")
    page.locator("#student-name").fill(name)
    page.get_by_role("button", name="Salvar").click()
    page.locator("#name-value", has_text=name).wait_for()
    return page


def test_each_student_their_own_sphere_through_the_screen(browser, tmp_path):
    labs = tmp_path / "labs"
    labs.mkdir()
    shutil.copy(LABS / f"{WS}.md", labs)
    ARTIFACTS.mkdir(exist_ok=True)
    outside: list[str] = []
    srv = LiveServer(max_sessions=4, lab_workers=1, frame_rate=6, plot_rate=3, readout_rate=1, design_process=False,
                     labs=labs, database_url=f"sqlite:///{tmp_path / 'progress.db'}", instructor_token=TOKEN)
    with srv:
        ana_ctx = loopback_context(browser, outside, height=950)
        ana = _student(ana_ctx, srv, "Ana Sorteio")
        m_a, x_a = _read_values(ana)
        assert 0.85 * 1.0448e-3 * 0.999 <= m_a <= 1.15 * 1.0448e-3 * 1.001 and x_a in (0.015, 0.0175, 0.02, 0.0225, 0.025)
        i_a = _ie(m_a, x_a)
        assert _answer(ana, "ie", f"{i_a:.4f}".replace(".", ",")) == "ok"

        # the step's lab runs Ana's sphere: the session's settings, as the lab worker holds them
        ana.locator("section.step[data-step='equilibrio'] button.to-lab").click()

        def sid():
            frame = ana.locator("#lab").element_handle().content_frame()
            s = frame.url.split("?")[0].split("#")[0].rstrip("/").rsplit("/", 1)[-1] if frame else ""
            return s if re.fullmatch(r"[A-Za-z0-9_-]{6,}", s) else None
        session = until(sid, "the lab iframe opens a session", timeout=120)

        def state():
            r = httpx.get(f"{srv.base}/api/sessions/{session}", headers=browser_headers(ana_ctx), timeout=30)
            return r.json() if r.status_code == 200 else None
        st = until(state, "the session answers", timeout=180)
        assert st["overrides"]["plant.mass"] == pytest.approx(m_a) and st["overrides"]["reference.mean"] == pytest.approx(x_a)
        ana.locator("#my-values").scroll_into_view_if_needed()
        ana.screenshot(path=str(ARTIFACTS / "vary-student.png"))

        # classmates: their own values; Ana's answer is not theirs
        other = None
        for n in range(6):  # 5 equilibrium points x a continuum of masses: two students differ almost surely
            ctx = loopback_context(browser, outside)
            page = _student(ctx, srv, f"Colega {n}")
            m_b, x_b = _read_values(page)
            if abs(_ie(m_b, x_b) / i_a - 1) > 0.05:
                other = page
                break
            ctx.close()
        assert other is not None, "six students drew the same answer as Ana"
        assert _answer(other, "ie", f"{i_a:.4f}".replace(".", ",")) == "no"
        assert _answer(other, "ie", f"{_ie(m_b, x_b):.4f}".replace(".", ",")) == "ok"

        # the instructor: each student's values beside the name
        ip = ana_ctx.new_page()
        ip.goto(f"{srv.base}/instructor")
        ip.locator("input[name=token]").fill(TOKEN)
        ip.get_by_role("button", name="Entrar / Log in").click()
        ip.locator("th", has_text="valores do aluno").wait_for()
        row = ip.locator("table.class-grid tr", has_text="Ana Sorteio")
        assert f"Massa da esfera m: {m_a * 1000:.3g}".replace(".", ",") in row.locator("td.values").inner_text()
        assert "Colega" in ip.locator("table.class-grid").inner_text()
        ip.screenshot(path=str(ARTIFACTS / "vary-instructor.png"), full_page=True)

        # the instructor edits the worksheet (a stricter tolerance): the page says which answers came from the
        # older version, and one button checks them again, each on its student's own values
        sheet = labs / f"{WS}.md"
        sheet.write_text(sheet.read_text(encoding="utf-8").replace('unit = "A"\nanswer = { compute = "equilibrium_current"',
                                                                   'unit = "A"\ntolerance = 0.001\nanswer = { compute ='
                                                                   ' "equilibrium_current"', 1), encoding="utf-8")
        ip.reload()
        box = ip.locator(".versions", has_text="mudou desde algumas respostas")
        box.wait_for()
        ip.screenshot(path=str(ARTIFACTS / "vary-instructor-versions.png"), full_page=True)
        box.get_by_role("button", name="Corrigir de novo com a versão atual / regrade against the current version").click()
        done = ip.get_by_text("corrigida(s) de novo com a versão atual")  # the regrade's result page
        done.wait_for()
        assert done.inner_text().startswith("3 resposta(s)"), done.inner_text()
        ip.get_by_role("link", name="voltar ao progresso da turma").click()
        ip.locator("table.class-grid").first.wait_for()
        assert ip.locator(".versions").count() == 0
        row = ip.locator("table.class-grid tr", has_text="Ana Sorteio")
        from maglev.labs import load_worksheet

        total = sum(q.points for st in load_worksheet(sheet).header.steps for q in st.questions)
        assert "✔" in row.inner_text() and f"1 / {total:g}" in row.locator("td.score").inner_text()  # still right
    assert outside == [], f"requests left the machine: {outside}"
