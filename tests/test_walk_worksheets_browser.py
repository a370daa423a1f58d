"""A student walks every step of every worksheet in a real browser (Debian chromium, headless,
1366x768, Portuguese).

For each worksheet in labs/*.md (one test each: ``-k pabst-5`` runs one), as a student would:

* open ``/worksheet/<id>?lang=pt`` and give a name;
* for each step, press "Abrir esta etapa no laboratório": the lab iframe opens the step's own live
  session (``/worksheet/<id>/lab?step=..`` -> ``/lab/<preset>/<sid>``) at the step's settings;
* find, by its label in the lab (maglev/controls.py, ``"<label> [<unit>]"``), every control the step
  opens, on its tab ("Controlador", "Referência", "Perturbações"), and see that it is not locked;
* where a question's answer needs a setting (its ``set``), make it with the lab's own widgets: a number
  typed in a slider's or number field's box (the Brazilian way, decimal comma), a dropdown's option by
  its label, a checkbox clicked; then "Reiniciar" so the run is the question's run;
* a measure question: set the window the worksheet page shows beside it in the "Medições" tab ("Janela:
  de t [s]", "até t [s] (0: agora)", "Usar esta janela"), read the line the page names
  (``data-measure``) as shown, type it into the question: "correct" (``.feedback.ok``);
* a number or choice question: the expected answer (the instructor's view of the worksheet, a student
  who computed correctly), numbers typed with a decimal comma: "correct";
* one wrong answer per worksheet (on its first number question, before the right one): the feedback has
  no number from which the expected value could be recomputed (no digits other than the prompt's).

Every problem found is collected and the worksheet's test fails at its end with the whole list (so
one run shows all of them, not only the first). Screenshots: artifacts/walk/<worksheet>-<step>.png;
times per worksheet: printed and in artifacts/walk/times.txt.

Slow: ~3-8 minutes per worksheet on a loaded 2-core machine (chromium's software WebGL, the engine).
"""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import httpx
import pytest

from tests.conftest import CONNECTED, ARTIFACTS, CHROMIUM, LiveServer, loopback_context, until

LABS = Path(__file__).resolve().parent.parent / "labs"
WORKSHEETS = sorted(p.stem for p in LABS.glob("*.md"))  # file stem = worksheet id (checked below)
SHOTS = ARTIFACTS / "walk"
TOKEN = "walk-test-token-0"
WAIT_MS = 180_000  # a loaded 2-core machine: the lab takes 10-40 s to connect, a screenshot up to a minute
WAIT_S = WAIT_MS / 1000
TABS = {"controller": "Controlador", "reference": "Referência", "disturbance": "Perturbações"}
STUDENT = "Aluna Teste da Silva"
#: (unit the Medições panel shows, unit the question asks): factor a student converts with
UNIT_FACTORS = {("mm", "m"): 1e-3, ("mN", "N"): 1e-3, ("mA", "A"): 1e-3, ("m", "mm"): 1e3, ("N", "mN"): 1e3}

