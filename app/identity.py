"""Who a student is: the class mode, personal codes, shared computers, the class list's CSV.

A student is the signed id in the cookie ``maglev_student`` (app/security.py); the worksheet's ``vary``
draw, the stored answers and the live lab's owner are all keyed by that id. This module adds the ways a
person keeps or leaves that id:

- **Personal code** (``XXXX-XXXX``, :func:`app.security.personal_code`): every record with a name (or on
  the class list) has one, shown on the student's page; typed once on another computer ("Já tenho um
  código") it puts that record's id back in the cookie: the answers, the ``vary`` values and the lab
  follow. A wrong code gets one message whether or not anybody has it; wrong codes count per address
  (:class:`app.security.Backoff`, ``MAGLEV_CODE_FREE_FAILURES``, default 20: a class behind one NAT
  address shares the count; a right code does not reset it, or a student could reset it with their own).
- **Sair** (log out, ``POST /sair``): the cookies of the identity are deleted; the next person on that
  browser gets a new id and sees nothing of the previous one.
- **Shared computers** (``MAGLEV_SHARED_IDLE_MINUTES``, ``MAGLEV_SHARED_ADDRESSES``): the page logs out
  after that long without input, and the server itself forgets an identity whose last activity stamp
  (cookie ``maglev_active``, signed) is older, so a closed tab does not hand the record to the next person.
- **Class mode** (``MAGLEV_CLASS_MODE``): ``open`` (a name typed on the page, anonymous use as before, plus
  the personal code) or ``roster`` (only the students of the class list the instructor uploaded answer, each
  after typing their code) or ``lti`` (only the students the LMS launched answer: a course on Moodle; their
  name comes from the LMS, and there are no personal codes: the LMS is how they come back).

Decisions (a teacher with 40 students and no LMS): the code is shown on every page of the student so it can
be copied any time; the instructor can download all codes (CSV, and a page to print and cut in slips) and
reissue one; a name cannot be changed once the record has answers (the teacher fixes names through the
class list); the typed name is never trusted over the record's (a roster name always wins).
"""

from __future__ import annotations

import csv
import io
import ipaddress
import re
import unicodedata
from functools import lru_cache

from app.security import ACTIVE_COOKIE, active_age, client_address, new_active
from maglev.texts import Texts

MODES = ("open", "roster", "lti")


class ClassModeError(ValueError):
    """A setting of identity the service cannot run with (one line, pt and en)."""


def check_settings(settings) -> None:
    """Refuse, in one line, a ``class_mode`` or ``shared_addresses`` the service cannot use."""
    mode = str(getattr(settings, "class_mode", "open") or "open").strip().lower()
    if mode not in MODES:
        raise ClassModeError(f"MAGLEV_CLASS_MODE={mode!r}: use open, roster ou lti / use open, roster or lti")
    try:
        shared_networks(getattr(settings, "shared_addresses", "") or "")
    except ValueError as exc:
        raise ClassModeError(f"MAGLEV_SHARED_ADDRESSES: {exc}; use endereços ou redes separados por vírgula, como"
                             " 10.1.2.0/24 / use addresses or networks separated by commas") from None


def class_mode(settings) -> str:
    mode = str(getattr(settings, "class_mode", "open") or "open").strip().lower()
    return mode if mode in MODES else "open"


def roster_mode(settings) -> bool:
    return class_mode(settings) == "roster"


def gated(settings) -> bool:
    """Do only known students answer (roster: the class list's; lti: the LMS's)?"""
    return class_mode(settings) in ("roster", "lti")


def member_of(app, student: str | None) -> dict | None:
    """In a gated mode, the student's row where they are known: the class list's (roster) or the LMS user
    (lti), each with a ``name``; None when the student is nobody there (or the mode is open)."""
    if not student:
        return None
    mode = class_mode(app.state.settings)
    if mode == "roster":
        return app.state.progress.roster_of(student)
    if mode == "lti":
        svc = getattr(app.state, "lti", None)
        user = svc.store.user_of_student(student) if svc is not None else None
        if user is None:
            return None
        return {**user, "name": app.state.progress.student_name(student) or user.get("name") or ""}
    return None


