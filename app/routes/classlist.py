"""The instructor's class list: upload, personal codes, reissue, merge, and the totals' CSV.

* ``GET /instructor/turma``: every student record (the class list's first), its code, its answers; the
  upload form, the merge form and the records that look like one person twice;
* ``POST /instructor/turma/lista``: a class list (CSV or pasted from a spreadsheet: app/identity.py reads
  ``;``, ``,`` or tabs, UTF-8 with or without BOM, UTF-16, Windows-1252/Latin-1);
* ``GET /instructor/turma/codigos.csv`` and ``/instructor/turma/codigos`` (slips to print and cut);
* ``POST /instructor/turma/reemitir``: a new code for one student (the old one stops working);
* ``POST /instructor/turma/unir``: merge two records of one person (a confirmation page first);
* ``GET /api/instructor/totals.csv``: one row per student (matrícula, e-mail, each worksheet's points, total),
  the shape a gradebook import (Moodle's "importar notas" by e-mail or ID number) takes.

All of it behind the instructor's login (app/routes/instructor.py); the forms check the browser's
``Origin`` as the hand-grading form does. Records are named by their public id, never the identity.
"""

from __future__ import annotations

import csv
import html
import io
import time
from urllib.parse import parse_qs, urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from app.dependencies import get_progress
from app.identity import class_mode, multipart_fields, parse_class_list
from app.names import name_key
from app.progress import UNAVAILABLE_RESPONSE, StoreUnavailable, _csv_safe
from app.routes.instructor import _instructor_or_login, _n, _page, require_instructor
from app.security import origin_allowed, public_id
from maglev.texts import Texts

router = APIRouter(tags=["instructor"])

ERR = "<p class='error' role='alert'>{}</p>"


def _err_page(msg: str, status: int) -> HTMLResponse:
    return _page(f"<h1>Turma · Class list</h1><p><a href='/instructor/turma'>← turma / class list</a></p>"
                 + ERR.format(html.escape(msg)), status)


def worksheet_points(settings, ws_id: str) -> float | None:
    """A worksheet's points (every question's), or None when it is no longer in the labs folder."""
    from app.labs import get_worksheet

    ws = get_worksheet(settings, ws_id)
    if ws is None:
        return None
    return float(sum(q.points for st in ws.header.steps for q in st.questions))


def _who(r: dict) -> str:
    mat = f" <small class='mat'>mat. {html.escape(r['matricula'])}</small>" if r.get("matricula") else ""
    return (f"<bdi>{html.escape(r['name'] or '—')}</bdi>{mat} <small class='sid'>#{html.escape(public_id(r['student_id'])[:6])}"
            "</small>")


def _label(r: dict) -> str:
    mat = f" (mat. {r['matricula']})" if r.get("matricula") else ""
    return f"{r['name'] or '—'}{mat} #{public_id(r['student_id'])[:6]} — {r['answers']} resposta(s)"


def _suggestions(records: list[dict]) -> list[tuple[dict, dict]]:
    """Records that look like one person twice (one name, as /instructor's "nome repetido" reads it): (the one
    to merge away, the one to keep): keep the class list's row, else the one with more answers."""
    groups: dict[str, list[dict]] = {}
    for r in records:
        if r["name"]:
            groups.setdefault(name_key(r["name"]), []).append(r)
    out = []
    for rs in groups.values():
        if len(rs) < 2:
            continue
        rs = sorted(rs, key=lambda r: (not r["listed"], -r["answers"]))
        keep = rs[0]
        for gone in rs[1:]:
            if gone["listed"] and keep["listed"] and gone.get("matricula") and keep.get("matricula"):
                continue  # two students of the list with one name and their own matrículas: two people
            out.append((gone, keep))
    return out