# The whole walk takes 33 min on this 2-core machine (75-90 min at load 9-17): more than CI's
# budget beside the rest, so it runs when asked: MAGLEV_WALK=1 .venv/bin/python -m pytest -q
# tests/test_walk_worksheets_browser.py (-k <worksheet id> for one). All 9 passed on 2026-12-16
# (2.2-10 min a worksheet, 33 min in all, with chromium's GPU rasterization off: tests/conftest.py).
pytestmark = [pytest.mark.browser, pytest.mark.slow,
              pytest.mark.skipif(os.environ.get("MAGLEV_WALK") != "1",
                                 reason="the worksheet walk (75-90 min) runs with MAGLEV_WALK=1"),
              pytest.mark.skipif(not os.path.exists(CHROMIUM), reason=f"no Debian chromium at {CHROMIUM}"),
              pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")]


# ---------------------------------------------------------------------------------------------
# fixtures
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lib():
    """The worksheets the service serves, loaded (their answers computed: ~1 min here) before the first page."""
    from app.routes.worksheets import library
    from app.settings import Settings

    lb = library(Settings(labs=LABS))
    lb.refresh()
    assert not lb.errors, lb.errors
    return lb


@pytest.fixture(scope="module")
def server(lib, tmp_path_factory):
    # sessions in one worker process, few frames (fewer than tests/test_app_worksheets_browser.py): on 2 cores
    # chromium's software WebGL and the stepping would otherwise starve the test
    db = tmp_path_factory.mktemp("walk") / "progress.db"
    with LiveServer(max_sessions=40, lab_workers=1, frame_rate=6, plot_rate=3, readout_rate=2,
                    design_process=False, labs=LABS, database_url=f"sqlite:///{db}",
                    instructor_token=TOKEN) as srv:
        yield srv


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------
def _until(pred, what: str, timeout: float = WAIT_S, every: float = 0.3):
    return until(pred, what, timeout, every)  # this file's default wait


def pt_number(v: float, digits: int = 6) -> str:
    """A number as a Brazilian student types it: decimal comma, no thousands separator."""
    s = f"{float(v):.{digits}g}"
    return s.replace(".", ",")


def _dotted(cfg, key: str):
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(float(a), float(b), rel_tol=1e-6, abs_tol=1e-12)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _numbers_in(text: str) -> set[str]:
    """The numbers written in a text (digits with an optional decimal comma or point), normalized."""
    return {m.replace(",", ".").rstrip(".") for m in re.findall(r"\d+(?:[.,]\d+)?", text)}


class Walk:
    """One student on one worksheet: the page, its lab iframe and the problems found on the way."""

    def __init__(self, server, page, ws):
        self.srv = server
        self.page = page
        self.ws = ws
        self.problems: list[str] = []
        self.passed: list[str] = []
        self.sid: str | None = None
        self.lab = page.frame_locator("#lab")
        self.dirty = False  # settings changed in this step's session since its start or last reset
        self.values: dict = {}  # this student's own values where the worksheet varies them (its vary)

    # -- bookkeeping ------------------------------------------------------------------------
    def problem(self, where: str, what: str, shot: str | None = None) -> None:
        if shot:
            self.shot(shot)
            what += f" [screenshot {SHOTS.relative_to(ARTIFACTS.parent) / shot}]"
        self.problems.append(f"{self.ws.id} {where}: {what}")
        print(f"  PROBLEM {where}: {what}", flush=True)

    def log(self, what: str) -> None:
        print(f"    {time.strftime('%H:%M:%S')} {what}", flush=True)

    def shot(self, name: str) -> None:
        try:
            self.page.screenshot(path=str(SHOTS / name), timeout=WAIT_MS)
        except Exception as exc:  # noqa: BLE001 - a screenshot that times out is not the student's problem
            print(f"  (screenshot {name} failed: {exc})", flush=True)

    # -- the lab's session ------------------------------------------------------------------
    def frame_sid(self) -> str:
        frame = self.page.locator("#lab").element_handle().content_frame()
        return frame.url.split("?")[0].split("#")[0].rstrip("/").rsplit("/", 1)[-1]

    def state(self) -> dict:
        """The session's state from the API, as this browser (a session answers only its own browser's cookie)."""
        if not getattr(self, "_cookies", None):
            self._cookies = {c["name"]: c["value"] for c in self.page.context.cookies(self.srv.base)}
        r = httpx.get(f"{self.srv.base}/api/sessions/{self.sid}", cookies=self._cookies, timeout=30)
        r.raise_for_status()
        return r.json()

    def open_step(self, step: str) -> dict:
        """Press the step's "Abrir esta etapa no laboratório" and wait for its own session's lab."""
        self.log(f"step {step}: open its lab")
        old = self.frame_sid()
        sec = self.page.locator(f"section.step[data-step='{step}']")
        btn = sec.locator("button.to-lab")
        btn.scroll_into_view_if_needed()
        assert btn.inner_text().strip() == "Abrir esta etapa no laboratório"
        btn.click()
        self.sid = _until(lambda: (s := self.frame_sid()) not in (old, "lab") and re.fullmatch(r"[A-Za-z0-9_-]{6,}", s) and s,
                          f"step {step}: the lab iframe opens a new session")

        def attached():
            try:
                st = self.state()
            except httpx.HTTPError:
                return None
            return st if st["viewers"] >= 1 else None
        try:
            st = _until(attached, f"step {step}: a viewer attached to session {self.sid}")
            self.log(f"step {step}: session {self.sid[:6]}… has its viewer")
            self.lab.get_by_text(CONNECTED).first.wait_for(timeout=WAIT_MS)
            self.lab.get_by_text("Maglev Lab").first.wait_for(timeout=WAIT_MS)
            self.lab.locator("[role=tab][title='Controlador']").first.wait_for(timeout=WAIT_MS)
        except Exception:
            self.shot(f"{self.ws.id}-{step}-no-lab.png")
            raise
        self.close_notifications()
        self.dirty = False
        return st

    def close_notifications(self) -> None:
        """viser's "Software WebGL rendering detected" covers the right panel's tabs (Medições) at 1366x768."""
        for _ in range(3):
            close = self.lab.locator(".mantine-Notification-closeButton")
            if not close.count():
                return
            try:
                close.first.click(timeout=10_000)
            except Exception:  # noqa: BLE001 - gone meanwhile
                pass
            time.sleep(0.3)

    def tab(self, title: str) -> None:
        self.close_notifications()
        self.lab.locator(f"[role=tab][title='{title}']").first.click()

    def row(self, label: str):
        """The row of a lab widget by its label text (viser: a Mantine Flex with a <label> and the input)."""
        lit = "concat('" + label.replace("'", "', \"'\", '") + "', '')"
        return self.lab.locator(f"xpath=//label[normalize-space(.)={lit}]"
                                "/ancestor::div[contains(@class,'mantine-Flex-root')][1]")

    # -- controls ---------------------------------------------------------------------------
    def control(self, key: str, cfg):
        """(control, widget label, row) of a key in this lab, or None with the problem noted."""
        from maglev.controls import control_for, label_of

        c = control_for(cfg, key)
        if c is None:
            return None
        label = label_of(key, "pt", cfg)
        label = f"{label} [{c.unit}]" if c.unit else label
        self.tab(TABS[c.tab])
        r = self.row(label)
        try:
            r.first.wait_for(timeout=20_000)
        except Exception:  # noqa: BLE001
            return c, label, None
        return c, label, r.first

    def check_open(self, step: str, key: str, cfg) -> bool:
        got = self.control(key, cfg)
        if got is None:
            self.problem(f"step {step}", f"the step opens '{key}' but the lab has no control for it")
            return False
        c, label, r = got
        if r is None:
            self.problem(f"step {step}", f"control '{label}' ({key}) not found by its label on tab {TABS[c.tab]}",
                         shot=f"{self.ws.id}-{step}-missing-{key}.png")
            return False
        locked = r.locator("input.mantine-TextInput-input[disabled]").count() > 0 and c.kind != "numbers"
        if locked or r.locator("input[disabled]").count():
            self.problem(f"step {step}", f"control '{label}' ({key}) is open in the step but locked in the lab")
            return False
        return True

    def set_control(self, where: str, key: str, value, cfg) -> bool:
        """Change one setting with the lab's own widget, as a student; True once the session runs it."""
        got = self.control(key, cfg)
        if got is None or got[2] is None:
            self.problem(where, f"needs {key} = {value!r} but the lab shows no control for it")
            return False
        c, label, r = got
        self.log(f"set '{label}' = {value!r}")
        if not self.ws.open_controls(self._step) or key not in self.ws.open_controls(self._step):
            self.problem(where, f"needs '{label}' = {value!r} but the step locks that control")
            return False
        if c.kind in ("slider", "number"):
            box = r.locator("input.mantine-NumberInput-input").first
            box.click()
            box.press("Control+a")
            box.press_sequentially(pt_number(float(value) * c.scale))
            box.press("Enter")
        elif c.kind == "choice":
            r.locator("input[role=combobox]").first.click()
            # the open list's option whose text is the label: has_text alone also matched a hidden option of
            # another dropdown that contains it (the preset "..., senoide de 2 Hz" for the shape "senoide")
            label_re = re.compile("^\\s*" + re.escape(c.choice_label(value, "pt")) + "\\s*$")
            self.lab.locator("[role=option]:visible").filter(has_text=label_re).first.click()
        elif c.kind == "toggle":
            cb = r.locator("input[type=checkbox]").first
            if cb.is_checked() != bool(value):
                cb.click()
        elif c.kind == "numbers":
            box = r.locator("input").first
            vals = value if isinstance(value, (list, tuple)) else [value]
            box.click()
            box.press("Control+a")
            box.press_sequentially("; ".join(pt_number(v) for v in vals))
            box.press("Enter")

        def taken():
            return _same(self.state()["overrides"].get(key, object()), value)
        try:
            _until(taken, f"{key} = {value!r}", timeout=60)
        except AssertionError:
            st = self.state()
            self.problem(where, f"typed/chose {value!r} in '{label}' ({c.kind}) but the session has "
                         f"{st['overrides'].get(key)!r} (problems: {st['problems']})",
                         shot=f"{self.ws.id}-{self._step}-set-{key}.png")
            return False
        self.dirty = True
        return True

    def apply_settings(self, where: str, wanted: dict) -> bool:
        """Make the session run ``wanted`` (only what differs), with the lab's widgets."""
        from maglev.config import load_config

        raw = self.state()["overrides"]
        cur = load_config(self.ws.preset, overrides=raw)
        ok = True
        for key, v in wanted.items():
            if key in raw and _same(raw[key], v):  # as the step set it ("initial.x" = "reference" reads 25 mm)
                continue
            try:
                now = _dotted(cur, key)
            except AttributeError:
                continue
            if not _same(now, v):
                ok = self.set_control(where, key, v, cur) and ok
                cur = load_config(self.ws.preset, overrides=self.state()["overrides"])
        return ok

    def reset_and_run_to(self, t1: float) -> None:
        """"Reiniciar" (the question's run starts at t = 0 with its settings), then let it reach t1."""
        self.log(f"run to t = {t1:g} s (reset: {self.dirty})")
        if self.dirty:
            before = self.state()["time"]
            self.tab("Laboratório")
            self.lab.get_by_role("button", name="Reiniciar").first.click()
            try:
                _until(lambda: self.state()["time"] < before, "the run restarts at t = 0", timeout=30, every=0.1)
            except AssertionError:
                pass  # it ran less than the wait since its start: a restart shows no difference
            self.dirty = False

        def reached():
            st = self.state()
            if not st["running"]:
                self.tab("Laboratório")
                self.lab.get_by_role("button", name="Rodar").first.click()
            return st["time"] >= t1 + 0.02
        _until(reached, f"the run reaches t = {t1:g} s", timeout=max(WAIT_S, 60 * t1))

    def lab_text(self) -> str:
        """What the lab shows on its visible tabs: its text and the values in its fields."""
        frame = self.page.locator("#lab").element_handle().content_frame()
        return frame.evaluate("() => document.body.innerText + ' ' + "
                              "Array.from(document.querySelectorAll('input')).map(i => i.value).join(' ')")

    def design_text(self) -> str:
        """The Projeto tab once its design is computed (or after a minute of "calculando o projeto…")."""
        self.tab("Projeto")
        try:
            # the test's server designs in its own threads (design_process=False), slower than the
            # service's design process under the walk's load: up to the walk's wait
            self.lab.get_by_text("Polos de malha fechada").first.wait_for(timeout=WAIT_MS)
        except Exception:  # noqa: BLE001 - a design without poles: read what is there
            pass
        return self.lab_text()

    # -- the Medições tab -------------------------------------------------------------------
    def read_measure(self, where: str, key: str, label: str, t0: float, t1: float, shot: str) -> str | None:
        self.log(f"read '{label}' over {t0:g}-{t1:g} s")
        self.tab("Medições")
        for lab_, v in (("Janela: de t [s]", t0), ("até t [s] (0: agora)", t1)):
            box = self.row(lab_).locator("input").first
            box.click()
            box.press("Control+a")
            box.press_sequentially(pt_number(v))
            box.press("Tab")
        self.lab.get_by_role("button", name="Usar esta janela").first.click()
        head = f"Janela: de t = {pt_number(t0, 4)} s até t = {pt_number(t1, 4)} s"
        try:
            self.lab.get_by_text(head).first.wait_for(timeout=60_000)
        except Exception:  # noqa: BLE001
            self.problem(where, f"the Medições tab does not show '{head}' after 'Usar esta janela'", shot=shot)
            return None
        cell = self.lab.locator(f"[data-measure='{key}']").first
        try:
            cell.wait_for(timeout=30_000)
        except Exception:  # noqa: BLE001
            self.problem(where, f"the Medições tab has no line '{label}' ({key}) over {t0:g}-{t1:g} s", shot=shot)
            return None
        row_text = self.lab.locator("tr", has=self.lab.locator(f"[data-measure='{key}']")).first.inner_text()
        if label not in row_text:
            self.problem(where, f"the Medições line of {key} reads '{row_text.strip()}', not the page's label '{label}'")
        shown = cell.inner_text().strip()
        value = shown.split(" ")[0]
        if value in ("—", "", "-"):
            self.problem(where, f"'{label}' shows '{shown}' over {t0:g}-{t1:g} s", shot=shot)
            return None
        self.shown_unit = shown[len(value):].strip()
        return value

    # -- the worksheet's questions ----------------------------------------------------------
    def form(self, step: str, q: str):
        return self.page.locator(f"form.question[data-step='{step}'][data-question='{q}']")

    def submit(self, f) -> tuple[str, str]:
        """Press Verificar; the feedback's class (ok, no, invalid) and its message (without hint/attempt)."""
        f.evaluate("f => { const b = f.querySelector('.feedback'); b.className = 'feedback'; b.textContent = ''; }")
        f.get_by_role("button", name="Verificar").click()
        box = f.locator(".feedback.ok, .feedback.no, .feedback.invalid")
        box.wait_for(timeout=WAIT_MS)
        cls = box.get_attribute("class").split()[-1]
        msg = box.evaluate("b => Array.from(b.childNodes).filter(n => n.nodeType === 3).map(n => n.textContent).join(' ')")
        full = box.inner_text()
        if "$" in full or "\\" in full:  # an explanation or hint with its LaTeX not rendered
            self.problem(f"question {f.get_attribute('data-step')}/{f.get_attribute('data-question')}",
                         f"the feedback shows raw LaTeX: '{full.strip()}'")
        return cls, msg.strip()

    def answer_number(self, f, text: str) -> tuple[str, str]:
        box = f.locator("input[type=text]")
        box.scroll_into_view_if_needed()
        box.fill("")
        box.press_sequentially(text)
        return self.submit(f)


# ---------------------------------------------------------------------------------------------
# the walk
# ---------------------------------------------------------------------------------------------
def _walk_question(w: Walk, step: str, q, wrong_done: bool) -> bool:
    """Answer one question as a student; returns True once this worksheet's wrong answer was tried."""
    ws = w.ws
    cq = ws.questions[(step, q.id)]
    where = f"step {step}, question {q.id} ({q.kind})"
    f = w.form(step, q.id)
    f.scroll_into_view_if_needed()
    if cq.error:
        w.problem(where, f"the expected answer cannot be computed: {cq.error}")
        return wrong_done
    if q.kind == "text":  # written for the instructor, who grades it by hand: sent, and awaiting the grade
        box = f.locator("textarea")
        box.scroll_into_view_if_needed()
        box.fill("A massa real maior pede mais corrente; o controle integral corrige o resto (resposta da aluna).")
        f.get_by_role("button", name="Enviar").click()
        try:
            f.locator(".feedback.pending").wait_for(timeout=WAIT_MS)
            w.passed.append(f"{step}/{q.id}=<text, awaiting the instructor>")
        except Exception:  # noqa: BLE001 - reported with a screenshot, the walk goes on
            w.problem(where, "a written answer was not taken (no 'aguardando a correção do professor')",
                      shot=f"{ws.id}-{step}-{q.id}.png")
        return wrong_done
    if q.kind == "controller":  # the author's solution typed into the editor, as a student would submit it
        box = f.locator("textarea")
        box.scroll_into_view_if_needed()
        box.fill(q.solution_text())
        cls, msg = w.submit(f)
        if cls != "ok":
            w.problem(where, f"submitted the question's solution: {cls}: {msg}", shot=f"{ws.id}-{step}-{q.id}.png")
        else:
            w.passed.append(f"{step}/{q.id}=<law>")
        return wrong_done
    chosen = {}
    if q.own:  # the student chooses the setting: the middle of the author's range, made in the lab
        cfg = ws.config(step, values=w.values)
        for key, (lo, hi) in q.own.items():
            chosen[key] = float(f"{(lo + hi) / 2:.3g}")
            if not w.set_control(where, key, chosen[key], cfg):
                return wrong_done
    if q.kind == "measure":
        meas = ws.measurement(step, q.id, w.values, chosen)
        if meas is None:
            w.problem(where, "a measure question whose answer is not a measurement of a run")
            return wrong_done
        p = f.locator("p.readout")
        if not p.count():
            w.problem(where, "no 'leia no laboratório, na aba Medições' line beside the question")
            return wrong_done
        key = p.locator("strong[data-readout]").get_attribute("data-readout") or ""
        label = p.locator("strong[data-readout]").inner_text().strip()
        m = re.search(r"de t = (-?[\d,]+) s a t = (-?[\d,]+) s", p.inner_text())
        if not key or not m:
            w.problem(where, f"the page does not name a Medições line and window: '{p.inner_text()}'")
            return wrong_done
        t0, t1 = (float(x.replace(",", ".")) for x in m.groups())
        if not (_same(t0, meas["window"][0]) and _same(t1, meas["window"][1])):
            w.problem(where, f"the page's window {t0:g}-{t1:g} s is not the question's {meas['window']}")
        if not w.apply_settings(where, meas["wanted"]):
            return wrong_done
        w.reset_and_run_to(t1)
        shot = f"{ws.id}-{step}-{q.id}.png"
        value = w.read_measure(where, key, label, t0, t1, shot)
        if value is None:
            return wrong_done
        if not wrong_done and w.wrong_on == (step, q.id):
            _wrong_answer(w, f, where, step, q, float(value.replace(",", ".").replace("×10^", "e")))
            wrong_done = True
        cls, msg = w.answer_number(f, value)
        unit = getattr(w, "shown_unit", "")
        if cls != "ok":
            w.problem(where, f"typed '{value}' as read in Medições ({label} = {value} {unit}, {t0:g}-{t1:g} s; "
                      f"the question's unit: {q.unit or 'none'}): {cls}: {msg}", shot=shot)
            factor = UNIT_FACTORS.get((unit, q.unit))
            if factor:  # a student who sees the units differ converts: the measurement itself is right?
                conv = pt_number(float(value.replace(",", ".")) * factor, 4)
                cls, msg = w.answer_number(f, conv)
                w.problem(where, f"converted {value} {unit} to {conv} {q.unit} (the question's unit): {cls}: {msg}")
        else:
            w.passed.append(f"{step}/{q.id}={value}")
        return wrong_done
    # number and choice: the settings the answer names are made in the lab (a student looks there)
    specs = [q.answer] if q.answer is not None and not isinstance(q.answer, str) else []  # a fixed choice: no run
    if q.kind == "choice" and q.pick is not None:
        specs = [c.value for c in q.choices if c.value is not None]
    for spec in specs:
        if spec.set:
            w.apply_settings(where, ws.overrides(step, spec.set, w.values))
    # the student's own answer where the worksheet varies the plant or the question takes their setting
    expected = ws.expected(step, q.id, chosen, w.values) if (chosen or w.values) else cq.expected
    if q.kind == "choice":
        f.locator(f"input[type=radio][value='{expected}']").check()
        cls, msg = w.submit(f)
        if cls != "ok":
            w.problem(where, f"chose the expected option '{expected}': {cls}: {msg}", shot=f"{ws.id}-{step}-{q.id}.png")
        else:
            w.passed.append(f"{step}/{q.id}={expected}")
        return wrong_done
    if not wrong_done and w.wrong_on == (step, q.id):
        _wrong_answer(w, f, where, step, q, expected)
        wrong_done = True
    text = pt_number(expected)
    cls, msg = w.answer_number(f, text)
    if cls != "ok":
        w.problem(where, f"typed the expected {text}: {cls}: {msg}", shot=f"{ws.id}-{step}-{q.id}.png")
    else:
        w.passed.append(f"{step}/{q.id}={text}")
    return wrong_done


def _wrong_answer(w: Walk, f, where: str, step: str, q, expected: float) -> None:
    """This worksheet's one wrong answer: 37 % too high (or, at zero, a plain 1); its feedback must not
    carry a number that gives the expected value back."""
    ws = w.ws
    wrong = expected * 1.37 if expected else 1.0
    cls, msg = w.answer_number(f, pt_number(wrong, 4))
    prompt = f.locator(".prompt").inner_text()
    # the question's tolerance may be said (it is the question's, not the answer's); nothing else
    leaked = _numbers_in(re.sub(r"\((tolerância|tolerance): [^)]*\)", "", msg)) - _numbers_in(prompt)
    w.shot(f"{ws.id}-{step}-{q.id}-wrong.png")
    print(f"  wrong answer {pt_number(wrong, 4)} to {step}/{q.id}: {cls}: {msg!r}", flush=True)
    if cls != "no":
        w.problem(where, f"the wrong answer {pt_number(wrong, 4)} got '{cls}': {msg}")
    elif leaked:
        w.problem(where, f"the wrong answer's feedback '{msg}' carries numbers not in the prompt: "
                  f"{sorted(leaked)} (expected {expected:.6g} can be recomputed from it)",
                  shot=f"{ws.id}-{step}-{q.id}-wrong.png")
    else:
        w.passed.append(f"{step}/{q.id}: wrong answer feedback '{msg}'")


def _shows(text: str, v: float) -> bool:
    """Does ``text`` show the value ``v`` (to 4 or 3 significant digits, as the page or lab writes it)?"""
    nums = {float(n.replace(",", ".")) for n in re.findall(r"-?\d+(?:[.,]\d+)?(?:e-?\d+)?", text)
            if re.search(r"\d", n)}
    return any(math.isclose(abs(n), abs(v), rel_tol=6e-4) for n in nums)


def _shown_before(w: Walk, step) -> None:
    """Before a step's questions are answered, neither the step's text on the
    page nor its lab (controls, design panel) shows a value one of its questions asks for. The page is
    a failure; the lab is one unless the author marked the question "read it in the lab"."""
    ws = w.ws
    page_text = w.page.locator(f"section.step[data-step='{step.id}']").inner_text()
    w.tab("Controlador")
    lab_text = w.lab_text()
    needs_design = any("painel de projeto" in (q.prompt.get("pt") or "") for q in step.questions)
    design = w.design_text() if (needs_design or any("confer" in d for d in (step.do.get("pt") if step.do else []))) else ""
    concealed = any(getattr(q, "lab", None) == "conceal" for q in step.questions)
    if step.do and any("confer" in d for d in step.do.get("pt")) and "onferência" not in design and not concealed:
        w.problem(f"step {step.id}", "the step says to open the paper check ('conferência com a tese') but the"
                  " lab's Projeto tab has none", shot=f"{ws.id}-{step.id}-projeto.png")
    for q in step.questions:
        cq = ws.questions[(step.id, q.id)]
        v = cq.expected
        if q.kind == "choice" or not isinstance(v, float) or v == 0 or len(f"{abs(v):.4g}".strip("0.-")) < 3:
            continue  # a choice, zero, or a round number (200 Hz) that any text may hold
        prompt = q.prompt.get("pt") or ""
        if _shows(prompt, v):
            continue  # the prompt itself gives it (a printed value the question asks to confirm)
        others = page_text.replace(w.form(step.id, q.id).inner_text(), "")
        if _shows(others, v):
            w.problem(f"step {step.id}, question {q.id}", f"the step's text on the page shows the expected "
                      f"value {pt_number(v, 4)} before it is answered", shot=f"{ws.id}-{step.id}-shown.png")
        elif q.kind == "number" and getattr(q, "lab", None) != "read" and _shows(lab_text + " " + design, v) \
                and (getattr(q, "lab", None) == "conceal" or ("painel de projeto" not in prompt and "laboratório" not in prompt)):
            w.problem(f"step {step.id}, question {q.id}", f"the lab shows the expected value {pt_number(v, 4)} "
                      "(Controlador or Projeto tab) while the question asks to compute it",
                      shot=f"{ws.id}-{step.id}-lab-shows.png")


@pytest.mark.parametrize("ws_id", WORKSHEETS)
def test_student_walks_every_step(ws_id, browser, server, lib):
    ws = lib.get(ws_id)
    assert ws.path.stem == ws_id
    SHOTS.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    outside: list[str] = []
    ctx = loopback_context(browser, outside, width=1366, height=768)
    ctx.set_default_timeout(WAIT_MS)
    ctx.set_default_navigation_timeout(WAIT_MS)
    page = ctx.new_page()
    try:
        print(f"\n{time.strftime('%H:%M:%S')} {ws_id}: the worksheet page", flush=True)
        page.goto(f"{server.base}/worksheet/{ws_id}?lang=pt")
        page.locator("#student-name").fill(STUDENT)
        page.get_by_role("button", name="Salvar").click()
        page.locator("#name-value", has_text=STUDENT).wait_for()
        page.locator("#lab").element_handle().content_frame().wait_for_load_state()
        w = Walk(server, page, ws)
        from app.security import browser_of

        w.values = ws.values_for(browser_of({c["name"]: c["value"] for c in ctx.cookies(server.base)}))
        if ws.header.vary:
            shown = page.locator("#my-values").inner_text()
            for line in ws.values_text(w.values, "pt"):
                if line not in shown:
                    w.problem("worksheet", f"the page's 'Os seus valores' does not show '{line}': {shown!r}")
        wrong_done = False
        # the wrong answer goes to the first number question, else the first measure question
        qs = [(s_.id, q_) for s_ in ws.header.steps for q_ in s_.questions]
        pick = next((x for x in qs if x[1].kind == "number"), None) or next((x for x in qs if x[1].kind == "measure"), None)
        w.wrong_on = (pick[0], pick[1].id) if pick else None
        for step in ws.header.steps:
            t_step = time.monotonic()
            w._step = step.id
            st = w.open_step(step.id)
            want = ws.overrides(step.id, values=w.values)
            if st["preset"] != ws.preset or not all(_same(st["overrides"].get(k), v) for k, v in want.items()):
                w.problem(f"step {step.id}", f"the lab's session runs {st['preset']} {st['overrides']}, "
                          f"not the step's {ws.preset} {want}")
            cfg = ws.config(step.id, values=w.values)
            n_open = sum(w.check_open(step.id, k, cfg) for k in ws.open_controls(step.id))
            _shown_before(w, step)
            for q in step.questions:
                wrong_done = _walk_question(w, step.id, q, wrong_done)
            if step.do and any("confer" in d for d in step.do.get("pt")) and step.questions:
                # a concealed step shows its paper check once its questions are answered
                if "onferência" not in w.design_text():
                    w.problem(f"step {step.id}", "the step's questions are answered but the Projeto tab shows"
                              " no paper check ('conferência com a tese')", shot=f"{ws_id}-{step.id}-projeto-after.png")
            # the step as the student leaves it: the question, the lab beside it
            if step.questions:
                w.form(step.id, step.questions[-1].id).scroll_into_view_if_needed()
            w.shot(f"{ws_id}-{step.id}.png")
            print(f"  step {step.id}: {n_open}/{len(ws.open_controls(step.id))} open controls found, "
                  f"{len(step.questions)} questions, {time.monotonic() - t_step:.0f} s", flush=True)
        if not wrong_done:
            w.problem("worksheet", "no number or measure question to try a wrong answer on")
    finally:
        elapsed = time.monotonic() - started
        ctx.close()
    line = f"{ws_id}: {elapsed / 60:.1f} min ({elapsed:.0f} s), {len(ws.header.steps)} steps"
    print(f"\nTIME {line}", flush=True)
    with open(SHOTS / "times.txt", "a") as fh:
        fh.write(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}\n")
    print("passed:", "; ".join(w.passed), flush=True)
    assert outside == [], f"requests left the machine: {outside}"
    if w.problems:
        pytest.fail(f"{len(w.problems)} problem(s) on the walk of {ws_id}:\n" + "\n".join(w.problems), pytrace=False)