# -- shared computers ----------------------------------------------------------------------------------
@lru_cache(maxsize=8)
def shared_networks(spec: str) -> tuple:
    """The networks of ``MAGLEV_SHARED_ADDRESSES`` (ValueError naming a bad entry)."""
    out = []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        try:
            out.append(ipaddress.ip_network(part, strict=False))
        except ValueError:
            raise ValueError(f"{part!r} não é um endereço nem uma rede / is not an address or a network") from None
    return tuple(out)


def idle_seconds(request) -> float:
    """The idle time after which this computer's student is logged out (0: not a shared computer, or off)."""
    settings = request.app.state.settings
    minutes = float(getattr(settings, "shared_idle_minutes", 0) or 0)
    if minutes <= 0:
        return 0.0
    nets = shared_networks(getattr(settings, "shared_addresses", "") or "")
    if nets:
        try:
            addr = ipaddress.ip_address(client_address(request))
        except ValueError:
            return 0.0
        if not any(addr in n for n in nets):
            return 0.0
    return minutes * 60.0


def ping_every(idle: float) -> float:
    """Seconds between the page's "still here" pings while its student is active (well inside the idle time)."""
    return min(60.0, idle / 3.0)


def expired(request, student: str) -> bool:
    """On a shared computer: is ``student``'s last activity older than the idle time (or unknown)? The server
    allows one ping interval more than the page, which logs out first."""
    idle = idle_seconds(request)
    if idle <= 0:
        return False
    age = active_age(request.cookies.get(ACTIVE_COOKIE), student)
    return age is None or age > idle + ping_every(idle)


def touch(resp, request, student: str | None) -> None:
    """Stamp the student's activity on a shared computer (a cookie of the browser session only)."""
    if student and idle_seconds(request) > 0:
        from app.security import set_site_cookie

        set_site_cookie(resp, request, ACTIVE_COOKIE, new_active(student), httponly=True, path="/")  # also in an LMS iframe


def forget(resp) -> None:
    """Delete every cookie of a student's identity (the language is not the student's: it stays)."""
    from app.security import BROWSER_COOKIE, delete_cookie

    for name in (BROWSER_COOKIE, ACTIVE_COOKIE):
        delete_cookie(resp, name, cross_site=False, path="/", httponly=True)
        # an LMS's launch (app/routes/lti.py) set them inside its iframe as SameSite=None; Secure; Partitioned:
        # Chromium refuses the Lax deletion there, and "Sair" in Moodle's iframe said "Você saiu" and kept the
        # student (tests/test_lti_browser.py); this one reaches that copy (ignored over plain http)
        delete_cookie(resp, name, cross_site=True, path="/", httponly=True)


# -- code entry's back-off -------------------------------------------------------------------------------
def code_backoff(request):
    """One per app: wrong personal codes per address (a right one does not reset it, see the module)."""
    from app.security import Backoff

    st = request.app.state
    b = getattr(st, "code_backoff", None)
    if b is None:
        b = st.code_backoff = Backoff(free=int(getattr(st.settings, "code_free_failures", 20) or 20))
    return b