def _class_page(request: Request, progress, msg: str = "", problems: list[str] | None = None, pasted: str = "",
                status: int = 200) -> HTMLResponse:
    try:
        records = progress.class_records()
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    mode = class_mode(request.app.state.settings)
    listed = [r for r in records if r["listed"]]
    mode_text = ("<strong>lista (roster)</strong>: só os alunos da lista respondem, cada um depois de digitar o seu"
                 " código pessoal / only the students on the list answer, each after typing their code"
                 if mode == "roster" else
                 "<strong>aberto (open)</strong>: qualquer pessoa responde com um nome que digita, e recebe um código"
                 " pessoal para voltar em outro computador; os alunos da lista também entram com o código / anyone"
                 " answers under a name they type and gets a personal code; listed students enter with theirs")
    parts = ["<h1>Turma e códigos pessoais · Class list and personal codes</h1>",
             "<p><a href='/instructor'>← progresso da turma / class progress</a></p>",
             f"<p class='mode'>Modo da turma / class mode (<code>MAGLEV_CLASS_MODE</code>): {mode_text}.</p>"]
    if msg:
        parts.append(f"<p class='saved' role='status'>{html.escape(msg)}</p>")
    if problems:
        items = "".join(f"<li>{html.escape(p)}</li>" for p in problems)
        parts.append(f"<div class='problems' role='alert'><p>{len(problems)} linha(s) não importada(s); corrija e"
                     f" envie de novo (os alunos já importados não se repetem) / line(s) not imported; fix them and"
                     f" upload again:</p><ul>{items}</ul></div>")
    parts.append(f"""<section class='upload'><h2>Enviar a lista da turma · Upload the class list</h2>
<p>Um arquivo CSV com as colunas <b>nome</b>, <b>matrícula</b> e <b>e-mail</b> (nesta ordem, ou com um cabeçalho que
as nomeie, como a exportação de participantes do Moodle: Nome, Sobrenome, Número de identificação, Endereço de email),
separadas por <code>;</code> (planilha em português) ou <code>,</code>; UTF-8 (com ou sem BOM) ou Latin-1. Ou cole
as colunas copiadas da planilha. Enviar de novo atualiza a lista: o aluno com a mesma matrícula (ou e-mail, ou
nome) continua o mesmo, com o mesmo código; quem não está no arquivo novo fica. / A CSV with the columns name,
matrícula, e-mail (<code>;</code> or <code>,</code>; UTF-8 or Latin-1), or paste them from the spreadsheet. Uploading
again updates the list; each student keeps their code.</p>
<form method='post' action='/instructor/turma/lista' enctype='multipart/form-data' class='roster-upload'>
<p><label>Arquivo / file <input type='file' name='arquivo' accept='.csv,.txt,text/csv,text/plain'></label></p>
<details{' open' if pasted else ''}><summary>ou cole a lista aqui / or paste the list here</summary>
<textarea name='texto' rows='8' cols='70' placeholder='Ana Souza;2024001;ana@escola.br'>{html.escape(pasted)}</textarea>
</details><p><button type='submit'>Enviar lista / upload</button></p></form></section>""")
    rows = []
    for i, r in enumerate(records, 1):
        code = (f"<code class='code'>{html.escape(r['code'])}</code>" if r["code"] else
                "<span class='none'>— (não pode ser mostrado: reemita / cannot be shown: reissue)</span>")
        origin = "lista / list" if r["listed"] else "aberto / open"
        pid = html.escape(public_id(r["student_id"]))
        reissue = (f"<form method='post' action='/instructor/turma/reemitir' class='inline' data-confirm='O código"
                   f" atual de {html.escape(r['name'])} deixa de valer. Emitir um novo? / The current code stops"
                   f" working. Issue a new one?'><input type='hidden' name='student' value='{pid}'><button"
                   f" type='submit' class='link'>novo código / reissue</button></form>")
        manage = f" <a class='manage' href='/instructor/aluno?student={pid}'>prazo, tentativas, excluir</a>"
        rows.append(f"<tr data-student='{pid}'><td>{i}</td><td class='who'>{_who(r)}{manage}</td><td>{html.escape(r['email'] or '')}"
                    f"</td><td>{code}</td><td>{r['answers']}</td><td>{origin}</td><td>{reissue}</td></tr>")
    table = (f"<section class='records'><h2>Alunos · Students ({len(records)}; {len(listed)} na lista / on the list)</h2>"
             "<p><a href='/instructor/turma/codigos.csv?lang=pt' download>Baixar os códigos em CSV (planilha em"
             " português)</a> · <a href='/instructor/turma/codigos.csv?lang=en' download>codes as CSV (English)</a>"
             " · <a href='/instructor/turma/codigos'>folha para imprimir e recortar / slips to print</a> · <a"
             " href='/api/instructor/totals.csv?lang=pt' download>notas por aluno (total) em CSV / totals per"
             " student</a></p>"
             + ("<div class='table-wrap'><table class='roster'><thead><tr><th>#</th><th>aluno/student</th>"
                "<th>e-mail</th><th>código pessoal/personal code</th><th>respostas/answers</th><th>origem/origin</th>"
                f"<th></th></tr></thead><tbody>{''.join(rows)}</tbody></table></div>" if rows else
                "<p>Nenhum aluno ainda / no students yet.</p>") + "</section>")
    parts.append(table)
    if len(records) >= 2:
        suggested = _suggestions(records)
        # the form starts on the link's pair, else the first pair that looks like one person, else on nobody
        first = (public_id(suggested[0][0]["student_id"]), public_id(suggested[0][1]["student_id"])) if suggested \
            else ("", "")
        pre_gone = request.query_params.get("gone") or first[0]
        pre_keep = request.query_params.get("keep") or first[1]

        def options(pre: str) -> str:
            return "<option value=''>— escolha / choose —</option>" + "".join(
                f"<option value='{html.escape(public_id(r['student_id']))}'"
                f"{' selected' if public_id(r['student_id']) == pre else ''}>{html.escape(_label(r))}</option>"
                for r in records)
        sug = []
        for gone, keep in suggested:
            link = "/instructor/turma?" + urlencode({"gone": public_id(gone["student_id"]),
                                                      "keep": public_id(keep["student_id"])}) + "#unir"
            sug.append(f"<li>{_who(gone)} ({gone['answers']} resposta(s)) → {_who(keep)} ({keep['answers']} resposta(s))"
                       f" <a href='{html.escape(link)}'>preparar a união / prepare the merge</a></li>")
        sug_html = (f"<div class='suggest'><p>Parecem a mesma pessoa (mesmo nome) / look like one person:</p>"
                    f"<ul>{''.join(sug)}</ul></div>") if sug else ""
        parts.append(f"""<section class='merge' id='unir'><h2>Unir dois registros da mesma pessoa · Merge two records of one
person</h2><p>Quando um aluno começou de novo (outro computador, sem o código) ou está duas vezes na lista: as
respostas do primeiro passam para o segundo, e conta a melhor tentativa de cada questão, como o roteiro diz. O
registro que fica mantém o nome, os valores sorteados (<code>vary</code>) e o código pessoal; o código do outro deixa
de valer. / The first record's answers move to the second; the better attempt of each question counts; the kept
record keeps its name, values and code.</p>{sug_html}
<form method='post' action='/instructor/turma/unir' class='merge-form'>
<p><label>Registro que deixa de existir / record to merge away<br><select name='gone'>{options(pre_gone)}</select></label></p>
<p><label>Registro que fica / record to keep<br><select name='keep'>{options(pre_keep)}</select></label></p>
<p><button type='submit'>Unir… / merge…</button></p></form></section>""")
    parts.append("<section class='shared'><h2>Computadores compartilhados · Shared computers</h2><p>Cada página de"
                 " aluno tem «Sair»: o próximo aluno do computador começa do zero. Com"
                 " <code>MAGLEV_SHARED_IDLE_MINUTES</code> (e <code>MAGLEV_SHARED_ADDRESSES</code> para os"
                 " computadores do laboratório) a página sai sozinha depois desse tempo sem atividade. / Every"
                 " student page has «Sair» (log out); shared computers also log out after the idle time.</p>"
                 "</section>")
    return _page("<div class='no-refresh class-list'>" + "".join(parts) + "</div>", status)


