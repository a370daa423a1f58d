"""The worksheets' texts in pt-BR and English (the page, the visibility window, the measured answers' feedback) and
how a worksheet's page writes a date, a number and a unit (app/routes/worksheet_page.py, app/routes/worksheets.py)."""

from __future__ import annotations

from maglev.texts import Texts

T = Texts({
    "other": ("English",
              "Português"),
    "home": ("Maglev Lab",
             "Maglev Lab"),
    "name_q": ("Seu nome (como o professor verá):",
               "Your name (as the instructor will see it):"),
    "name_save": ("Salvar",
                  "Save"),
    "hello": ("Aluno(a):",
              "Student:"),
    "change": ("trocar",
               "change"),
    "do": ("No laboratório",
           "In the lab"),
    "to_lab": ("Abrir esta etapa no laboratório",
               "Open this step in the lab"),
    "check": ("Verificar",
              "Check"),
    "hint": ("Dica",
             "Hint"),
    "answer": ("Sua resposta",
               "Your answer"),
    "settings": ("Ajustes desta etapa",
                 "Settings of this step"),
    "criteria": ("A sua lei roda no cenário desta etapa e deve passar em:",
                 "Your law runs in this step's scenario and must pass:"),
    "law": ("Sua lei de controle",
            "Your control law"),
    "lab": ("Laboratório ao vivo",
            "Live lab"),
    "lab_of": ("etapa",
               "step"),
    "attempts": ("{n}ª tentativa",
                 "attempt {n}"),
    "attempt1": ("1ª tentativa",
                 "first attempt"),
    "reproduce": ("Da fonte, calculado pelo simulador",
                  "From the source, computed by the simulator"),
    "readout": ("leia no laboratório, na aba Medições:",
                "read in the lab, Measurements tab:"),
    "window": ("(janela de medição: de t = {t0} s a t = {t1} s)",
               "(measurement window: from t = {t0} s to t = {t1} s)"),
    "no_hint": ("Não há mais dicas.",
                "No more hints."),
    "need_name": ("Informe seu nome acima antes de responder.",
                  "Give your name above before answering."),
    "intro": ("Introdução",
              "Introduction"),
    "step": ("Etapa",
             "Step"),
    "correct": ("Correto",
                "Correct"),
    "wrong": ("Ainda não",
              "Not yet"),
    "repro_later": ("A tabela da fonte aparece aqui quando você acertar as perguntas desta etapa.",
                    "The source's table appears here once you have answered this step's questions right."),
    "wide": ("⇔ ampliar o laboratório",
             "⇔ widen the lab"),
    "sent": ("enviando…",
             "sending…"),
    "none": ("nenhum",
             "none"),
    "queued": ("Resposta guardada; chegará ao professor em instantes (o banco de dados está indisponível "
               "agora).",
               "Answer saved; it will reach the instructor shortly (the database is unavailable right now)."),
    "due": ("Prazo de entrega:",
            "Due:"),
    "late": ("entregue com atraso",
             "handed in late"),
    "pending": ("aguardando correção do professor",
                "awaiting the instructor's grading"),
    "grade": ("Nota do professor:",
              "Instructor's grade:"),
    "comment": ("Comentário:",
                "Comment:"),
    "send": ("Enviar",
             "Submit"),
    "chars": ("até {n} caracteres",
              "up to {n} characters"),
    "no_more": ("Você já usou as {n} tentativas permitidas nesta questão; não é possível enviar outra resposta.",
                "You have used the {n} tries allowed on this question; no further answer can be sent."),
    "no_more_1": ("Você já usou a única tentativa permitida nesta questão; não é possível enviar outra resposta.",
                  "You have used the one try allowed on this question; no further answer can be sent."),
    "tries_1": ("1 tentativa",
                "1 try"),
    "tries_n": ("{n} tentativas",
                "{n} tries"),
    "tries_left_1": ("resta 1 de {n}",
                     "1 of {n} left"),
    "tries_left": ("restam {left} de {n}",
                   "{left} of {n} left"),
    "tries_none": ("nenhuma tentativa restante",
                   "no tries left"),
    "worth": ("vale {p} pt nesta tentativa",
              "worth {p} pt at this try"),
    "points_got": ("{p} de {of} pt.",
                   "{p} of {of} pt."),
    "values_h": ("Os seus valores",
                 "Your values"),
    "values_p": ("Sorteados para você neste roteiro (cada aluno tem os seus): o seu laboratório roda com eles "
                 "e as suas respostas são conferidas com eles.",
                 "Drawn for you in this worksheet (each student has their own): your lab runs with them and "
                 "your answers are checked against them."),
    "own": ("Escolha no laboratório: {items}. A resposta é conferida com o ajuste do seu laboratório no "
            "momento em que você responder.",
            "Choose in the lab: {items}. The answer is checked against your lab's setting when you answer."),
    "own_item": ("{label} entre {lo} e {hi}",
                 "{label} between {lo} and {hi}"),
})