# -- texts ------------------------------------------------------------------------------------------------
T = Texts({
    "your_code": ("Seu código pessoal:",
                  "Your personal code:"),
    "note_code": ("anote-o para continuar em outro computador.",
                  "write it down to continue on another computer."),
    "no_code": ("(o seu código não pode ser mostrado; peça um novo ao professor)",
                "(your code cannot be shown; ask the instructor for a new one)"),
    "have_code": ("Já tenho um código",
                  "I have a code"),
    "code_label": ("Código pessoal",
                   "Personal code"),
    "enter": ("Entrar",
              "Enter"),
    "roster_lead": ("Digite o seu código pessoal (o professor entregou a você) para começar:",
                    "Type your personal code (your instructor gave it to you) to start:"),
    "logout": ("Sair",
               "Log out"),
    "logout_q": ("Sair deste computador?",
                 "Log out of this computer?"),
    "logout_warn": ("Para voltar às suas respostas (aqui ou em outro computador) você vai precisar do seu código"
                    " pessoal:",
                    "To come back to your answers (here or on another computer) you will need your personal"
                    " code:"),
    "logout_nocode": ("Para voltar às suas respostas você vai precisar do seu código pessoal (peça-o ao professor"
                      " se não o anotou).",
                      "To come back to your answers you will need your personal code (ask your instructor if"
                      " you did not write it down)."),
    "logout_yes": ("Sair",
                   "Log out"),
    "logout_no": ("Continuar aqui",
                  "Stay here"),
    "left": ("Você saiu. Este computador está pronto para o próximo aluno; para voltar às suas respostas, use o"
             " seu código pessoal.",
             "You logged out. This computer is ready for the next student; to come back to your answers, use your"
             " personal code."),
    "left_idle": ("A sessão anterior foi encerrada depois de {n} min sem atividade (computador compartilhado)."
                  " Para continuar, digite o seu código pessoal.",
                  "The previous session was closed after {n} min without activity (shared computer). To"
                  " continue, type your personal code."),
    "idle_warn": ("Sem atividade: por segurança neste computador compartilhado, você sairá em {s} s.",
                  "No activity: for safety on this shared computer, you will be logged out in {s} s."),
    "idle_stay": ("Continuar aqui",
                  "Stay here"),
    "wrong": ("Código não reconhecido: confira as 8 letras e algarismos e digite de novo.",
              "Code not recognised: check its 8 letters and digits and type it again."),
    "malformed": ("Um código pessoal tem 8 letras e algarismos, como ABCD-2345 (sem 0, O, 1, I nem L).",
                  "A personal code has 8 letters and digits, such as ABCD-2345 (no 0, O, 1, I or L)."),
    "throttled": ("Muitos códigos errados deste endereço: espere {s} s e tente de novo.",
                  "Too many wrong codes from this address: wait {s} s and try again."),
    "stale_key": ("Este código é de um registro que o serviço não consegue mais abrir (a chave do serviço mudou);"
                  " fale com o professor.",
                  "This code belongs to a record the service can no longer open (its key changed); talk to"
                  " your instructor."),
    "need_code": ("Digite o seu código pessoal acima antes de responder.",
                  "Type your personal code above before answering."),
    "lti_lead": ("Nesta turma você entra pela atividade no Moodle: abra-a por lá (a sua nota vai para o Moodle).",
                 "In this class you enter through the activity on the LMS: open it there (your grade goes to the"
                 " LMS)."),
    "lti_name": ("Nesta turma o seu nome vem do Moodle.",
                 "In this class your name comes from the LMS."),
    "lti_code": ("Nesta turma não há códigos pessoais: entre pela atividade no Moodle, em qualquer computador.",
                 "This class has no personal codes: enter through the activity on the LMS, on any computer."),
    "roster_name": ("Nesta turma você entra com o seu código pessoal; o nome vem da lista do professor.",
                    "In this class you enter with your personal code; your name comes from the instructor's list."),
    "locked": ("Você já tem respostas como «{name}»: o nome não muda mais. Se você não é {name}, clique em Sair;"
               " para corrigir o nome, fale com o professor.",
               "You already have answers as «{name}»: the name no longer changes. If you are not {name}, click"
               " Log out; to fix the name, talk to your instructor."),
    "expired": ("Sua sessão terminou por inatividade neste computador compartilhado: recarregue a página e digite"
                " o seu código.",
                "Your session ended after inactivity on this shared computer: reload the page and type your"
                " code."),
    "enter_title": ("Entrar com o seu código pessoal",
                    "Enter with your personal code"),
    "enter_lead": ("Digite o código pessoal que você recebeu (ou que aparece na sua página de roteiro). Ele traz"
                   " de volta as suas respostas, os seus valores e o seu laboratório, em qualquer computador.",
                   "Type the personal code you received (or that your worksheet page shows). It brings back your"
                   " answers, your values and your lab, on any computer."),
    "welcome": ("Bem-vindo(a), {name}.",
                "Welcome, {name}."),
    "back": ("voltar",
             "back"),
    "student": ("Aluno(a):",
                "Student:"),
    "enter_code_link": ("Entrar com meu código pessoal",
                        "Enter with my personal code"),
    "origin": ("pedido de outro site recusado",
               "a request from another site was refused"),
})


def safe_next(value: str | None, default: str = "/") -> str:
    """A local path to go to after entering or leaving (never another site: no scheme, no ``//``)."""
    v = (value or "").strip()
    if not v.startswith("/") or v.startswith("//") or "\\" in v or any(ord(ch) < 32 for ch in v) or len(v) > 300:
        return default
    return v