@router.get("/instructor/turma", response_class=HTMLResponse, summary="The class list: students, codes, upload, merge")
def class_page(request: Request, progress=Depends(get_progress)):
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    # what the last form did, from counts and public ids in the address (never a code or a free text: the
    # address reaches logs, and a link must not put words on this page)
    msg = ""
    q = request.query_params
    try:
        if q.get("deleted") is not None and q["deleted"].isdigit():
            msg = (f"Aluno excluído: {int(q['deleted'])} resposta(s) apagada(s). / Student deleted:"
                   f" {int(q['deleted'])} answer(s) removed.")
        elif q.get("imported"):
            n = dict(zip(("new", "updated", "unchanged", "absent"), (int(x) for x in q["imported"].split(".")[:4])))
            msg = _import_message(n) if len(n) == 4 else ""
        elif q.get("reissued") or q.get("merged"):
            sid = progress.student_of_public(str(q.get("reissued") or q.get("merged"))[:64])
            name = (progress.student_name(sid) or "") if sid else ""
            if sid and q.get("reissued"):
                msg = (f"Novo código de {name}: {progress.personal_code(sid, create=False) or '—'}. O anterior"
                       f" deixou de valer. / New code for {name}; the old one no longer works.")
            elif sid:
                moved = int(q.get("n", "0") or 0)
                msg = (f"Registros unidos: {moved} resposta(s) agora são de {name}. / Records merged: {moved}"
                       f" answer(s) moved to {name}.")
    except (ValueError, StoreUnavailable):
        msg = ""
    return _class_page(request, progress, msg)


def _import_message(n: dict) -> str:
    return (f"Lista importada: {n['new']} aluno(s) novo(s), {n['updated']} atualizado(s), {n['unchanged']} sem mudança"
            + (f"; {n['absent']} da lista anterior não estão neste arquivo (mantidos)" if n["absent"] else "")
            + f". Baixe os códigos para entregar. / Class list imported: {n['new']} new, {n['updated']} updated,"
            f" {n['unchanged']} unchanged.")


@router.post("/instructor/turma/lista", response_class=HTMLResponse, summary="Upload the class list (CSV)",
             responses=UNAVAILABLE_RESPONSE)
async def class_upload(request: Request, progress=Depends(get_progress)):
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    if not origin_allowed(request.headers):
        return _err_page("pedido de outro site recusado / a request from another site was refused", 403)
    ctype = request.headers.get("content-type", "")
    body = await request.body()
    if ctype.startswith("multipart/form-data"):
        fields = multipart_fields(ctype, body)
        data = fields.get("arquivo") or b""
        pasted = (fields.get("texto") or b"").decode("utf-8", "replace")
    else:
        form = {k: v[0] for k, v in parse_qs(body.decode("utf-8", "replace"), keep_blank_values=True).items()}
        data, pasted = b"", form.get("texto", "")
    if not data.strip() and not pasted.strip():
        return _class_page(request, progress, problems=["escolha um arquivo ou cole a lista / choose a file or paste"
                                                        " the list"], status=422)
    rows, problems = parse_class_list(data if data.strip() else pasted)
    if not rows:
        return _class_page(request, progress, problems=problems, pasted=pasted, status=422)
    try:
        n = progress.import_roster(rows)
    except StoreUnavailable as exc:
        return _class_page(request, progress, problems=[str(exc)], pasted=pasted, status=503)
    if problems:  # the good rows are in; the page lists the others, and the pasted text stays to be fixed
        return _class_page(request, progress, _import_message(n), problems, pasted)
    counts = ".".join(str(int(n[k])) for k in ("new", "updated", "unchanged", "absent"))
    return RedirectResponse("/instructor/turma?" + urlencode({"imported": counts}), status_code=303)


