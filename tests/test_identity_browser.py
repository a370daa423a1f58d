"""A student's identity through the screen (Debian chromium, headless, pt-BR): the shared lab computer, the personal code on
a second computer, a wrong code, the teacher's class list (upload with ``;`` and BOM, codes to print,
reissue, merge), roster mode, and the idle log-out of a shared computer. Screenshots: artifacts/identity/."""

from __future__ import annotations

import csv
import io
import os
import re

import httpx
import pytest
from playwright.sync_api import expect

from tests.conftest import ARTIFACTS, CHROMIUM, LiveServer, loopback_context
from tests.test_identity_codes import TOKEN, WS, write_labs

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]

OUT = ARTIFACTS / "identity"
COMMENT = "Bom raciocínio, Ana; falta a linearização."


def shot(page, name: str, full: bool = False) -> None:
    page.screenshot(path=str(OUT / f"{name}.png"), full_page=full, timeout=60_000)


def open_sheet(ctx, srv):
    p = ctx.new_page()
    p.goto(f"{srv.base}/worksheet/{WS}?lang=pt")
    p.locator("#student").wait_for()
    return p


def answer(p, q: str, text: str, button: str = "Verificar"):
    f = p.locator(f"form.question[data-step='equilibrio'][data-question='{q}']")
    f.locator("textarea, input[type=text]").first.fill(text)
    f.get_by_role("button", name=button).click()
    f.locator(".feedback.ok, .feedback.no, .feedback.pending, .feedback.invalid").wait_for()
    return f