def with_query(path: str, key: str, value: str) -> str:
    """``path`` with ``key=value`` set in its query (any earlier ``key`` dropped)."""
    from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

    p = urlsplit(path)
    q = [(k, v) for k, v in parse_qsl(p.query, keep_blank_values=True) if k != key] + [(key, value)]
    return urlunsplit(("", "", p.path, urlencode(q), ""))


# -- the class list's CSV --------------------------------------------------------------------------------
# Header names the teacher's spreadsheet may use (accents, case, spaces and punctuation ignored); Moodle's
# participants export has "Nome", "Sobrenome", "Número de identificação" and "Endereço de email".
_NAME = {"nome", "name", "aluno", "aluna", "alunoa", "alunos", "estudante", "student", "nomecompleto", "fullname",
         "nomedoaluno", "nomedoestudante", "primeironome", "firstname", "participante"}
_SURNAME = {"sobrenome", "surname", "lastname", "ultimonome", "apelido"}
_MATRICULA = {"matricula", "ra", "registro", "registroacademico", "nmatricula", "nodematricula", "numerodematricula",
              "numeromatricula", "matriculano", "idnumber", "numerodeidentificacao", "studentid", "studentnumber",
              "id", "prontuario", "cpf"}
_EMAIL = {"email", "emails", "emailaddress", "enderecodeemail", "enderecodeemails", "correioeletronico", "correio",
          "mail", "emailinstitucional"}
_EMAIL_RE = re.compile(r"^[^@\s;,<>\"']+@[^@\s;,<>\"']+\.[^@\s;,<>\"']+$")
MAX_ROWS = 2000  #: students of one class list (a lecture of 40, or a whole year)


def _key(cell: str) -> str:
    s = unicodedata.normalize("NFKD", cell.strip().casefold())
    return "".join(ch for ch in s if ch.isalnum())