def _codes(request: Request, progress) -> list[dict]:
    return [r for r in progress.class_records() if r["listed"] or r["code"]]


@router.get("/instructor/turma/codigos.csv", summary="The personal codes as CSV (to print or mail)",
            dependencies=[Depends(require_instructor)], response_class=Response, responses=UNAVAILABLE_RESPONSE)
def codes_csv(request: Request, lang: str = Query("pt", pattern="^(pt|en)$"), progress=Depends(get_progress)):
    pt = lang == "pt"
    base = str(request.base_url).rstrip("/")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n", delimiter=";" if pt else ",")
    w.writerow(["nome", "matrícula", "e-mail", "código", "link", "aluno_id"] if pt else
               ["name", "matricula", "email", "code", "link", "student_id"])
    for r in _codes(request, progress):
        code = r["code"] or ""
        # the code in the link's fragment: the page fills it in; no server or proxy log sees a fragment
        w.writerow([_csv_safe(r["name"]), _csv_safe(r["matricula"] or ""), _csv_safe(r["email"] or ""), code,
                    f"{base}/entrar#{code}" if code else "", public_id(r["student_id"])])
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return Response("\ufeff" + buf.getvalue(), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="maglev-codigos-{stamp}.csv"',
                             "Cache-Control": "no-store"})


@router.get("/instructor/turma/codigos", response_class=HTMLResponse, summary="The personal codes as slips to print")
def codes_print(request: Request, progress=Depends(get_progress)):
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    try:
        recs = _codes(request, progress)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    base = html.escape(str(request.base_url).rstrip("/"))
    slips = "".join(
        f"<div class='slip'><p class='slip-name'><strong>{html.escape(r['name'])}</strong>"
        f"{' · mat. ' + html.escape(r['matricula']) if r.get('matricula') else ''}</p>"
        f"<p>Seu código pessoal no Maglev Lab:</p><p class='slip-code'>{html.escape(r['code'] or '—')}</p>"
        f"<p class='slip-how'>Abra o roteiro e clique em «Já tenho um código» (ou vá a {base}/entrar). O código traz"
        " de volta as suas respostas e os seus valores em qualquer computador. Guarde-o; não o empreste.</p></div>"
        for r in recs)
    return _page("<div class='no-refresh codes-print'><h1 class='noprint'>Códigos pessoais para recortar · Personal"
                 " codes to cut out</h1><p class='noprint'><a href='/instructor/turma'>← turma / class list</a> · "
                 "<button type='button' onclick='window.print()'>Imprimir / print</button></p>"
                 f"<div class='slips'>{slips or '<p>Nenhum aluno ainda / no students yet.</p>'}</div></div>")


async def _form(request: Request) -> dict[str, str]:
    raw = (await request.body())[:8192].decode("utf-8", "replace")
    return {k: v[0] for k, v in parse_qs(raw, keep_blank_values=True).items()}


@router.post("/instructor/turma/reemitir", response_class=HTMLResponse, summary="Reissue a student's personal code",
             responses=UNAVAILABLE_RESPONSE)
async def reissue(request: Request, progress=Depends(get_progress)):
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    if not origin_allowed(request.headers):
        return _err_page("pedido de outro site recusado / a request from another site was refused", 403)
    form = await _form(request)
    try:
        sid = progress.student_of_public(form.get("student", "")[:64])
        if sid is None:
            return _err_page("aluno não encontrado / no such student", 404)
        progress.reissue_code(sid)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    return RedirectResponse("/instructor/turma?" + urlencode({"reissued": public_id(sid)}), status_code=303)


@router.post("/instructor/turma/unir", response_class=HTMLResponse, summary="Merge two records of one student",
             responses=UNAVAILABLE_RESPONSE)