def test_identity_walk_as_students_and_teacher(browser, tmp_path):
    OUT.mkdir(parents=True, exist_ok=True)
    labs = write_labs(tmp_path / "labs")
    outside: list[str] = []
    srv = LiveServer(max_sessions=6, lab_workers=1, frame_rate=6, plot_rate=3, readout_rate=1, design_process=False,
                     labs=labs, database_url=f"sqlite:///{tmp_path / 'progress.db'}", instructor_token=TOKEN)
    with srv:
        # -- the shared lab computer: Ana gives her name, sees her code, answers, is graded ------------------
        pc = loopback_context(browser, outside, height=950)
        p = open_sheet(pc, srv)
        assert p.get_by_text("Já tenho um código").is_visible()
        shot(p, "01-aberto-aluno-novo")
        p.locator("#student-name").fill("Ana Souza")
        p.get_by_role("button", name="Salvar").click()
        p.locator("#name-value", has_text="Ana Souza").wait_for()
        code = p.locator("#code-value").inner_text().strip()
        assert re.fullmatch(r"\w{4}-\w{4}", code)
        assert p.get_by_text("anote-o para continuar em outro computador").is_visible()
        shot(p, "02-aberto-codigo-pessoal")
        answer(p, "ie", "0,5")
        answer(p, "explique", "Porque a força magnética cresce quando a esfera se aproxima.", "Enviar")
        ana_values = p.locator("#my-values li").first.inner_text()
        auth = {"Authorization": f"Bearer {TOKEN}"}
        progress = httpx.get(f"{srv.base}/api/instructor/progress", headers=auth).json()
        pid = progress["worksheets"][0]["students"][0]["student_id"]
        r = httpx.post(f"{srv.base}/instructor/grade", headers=auth, data={
            "worksheet": WS, "student": pid, "step": "equilibrio", "question": "explique", "points": "2.5",
            "comment": COMMENT})
        assert r.status_code == 303
        p.reload()
        p.locator(".hand-grade", has_text=COMMENT).wait_for()
        assert p.locator("#name-change").is_hidden()  # answers exist: the name is fixed
        p.locator(".hand-grade").scroll_into_view_if_needed()
        shot(p, "03-aberto-respondido-e-corrigido")
        p.locator("#student").scroll_into_view_if_needed()

        # "Sair": the warning names the code; then the next student starts clean
        p.locator("#logout-btn").click()
        dlg = p.locator("#logout-dialog")
        dlg.wait_for()
        assert code in dlg.inner_text() and "código pessoal" in dlg.inner_text()
        shot(p, "04-sair-aviso-do-codigo")
        dlg.get_by_role("button", name="Sair").click()
        p.locator(".left-note", has_text="Você saiu").wait_for()
        p.locator("#student-name").wait_for()
        text = p.locator("body").inner_text()
        for leaked in ("Ana Souza", COMMENT, "2,5 / 3", "força magnética", code, ana_values):
            assert leaked not in text, leaked
        assert p.locator("form.question[data-question='ie'] input[type=text]").input_value() == ""
        assert "saiu=" not in p.url  # the note is on the page, not left in the address for the next reload
        shot(p, "05-depois-de-sair-proximo-aluno")
        p.locator("#student-name").fill("Bia Lima")
        p.get_by_role("button", name="Salvar").click()
        p.locator("#name-value", has_text="Bia Lima").wait_for()
        answer(p, "ie", "0,7")
        names = {st["name"]: st for st in httpx.get(f"{srv.base}/api/instructor/progress", headers=auth)
                 .json()["worksheets"][0]["students"]}
        assert names["Bia Lima"]["answered"] == 1 and names["Ana Souza"]["answered"] == 2  # each their own
        p.goto(f"{srv.base}/?lang=pt")  # the worksheet list: the student's name and "Sair"
        assert p.locator(".student-bar", has_text="Bia Lima").is_visible()
        shot(p, "06-lista-de-roteiros-com-sair")
        pc.close()  # one live lab at a time from here (software rendering: each costs a core)

        # -- a second computer: Ana types her code (a wrong one first) and finds her work --------------------
        home = loopback_context(browser, outside, height=950)
        q = open_sheet(home, srv)
        q.get_by_text("Já tenho um código").click()
        q.locator("#code-input").fill("ZZZZ-ZZZZ")
        q.locator("#code-form").get_by_role("button", name="Entrar").click()
        q.locator("#code-error", has_text="Código não reconhecido").wait_for()
        assert q.locator("#code-input").input_value() == "ZZZZ-ZZZZ"  # what she typed stays
        shot(q, "07-codigo-errado")
        q.locator("#code-input").fill(code.lower())
        q.locator("#code-form").get_by_role("button", name="Entrar").click()
        q.locator("#name-value", has_text="Ana Souza").wait_for()
        q.locator(".hand-grade", has_text=COMMENT).wait_for()
        assert q.locator("#my-values li").first.inner_text() == ana_values  # her own values
        expect(q.locator("form.question[data-question='ie'] input[type=text]")).to_have_value("0,5")
        q.locator("form.question[data-question='ie']").scroll_into_view_if_needed()
        shot(q, "08-outro-computador-com-o-codigo")

        # -- the teacher: the class list (';', BOM), codes to print, a reissue, a merge -------------------------
        t = loopback_context(browser, outside, height=950).new_page()
        t.on("dialog", lambda d: d.accept())  # "novo código" asks first
        t.goto(f"{srv.base}/instructor")
        t.locator("input[name=token]").fill(TOKEN)
        t.get_by_role("button", name="Entrar / Log in").click()
        t.get_by_role("link", name=re.compile("Turma e códigos pessoais")).click()
        listing = ("Nome;Matrícula;E-mail\r\nAna Souza;2024002;ana@escola.br\r\nJoão da Conceição;2024001;"
                   "joao@escola.br\r\nCaio Prado;2024004;caio@escola\r\n")
        t.locator("input[name=arquivo]").set_input_files(files=[{
            "name": "turma.csv", "mimeType": "text/csv", "buffer": b"\xef\xbb\xbf" + listing.encode("utf-8")}])
        t.get_by_role("button", name="Enviar lista / upload").click()
        t.locator(".problems", has_text="e-mail inválido (caio@escola)").wait_for()
        assert "2 aluno(s) novo(s)" in t.locator(".saved").inner_text()
        shot(t, "09-professor-lista-enviada", full=True)
        t.get_by_role("link", name=re.compile("folha para imprimir")).click()
        t.locator(".slip").first.wait_for()
        assert t.locator(".slip").count() == 4  # the list's two, Ana (open) and Bia (open)
        shot(t, "10-professor-codigos-para-imprimir", full=True)
        t.go_back()
        row = t.locator("table.roster tr", has_text="João da Conceição")
        old = row.locator("code.code").inner_text()
        row.get_by_role("button", name="novo código / reissue").click()
        t.locator(".saved", has_text="Novo código de João da Conceição").wait_for()
        new = t.locator("table.roster tr", has_text="João da Conceição").locator("code.code").inner_text()
        assert new != old and new in t.locator(".saved").inner_text()
        t.locator(".suggest", has_text="Ana Souza").get_by_role("link", name=re.compile("preparar a união")).click()
        t.get_by_role("button", name="Unir… / merge…").click()
        t.get_by_role("button", name=re.compile("Confirmar a união")).wait_for()
        shot(t, "11-professor-unir-confirmacao", full=True)
        t.get_by_role("button", name=re.compile("Confirmar a união")).click()
        t.locator(".saved", has_text="2 resposta(s) agora são de Ana Souza").wait_for()
        shot(t, "12-professor-depois-de-unir", full=True)
        r = httpx.get(f"{srv.base}/api/instructor/totals.csv?lang=pt", headers=auth)
        tot = {x["student_name"]: x for x in csv.DictReader(io.StringIO(r.text.lstrip("\ufeff")), delimiter=";")}
        assert tot["Ana Souza"]["matricula"] == "2024002" and tot["Ana Souza"]["email"] == "ana@escola.br"
        codes = {x["nome"]: x["código"] for x in csv.DictReader(io.StringIO(httpx.get(
            f"{srv.base}/instructor/turma/codigos.csv?lang=pt", headers=auth).text.lstrip("\ufeff")), delimiter=";")}
        # Ana's second computer, still holding the merged-away record's id, is moved to the kept one
        q.reload()
        q.locator("#name-value", has_text="Ana Souza").wait_for()
        assert q.locator("#code-value").inner_text() == codes["Ana Souza"]
        assert q.locator(".hand-grade", has_text=COMMENT).count() == 1
        home.close()

        # -- roster mode: a student cannot answer before the code; with it, her name is the list's -----------
        srv.settings.class_mode = "roster"
        r3 = loopback_context(browser, outside, height=950)
        s = open_sheet(r3, srv)
        assert s.locator("#student-name").count() == 0
        f = s.locator("form.question[data-question='ie']")
        f.locator("input[type=text]").fill("0,6")
        f.get_by_role("button", name="Verificar").click()
        f.locator(".feedback.invalid", has_text="Digite o seu código pessoal").wait_for()
        shot(s, "13-lista-codigo-obrigatorio")
        s.locator("#code-input").fill(codes["João da Conceição"])
        s.locator("#code-form").get_by_role("button", name="Entrar").click()
        s.locator("#name-value", has_text="João da Conceição").wait_for()
        expect(s.locator("form.question[data-question='ie'] input[type=text]")).to_have_value("0,6")  # kept
        s.locator("form.question[data-question='ie']").get_by_role("button", name="Verificar").click()
        s.locator("form.question[data-question='ie'] .feedback.no, form.question[data-question='ie'] .feedback.ok").wait_for()
        shot(s, "14-lista-aluno-entrou")

        # -- a shared computer: the page warns, then logs out by itself after the idle time ------------------
        srv.settings.shared_idle_minutes = 0.5  # 30 s (the warning 7.5 s before)
        s.reload()  # a computer just marked shared: an identity with no activity stamp is forgotten
        s.locator(".left-note", has_text="sem atividade (computador compartilhado)").wait_for()
        s.locator("#code-input").fill(codes["João da Conceição"])
        s.locator("#code-form").get_by_role("button", name="Entrar").click()
        s.locator("#name-value", has_text="João da Conceição").wait_for()
        s.locator("#idle-warn").wait_for(state="visible", timeout=40_000)
        assert "você sairá em" in s.locator("#idle-warn").inner_text()
        shot(s, "15-compartilhado-aviso-de-inatividade")
        s.locator(".left-note", has_text="sem atividade (computador compartilhado)").wait_for(timeout=20_000)
        assert "João da Conceição" not in s.locator("body").inner_text()
        shot(s, "16-compartilhado-saiu-sozinho")
        srv.settings.shared_idle_minutes = 0
        srv.settings.class_mode = "open"
    assert outside == []