def decode_class_list(data: bytes) -> str:
    """The text of an uploaded class list: UTF-8 with or without BOM, UTF-16 (Excel's "Unicode text"), else
    Windows-1252 / Latin-1 (what Excel for Windows saves as "CSV" in Brazil)."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    elif data.startswith((b"\xff\xfe", b"\xfe\xff")):
        return data.decode("utf-16")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        pass
    try:
        return data.decode("cp1252")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _delimiter(text: str) -> str:
    """``;`` (pt-BR spreadsheets), ``,`` or a tab (pasted from a spreadsheet), by the first line that has one."""
    for line in text.splitlines():
        if line.strip():
            counts = {d: line.count(d) for d in (";", "\t", ",")}
            best = max(counts, key=lambda d: (counts[d], d == ";"))
            return best if counts[best] else ";"
    return ";"


def parse_class_list(data: bytes | str) -> tuple[list[dict], list[str]]:
    """The rows of a class list (``name``, ``matricula``, ``email``) and its problems, one line each
    (Portuguese / English, naming the line). A header row names the columns (any order; "Nome" and
    "Sobrenome" are joined); without one, the columns are name, matrícula, e-mail. A row with a problem is left
    out (the others are kept); a matrícula or e-mail twice is a problem of the later row."""
    from app.names import NameRefused, clean_name, name_key

    text = decode_class_list(data) if isinstance(data, bytes) else data
    text = text.lstrip("\ufeff")
    delim = _delimiter(text)
    lines = list(csv.reader(io.StringIO(text), delimiter=delim))
    numbered = [(i + 1, [c.strip() for c in r]) for i, r in enumerate(lines) if any(c.strip() for c in r)]
    problems: list[str] = []
    if not numbered:
        return [], ["a lista está vazia / the list is empty"]
    cols = {"name": [], "surname": None, "matricula": None, "email": None}
    first_no, first = numbered[0]
    keys = [_key(c) for c in first]
    if any(k in _NAME for k in keys):
        for j, k in enumerate(keys):
            if k in _NAME:
                cols["name"].append(j)
            elif k in _SURNAME and cols["surname"] is None:
                cols["surname"] = j
            elif k in _MATRICULA and cols["matricula"] is None:
                cols["matricula"] = j
            elif k in _EMAIL and cols["email"] is None:
                cols["email"] = j
        cols["name"] = cols["name"][:1]
        body = numbered[1:]
    else:
        cols = {"name": [0], "surname": None, "matricula": 1, "email": 2}
        body = numbered
        # a header the list does not know: its third cell is no e-mail while the rows' are
        if len(first) >= 3 and "@" not in first[2] and any(len(r) >= 3 and "@" in r[2] for _, r in numbered[1:]):
            problems.append(f"linha {first_no}: cabeçalho não reconhecido ({'; '.join(first)}); use as colunas"
                            f" nome, matrícula, e-mail / line {first_no}: header not recognised; use the columns"
                            " name, matrícula, e-mail")
            body = numbered[1:]
    if len(body) > MAX_ROWS:
        problems.append(f"a lista tem {len(body)} alunos; o máximo é {MAX_ROWS} / the list has {len(body)}"
                        f" students; at most {MAX_ROWS}")
        body = body[:MAX_ROWS]

    def cell(r: list[str], j: int | None) -> str:
        return r[j] if j is not None and j < len(r) else ""

    rows: list[dict] = []
    seen_mat: dict[str, int] = {}
    seen_mail: dict[str, int] = {}
    seen_name: dict[str, int] = {}
    for no, r in body:
        raw = " ".join(x for x in (cell(r, cols["name"][0] if cols["name"] else None), cell(r, cols["surname"])) if x)
        where = f"linha {no}"
        try:
            name = clean_name(raw) if raw else ""
        except NameRefused as exc:
            problems.append(f"{where}: {exc} / line {no}")
            continue
        if not name:
            problems.append(f"{where}: sem nome / line {no}: no name")
            continue
        mat = " ".join(cell(r, cols["matricula"]).split())
        mail = cell(r, cols["email"]).strip().strip("<>").strip()
        if mat and re.fullmatch(r"\d+([.,]\d+)?[eE]\+?\d+", mat):
            problems.append(f"{where}: a matrícula {mat} virou notação científica na planilha; formate a coluna"
                            f" como texto e exporte de novo / line {no}: the matrícula became scientific notation")
            continue
        if len(mat) > 40 or any(unicodedata.category(ch)[0] == "C" for ch in mat):
            problems.append(f"{where}: matrícula inválida / line {no}: invalid matrícula")
            continue
        if mail and (len(mail) > 254 or not _EMAIL_RE.match(mail)):
            problems.append(f"{where}: e-mail inválido ({mail}) / line {no}: invalid e-mail")
            continue
        if mat and mat.casefold() in seen_mat:
            problems.append(f"{where}: a matrícula {mat} já está na linha {seen_mat[mat.casefold()]} / line {no}:"
                            " a repeated matrícula")
            continue
        if mail and mail.casefold() in seen_mail:
            problems.append(f"{where}: o e-mail {mail} já está na linha {seen_mail[mail.casefold()]} / line {no}:"
                            " a repeated e-mail")
            continue
        nk = name_key(name)
        if not mat and not mail and nk in seen_name:
            problems.append(f"{where}: {name} já está na linha {seen_name[nk]}, sem matrícula nem e-mail para"
                            f" distinguir os dois / line {no}: a repeated name with no matrícula or e-mail")
            continue
        if mat:
            seen_mat[mat.casefold()] = no
        if mail:
            seen_mail[mail.casefold()] = no
        seen_name.setdefault(nk, no)
        rows.append({"name": name, "matricula": mat, "email": mail})
    return rows, problems


def multipart_fields(content_type: str, body: bytes) -> dict[str, bytes]:
    """The fields of a ``multipart/form-data`` body (the class list's upload form), by the standard library's
    parser (the service has no multipart dependency); a field's bytes as sent."""
    from email import policy
    from email.parser import BytesParser

    msg = BytesParser(policy=policy.HTTP).parsebytes(b"Content-Type: " + content_type.encode("latin-1", "replace")
                                                     + b"\r\n\r\n" + body)
    out: dict[str, bytes] = {}
    if not msg.is_multipart():
        return out
    for part in msg.iter_parts():
        name = part.get_param("name", header="content-disposition")
        if name and name not in out:
            out[str(name)] = part.get_payload(decode=True) or b""
    return out