async def merge(request: Request, progress=Depends(get_progress)):
    """Fields ``gone`` and ``keep`` (public ids); without ``confirm=1`` a page says what will happen and asks."""
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    if not origin_allowed(request.headers):
        return _err_page("pedido de outro site recusado / a request from another site was refused", 403)
    form = await _form(request)
    try:
        recs = {public_id(r["student_id"]): r for r in progress.class_records()}
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    if not form.get("gone") or not form.get("keep"):
        return _err_page("escolha os dois registros / choose both records", 422)
    gone, keep = recs.get(form.get("gone", "")[:64]), recs.get(form.get("keep", "")[:64])
    if gone is None or keep is None:
        return _err_page("aluno não encontrado / no such student", 404)
    if gone["student_id"] == keep["student_id"]:
        return _err_page("escolha dois registros diferentes / choose two different records", 422)
    if form.get("confirm") != "1":
        g, k = public_id(gone["student_id"]), public_id(keep["student_id"])
        code = html.escape(keep["code"] or "—")
        return _page(f"""<div class='no-refresh'><h1>Unir dois registros? · Merge two records?</h1>
<p><a href='/instructor/turma'>← turma / class list</a></p>
<table class='merge-what'><tr><th>deixa de existir / merged away</th><td>{_who(gone)}</td><td>{gone['answers']} resposta(s)</td></tr>
<tr><th>fica / kept</th><td>{_who(keep)}</td><td>{keep['answers']} resposta(s)</td></tr></table>
<ul><li>As {gone['answers']} resposta(s) de <bdi>{html.escape(gone['name'])}</bdi> passam para <bdi>{html.escape(keep['name'])}</bdi>;
em cada questão conta a melhor tentativa (numa questão de texto, a melhor nota dada à mão). / The answers move; the better
attempt of each question counts.</li>
<li>Fica o nome, os valores sorteados e o código pessoal <code>{code}</code> do registro que fica; as respostas já dadas
continuam com a nota que tiveram. / The kept record's name, values and code stay.</li>
<li>O código de <bdi>{html.escape(gone['name'])}</bdi> deixa de valer; um navegador que ainda o tenha passa para o registro que
fica. Não dá para desfazer. / The other code stops working. This cannot be undone.</li></ul>
<form method='post' action='/instructor/turma/unir'><input type='hidden' name='gone' value='{html.escape(g)}'>
<input type='hidden' name='keep' value='{html.escape(k)}'><input type='hidden' name='confirm' value='1'>
<button type='submit' class='danger'>Confirmar a união / confirm the merge</button> <a href='/instructor/turma'>cancelar / cancel</a>
</form></div>""")
    try:
        out = progress.merge_students(gone["student_id"], keep["student_id"])
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    except ValueError as exc:
        return _err_page(str(exc), 422)
    return RedirectResponse("/instructor/turma?" + urlencode({"merged": public_id(keep["student_id"]),
                                                               "n": out["answers"]}), status_code=303)


# -- one student: a deadline extension, a reset of attempts, deleting a test student ------------------------------
ST = Texts({
    "title": ("Aluno(a): {name}", "Student: {name}"),
    "back": ("← progresso da turma", "← class progress"),
    "back_class": ("turma e códigos", "class list and codes"),
    "none": ("aluno não encontrado", "no such student"),
    "origin": ("pedido de outro site recusado", "a request from another site was refused"),
    "deadlines": ("Prazo deste aluno", "This student's deadline"),
    "deadlines_note": ("Prorrogar o prazo de um roteiro só para este aluno: as respostas dadas até a nova data deixam de"
                       " ficar «atrasadas», também as já enviadas.",
                       "Extend one worksheet's deadline for this student alone: answers given up to the new date are no"
                       " longer late, those already sent too."),
    "worksheet": ("roteiro", "worksheet"),
    "due": ("prazo do roteiro", "worksheet's deadline"),
    "own_due": ("prazo deste aluno", "this student's deadline"),
    "no_due": ("sem prazo", "no deadline"),
    "same": ("o do roteiro", "the worksheet's"),
    "extend": ("Prorrogar até", "Extend to"),
    "extend_btn": ("Prorrogar", "Extend"),
    "remove": ("tirar a prorrogação", "remove the extension"),
    "attempts": ("Tentativas", "Attempts"),
    "attempts_note": ("Zerar as tentativas deixa o aluno tentar de novo uma questão que já recusava respostas (o limite"
                      " de tentativas volta a contar do zero). As respostas anteriores ficam no histórico e a melhor"
                      " nota delas continua valendo.",
                      "Resetting the attempts lets the student try again a question that refused answers (the limit"
                      " counts from zero again). The earlier answers stay as history and their best score still counts."),
    "all_q": ("todas as questões do roteiro", "every question of the worksheet"),
    "reset_btn": ("Zerar tentativas", "Reset attempts"),
    "no_answers": ("Este aluno ainda não respondeu nada.", "This student has not answered anything yet."),
    "delete": ("Excluir este aluno", "Delete this student"),
    "delete_note": ("Para um aluno de teste: apaga o registro e todas as respostas dele. Uma página pede a confirmação.",
                    "For a test student: deletes the record and all their answers. A page asks to confirm."),
    "delete_btn": ("Excluir…", "Delete…"),
    "bad_date": ("Data inválida: escreva como 20/12/2026 23:59.", "Invalid date: write it as 2026-12-20 23:59."),
    "no_ws_due": ("Este roteiro não tem prazo: não há o que prorrogar.", "This worksheet has no deadline to extend."),
    "before_due": ("A nova data precisa ser depois do prazo do roteiro ({due}).",
                   "The new date must be after the worksheet's deadline ({due})."),
    "no_ws": ("não há esse roteiro", "no such worksheet"),
    "extended": ("Prazo de {name} em «{ws}» prorrogado até {due}.", "{name}'s deadline on “{ws}” extended to {due}."),
    "unextended": ("{name} voltou ao prazo do roteiro em «{ws}».", "{name} is back on the worksheet's deadline on “{ws}”."),
    "reset": ("{n} resposta(s) de {name} em «{ws}» agora são histórico: as tentativas contam do zero.",
              "{n} answer(s) of {name} on “{ws}” are history now: the attempts count from zero."),
})