WINDOW_T = Texts({
    "draft": ("Este roteiro ainda não foi publicado pelo professor.",
              "This worksheet has not been published by the instructor yet."),
    "opens": ("Este roteiro abre em {when}.",
              "This worksheet opens on {when}."),
    "back": ("Voltar à lista de roteiros",
             "Back to the list of worksheets"),
    "closes": ("Encerramento:",
               "Closes:"),
    "closes_note": ("depois disso, nenhuma resposta é aceita",
                    "no answer is accepted after that"),
    "closes_late": ("depois do prazo e até o encerramento, as respostas são aceitas e marcadas como atrasadas",
                    "after the deadline and until then, answers are accepted and marked late"),
    "closed": ("Roteiro encerrado em {when}: você pode rever as perguntas e as suas respostas, mas não enviar novas.",
               "Worksheet closed on {when}: you can review the questions and your answers, but not send new ones."),
    "teacher_draft": ("Rascunho: só o professor vê este roteiro; os alunos não o veem na lista nem conseguem abri-lo"
                      " (para publicar, tire draft = true do cabeçalho).",
                      "Draft: only the instructor sees this worksheet; students do not see it listed and cannot open"
                      " it (to publish it, remove draft = true from its header)."),
    "teacher_opens": ("Os alunos veem este roteiro a partir de {when}; até lá, só o professor o vê.",
                      "Students see this worksheet from {when}; until then, only the instructor does."),
    "no_draft": ("Este roteiro ainda não foi publicado: ainda não aceita respostas.",
                 "This worksheet is not published yet: it does not accept answers yet."),
    "no_opens": ("Este roteiro abre em {when}: ainda não aceita respostas.",
                 "This worksheet opens on {when}: it does not accept answers yet."),
    "no_closed": ("Este roteiro foi encerrado em {when}: não aceita mais respostas.",
                  "This worksheet closed on {when}: it no longer accepts answers."),
})

MEASURE_T = Texts({
    "changed": ("A janela desta pergunta (de {t0} s a {t1} s) rodou, ao menos em parte, antes da sua última mudança de"
                " ajuste (em t = {t} s): com outros ajustes. Aperte Reiniciar no laboratório e responda quando a"
                " simulação passar de {t1} s. Esta resposta não contou como tentativa.",
                "This question's window ({t0} s to {t1} s) ran, at least in part, before your last change of settings"
                " (at t = {t} s): with other settings. Press Reset in the lab and answer once the simulation is past"
                " {t1} s. This answer did not count as a try."),
    "differs": ("{label} está em {cur}; esta etapa pede {want}.",
                "{label} is at {cur}; this step asks for {want}."),
    "gone": ("A janela desta pergunta (de {t0} s a {t1} s) já saiu do registro da sua sessão: aperte "
             "Reiniciar no laboratório e meça de novo.",
             "This question's window ({t0} s to {t1} s) has left your session's record: press Reset in the "
             "lab and measure again."),
    "not_yet": ("Sua simulação ainda não chegou a t = {t1} s: deixe rodar e leia de novo.",
                "Your simulation has not reached t = {t1} s yet: let it run and read again."),
    "no_session": ("Sua sessão do laboratório terminou: abra a etapa no laboratório de novo e meça.",
                   "Your lab session has ended: open the step in the lab again and measure."),
    "other": ("Não foi possível medir na sua sessão: {e}",
              "Could not measure in your session: {e}"),
    "own_lab": ("Esta resposta depende do ajuste que você escolher: abra esta etapa no laboratório, escolha e "
                "responda.",
                "This answer depends on the setting you choose: open this step in the lab, choose, then answer."),
    "own_range": ("Escolha {label} entre {lo} e {hi} no laboratório (agora: {cur}).",
                  "Choose {label} between {lo} and {hi} in the lab (now: {cur})."),
})


_SUPERSCRIPT = {"^2": "²", "^3": "³", "^-1": "⁻¹", "^-2": "⁻²", "^(1/2)": "^½"}


def unit_text(u: str) -> str:
    """A unit as the page shows it: ``m/s^2`` as ``m/s²``."""
    for a, b in _SUPERSCRIPT.items():
        u = u.replace(a, b)
    return u


def due_text(due, lang: str) -> str:
    """A deadline in its own time zone, as pt-BR (``20/12/2026 às 23:59 (UTC−03:00)``) or English writes it."""
    off = due.utcoffset()
    mins = int(off.total_seconds() // 60) if off is not None else 0
    zone = "UTC" if mins == 0 else f"UTC{'+' if mins > 0 else '−'}{abs(mins) // 60:02d}:{abs(mins) % 60:02d}"
    if lang == "pt":
        return f"{due:%d/%m/%Y} às {due:%H:%M} ({zone})"
    return f"{due:%Y-%m-%d} at {due:%H:%M} ({zone})"


def num(v: float, lang: str) -> str:
    """A number as the page writes it: ``%g``, a decimal comma in pt."""
    return f"{v:g}".replace(".", ",") if lang == "pt" else f"{v:g}"