def _student_of(progress, pid: str) -> str | None:
    return progress.student_of_public(str(pid or "")[:64])


def _zone_of_due(due):
    """The zone a typed date means: the worksheet's due's (its UTC offset), else the class's (São Paulo)."""
    from app.routes.instructor import zone_of

    return due.tzinfo if due is not None and due.tzinfo is not None else zone_of(None)[1]


def parse_local(text: str, zone):
    """A date and time as the form sends it (``2026-12-20T23:59``, a browser's datetime-local) or as a teacher types
    it (``20/12/2026 23:59``, ``20/12/2026 às 23h59``, ``2026-12-20 23:59``), in ``zone``; ValueError otherwise."""
    import datetime as dt
    import re

    t = re.sub(r"\s+(às|as|at)\s+", " ", text.strip()).replace("h", ":").replace("T", " ")
    for fmt in ("%Y-%m-%d %H:%M", "%Y-%m-%d %H:%M:%S", "%d/%m/%Y %H:%M", "%d/%m/%Y %H:%M:%S", "%d/%m/%Y"):
        try:
            got = dt.datetime.strptime(t, fmt)
        except ValueError:
            continue
        if fmt == "%d/%m/%Y":
            got = got.replace(hour=23, minute=59)  # a day alone: to its end, as a deadline is read
        return got.replace(tzinfo=zone)
    raise ValueError(text)


def _student_page(request: Request, progress, sid: str, msg: str = "", error: str = "", status: int = 200):
    import datetime as dt

    from app.labs import library
    from app.routes.instructor import _ilang
    from app.routes.worksheets import due_text

    lang = _ilang(request)
    t = ST.of(lang)
    suffix = "?lang=en" if lang == "en" else ""
    try:
        name = progress.student_name(sid) or ""
        ext = progress.extensions_of(sid)
        grades = progress.grades(sid)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    pid = html.escape(public_id(sid))
    lib = library(request.app.state.settings)
    sheets = lib.list() if lib is not None else []
    hidden = f"<input type='hidden' name='student' value='{pid}'>"
    rows = []
    for ws in sheets:
        due = ws.header.due
        wid = html.escape(ws.id)
        mine = ext.get((sid, ws.id))
        if due is None:
            own, form = t["same"], t["no_due"]
        else:
            zone = _zone_of_due(due)
            limit = dt.datetime.fromtimestamp(mine, zone) if mine is not None else due.astimezone(zone)
            own = html.escape(due_text(limit, lang)) if mine is not None else t["same"]
            undo = (f" <button type='submit' name='remove' value='1' class='link'>{t['remove']}</button>"
                    if mine is not None else "")
            form = (f"<form method='post' action='/instructor/aluno/prazo{suffix}' class='inline extend'>{hidden}"
                    f"<input type='hidden' name='worksheet' value='{wid}'><label>{t['extend']} <input"
                    f" type='datetime-local' name='due' value='{limit:%Y-%m-%dT%H:%M}' required></label>"
                    f" <button type='submit'>{t['extend_btn']}</button>{undo}</form>")
        shown_due = html.escape(due_text(due, lang)) if due is not None else t["no_due"]
        rows.append(f"<tr data-worksheet='{wid}'><td>{html.escape(ws.header.title.get(lang))}</td><td>{shown_due}</td>"
                    f"<td class='own-due'>{own}</td><td>{form}</td></tr>")
    deadlines = (f"<section class='deadlines'><h2>{t['deadlines']}</h2><p>{t['deadlines_note']}</p>"
                 f"<div class='table-wrap'><table><thead><tr><th>{t['worksheet']}</th><th>{t['due']}</th>"
                 f"<th>{t['own_due']}</th><th></th></tr></thead><tbody>{''.join(rows)}</tbody></table></div></section>")
    by_ws: dict[str, list[dict]] = {}
    for g in grades:
        by_ws.setdefault(g["worksheet"], []).append(g)
    resets = []
    titles = {ws.id: ws.header.title.get(lang) for ws in sheets}
    for wid, gs in by_ws.items():
        opts = f"<option value=''>{t['all_q']}</option>" + "".join(
            f"<option value='{html.escape(g['step'])}/{html.escape(g['question'])}'>{html.escape(g['step'])}/"
            f"{html.escape(g['question'])} ({g['attempts']})</option>" for g in gs)
        resets.append(f"<form method='post' action='/instructor/aluno/tentativas{suffix}' class='reset'>{hidden}"
                      f"<input type='hidden' name='worksheet' value='{html.escape(wid)}'><strong>"
                      f"{html.escape(titles.get(wid, wid))}</strong> <select name='question'>{opts}</select> "
                      f"<button type='submit'>{t['reset_btn']}</button></form>")
    attempts = (f"<section class='attempts'><h2>{t['attempts']}</h2><p>{t['attempts_note']}</p>"
                + ("".join(resets) or f"<p>{t['no_answers']}</p>") + "</section>")
    delete = (f"<section class='delete'><h2>{t['delete']}</h2><p>{t['delete_note']}</p><form method='post'"
              f" action='/instructor/aluno/excluir'>{hidden}<button type='submit' class='danger'>{t['delete_btn']}"
              "</button></form></section>")
    head = (f"<h1>{html.escape(t['title'].format(name=name or '—'))} <small class='sid'>#{pid[:6]}</small></h1>"
            f"<p><a href='/instructor{suffix}'>{t['back']}</a> · <a href='/instructor/turma'>{t['back_class']}</a></p>"
            + (f"<p class='saved' role='status'>{html.escape(msg)}</p>" if msg else "")
            + (ERR.format(html.escape(error)) if error else ""))
    return _page(f"<div class='no-refresh student-page'>{head}{deadlines}{attempts}{delete}</div>", status, lang=lang)


@router.get("/instructor/aluno", response_class=HTMLResponse, summary="One student: deadline, attempts, delete")
def student_page(request: Request, student: str = Query(..., max_length=64), done: str = Query("", max_length=20),
                 worksheet: str = Query("", max_length=120), n: int = 0, progress=Depends(get_progress)):
    """``done``: what the last form did (``prazo``, ``tentativas``), told from the database and counts, never from
    words in the address."""
    refused = _instructor_or_login(request)
    if refused is not None:
        return refused
    sid = _student_of(progress, student)
    if sid is None:
        return _err_page(ST("none"), 404)
    return _student_page(request, progress, sid, _done_message(request, progress, sid, done, worksheet, n))


def _done_message(request: Request, progress, sid: str, done: str, wid: str, n: int) -> str:
    import datetime as dt

    from app.labs import get_worksheet
    from app.routes.instructor import _ilang
    from app.routes.worksheets import due_text

    lang = _ilang(request)
    ws = get_worksheet(request.app.state.settings, wid) if wid else None
    if ws is None or done not in ("prazo", "tentativas"):
        return ""
    name, title = progress.student_name(sid) or "", ws.header.title.get(lang)
    if done == "tentativas":
        return ST("reset", lang, n=n, name=name, ws=title)
    mine = progress.extensions_of(sid, ws.id).get((sid, ws.id))
    if mine is None:
        return ST("unextended", lang, name=name, ws=title)
    due = dt.datetime.fromtimestamp(mine, _zone_of_due(ws.header.due))
    return ST("extended", lang, name=name, ws=title, due=due_text(due, lang))


async def _student_form(request: Request, progress):
    """(student id, form, None) for a teacher's POST from this site, else (None, None, the refusal page)."""
    from app.routes.instructor import _ilang

    refused = _instructor_or_login(request)
    if refused is not None:
        return None, None, refused
    if not origin_allowed(request.headers):
        return None, None, _err_page(ST("origin", _ilang(request)), 403)
    form = await _form(request)
    try:
        sid = _student_of(progress, form.get("student", ""))
    except StoreUnavailable as exc:
        return None, None, _err_page(str(exc), 503)
    if sid is None:
        return None, None, _err_page(ST("none", _ilang(request)), 404)
    return sid, form, None


def _back_to(request: Request, sid: str, **params) -> RedirectResponse:
    lang = {"lang": "en"} if request.query_params.get("lang") == "en" else {}
    return RedirectResponse("/instructor/aluno?" + urlencode({"student": public_id(sid), **params, **lang}),
                            status_code=303)


@router.post("/instructor/aluno/prazo", response_class=HTMLResponse, summary="Extend one student's deadline",
             responses=UNAVAILABLE_RESPONSE)
async def extend_deadline(request: Request, progress=Depends(get_progress)):
    """Fields ``student`` (public id), ``worksheet``, ``due`` (a date and time in the worksheet's zone, later than its
    due), or ``remove=1``: back to the worksheet's due."""
    from app.labs import get_worksheet
    from app.routes.instructor import _ilang
    from app.routes.worksheets import due_text

    sid, form, refused = await _student_form(request, progress)
    if refused is not None:
        return refused
    lang = _ilang(request)
    ws = get_worksheet(request.app.state.settings, form.get("worksheet", "")[:120])
    if ws is None:
        return _student_page(request, progress, sid, error=ST("no_ws", lang), status=404)
    due = ws.header.due
    when = None
    if form.get("remove") != "1":
        if due is None:
            return _student_page(request, progress, sid, error=ST("no_ws_due", lang), status=422)
        try:
            when = parse_local(form.get("due", "")[:40], _zone_of_due(due))
        except ValueError:
            return _student_page(request, progress, sid, error=ST("bad_date", lang), status=422)
        if when <= due:
            return _student_page(request, progress, sid, error=ST("before_due", lang, due=due_text(due, lang)),
                                 status=422)
    try:
        progress.set_extension(sid, ws.id, when.timestamp() if when is not None else None)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    return _back_to(request, sid, done="prazo", worksheet=ws.id)


@router.post("/instructor/aluno/tentativas", response_class=HTMLResponse, summary="Reset one student's attempts",
             responses=UNAVAILABLE_RESPONSE)
async def reset_attempts(request: Request, progress=Depends(get_progress)):
    """Fields ``student`` (public id), ``worksheet`` and ``question`` (``step/question``; empty: every question)."""
    sid, form, refused = await _student_form(request, progress)
    if refused is not None:
        return refused
    wid = form.get("worksheet", "")[:120]
    step, _, question = form.get("question", "")[:241].partition("/")
    try:
        n = progress.reset_attempts(sid, wid, step or None, question or None)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    return _back_to(request, sid, done="tentativas", worksheet=wid, n=n)


@router.post("/instructor/aluno/excluir", response_class=HTMLResponse, summary="Delete a (test) student",
             responses=UNAVAILABLE_RESPONSE)
async def delete_student(request: Request, progress=Depends(get_progress)):
    """Field ``student`` (public id); without ``confirm=1`` a page says what will be deleted and asks."""
    sid, form, refused = await _student_form(request, progress)
    if refused is not None:
        return refused
    if form.get("confirm") != "1":
        try:
            f = progress.student_footprint(sid)
        except StoreUnavailable as exc:
            return _err_page(str(exc), 503)
        name = html.escape(f["name"] or "—")
        per = "".join(f"<li><code>{html.escape(w)}</code>: {k} resposta(s)</li>" for w, k in sorted(f["answers"].items()))
        total = sum(f["answers"].values())
        pid = html.escape(public_id(sid))
        return _page(f"""<div class='no-refresh'><h1>Excluir <bdi>{name}</bdi>? · Delete this student?</h1>
<p><a href='/instructor/aluno?student={pid}'>← voltar ao aluno / back</a></p>
<p>Será apagado para sempre / to be deleted for good:</p>
<ul class='delete-what'><li>{total} resposta(s) de <bdi>{name}</bdi> <small class='sid'>#{pid[:6]}</small>{'<ul>' + per + '</ul>' if per else ''}</li>
<li>{f['hand_grades']} nota(s) dada(s) à mão e {f['extensions']} prorrogação(ões) de prazo</li>
<li>o nome{', o código pessoal' if f['code'] else ''}{' e a linha na lista da turma' if f['listed'] else ''}</li></ul>
<p>O aluno some da grade e das planilhas (CSV). Não dá para desfazer. Use para alunos de teste; para a mesma pessoa em
dois registros, use «unir». / The student leaves the grid and the CSVs. This cannot be undone.</p>
<form method='post' action='/instructor/aluno/excluir'><input type='hidden' name='student' value='{pid}'>
<input type='hidden' name='confirm' value='1'><button type='submit' class='danger'>Confirmar a exclusão / confirm the
deletion</button> <a href='/instructor/aluno?student={pid}'>cancelar / cancel</a></form></div>""")
    try:
        out = progress.delete_student(sid)
    except StoreUnavailable as exc:
        return _err_page(str(exc), 503)
    return RedirectResponse("/instructor/turma?" + urlencode({"deleted": out["answers"]}), status_code=303)


@router.get("/api/instructor/totals.csv", summary="One row per student: matrícula, e-mail, each worksheet's points, total",
            dependencies=[Depends(require_instructor)], response_class=Response, responses=UNAVAILABLE_RESPONSE)
def totals_csv(request: Request, lang: str = Query("pt", pattern="^(pt|en)$"), progress=Depends(get_progress)):
    """Every student of the class list (also those without answers: an empty cell, not a zero) and every
    other student with answers; a worksheet's cell is the student's points on it, as /instructor counts them
    (the best attempt of each question, hand grades); ``total`` their sum, ``total_max`` the worksheets' points."""
    from app.labs import library

    pt = lang == "pt"
    settings = request.app.state.settings
    prog = progress.progress()
    records = progress.class_records()
    points: dict[tuple[str, str], float] = {}
    sheets = []
    for w in prog["worksheets"]:
        sheets.append(w["worksheet"])
        for st in w["students"]:
            points[(w["worksheet"], st["student_id"])] = st["points"]
    lib = library(settings)
    for ws in (lib.list() if lib is not None else []):
        if ws.id not in sheets:
            sheets.append(ws.id)
    sheets.sort()
    top = {s: worksheet_points(settings, s) for s in sheets}

    def num(v: float | None) -> str:
        return "" if v is None else (f"{v:g}".replace(".", ",") if pt else f"{v:g}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\r\n", delimiter=";" if pt else ",")
    w.writerow(["student_name", "matricula", "email", "student_id", *sheets, "total", "total_max"])
    total_max = sum(v for v in top.values() if v is not None)
    for r in records:
        mine = [points.get((s, r["student_id"])) for s in sheets]
        if not r["listed"] and all(v is None for v in mine):
            continue  # a name typed without answers: nothing to grade
        w.writerow([_csv_safe(r["name"]), _csv_safe(r["matricula"] or ""), _csv_safe(r["email"] or ""),
                    public_id(r["student_id"]), *[num(v) for v in mine], num(sum(v or 0.0 for v in mine)),
                    num(total_max)])
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return Response("\ufeff" + buf.getvalue(), media_type="text/csv; charset=utf-8",
                    headers={"Content-Disposition": f'attachment; filename="maglev-totais-{stamp}.csv"',
                             "Cache-Control": "no-store"})


__all__ = ["router", "worksheet_points", "_n"]
