// Worksheet page: the student's name (once, in localStorage), answers checked by the server,
// hints on request, and the live lab iframe switched to a step's settings. No external code.
(function () {
  "use strict";
  const body = document.body;
  const wsId = body.dataset.worksheet;
  const lang = body.dataset.lang || "pt";
  const S = JSON.parse(body.dataset.strings || "{}");
  const NAME_KEY = "maglev.student.name";
  const lab = document.getElementById("lab");
  const labStep = document.getElementById("lab-step");

  // -- the student's name ---------------------------------------------------------------
  const form = document.getElementById("name-form");
  const input = document.getElementById("student-name");
  const show = document.getElementById("name-show");
  const value = document.getElementById("name-value");
  const nameError = document.getElementById("name-error");
  function name() { return localStorage.getItem(NAME_KEY) || ""; }
  function showName() {
    const n = name();
    form.hidden = !!n;
    show.hidden = !n;
    value.textContent = n;
    if (!n) input.focus();
  }
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const n = input.value.trim();
    if (!n) return;
    const r = await fetch("/api/student", {method: "POST", headers: {"Content-Type": "application/json"},
                                           body: JSON.stringify({name: n}), credentials: "same-origin"});
    const data = await r.json().catch(() => ({}));
    nameError.hidden = r.ok;
    // the spelling the server stored (spaces and invisible characters cleaned): the one sent with answers
    if (r.ok) { localStorage.setItem(NAME_KEY, data.name || n); showName(); return; }
    // refused (a control or direction character): the server's reason; what was typed stays to be fixed
    const d = data.detail;
    nameError.textContent = Array.isArray(d) ? d.map((x) => String(x.msg || "").replace(/^.*?Value error, /, "")).join("; ")
                                             : (d || r.statusText);
    input.focus();
  });
  document.getElementById("name-change").addEventListener("click", () => {
    input.value = name(); form.hidden = false; show.hidden = true; input.focus();
  });
  showName();

  // -- the lab beside the text --------------------------------------------------------------
  function labSession() {
    try {  // same origin: the redirect's final address /lab/<preset>/<sid>
      const p = lab.contentWindow.location.pathname.split("/").filter(Boolean);
      return p.length === 3 && p[0] === "lab" ? p[2] : null;
    } catch (e) { return null; }
  }
  function openStep(step) {
    lab.src = "/worksheet/" + encodeURIComponent(wsId) + "/lab?step=" + encodeURIComponent(step) + "&lang=" + lang;
    const h = document.querySelector(`section.step[data-step="${CSS.escape(step)}"] h2`);
    labStep.textContent = h ? h.textContent.trim() : step;
    document.querySelectorAll("section.step").forEach((s) => s.classList.toggle("current", s.dataset.step === step));
  }
  document.querySelectorAll("button.to-lab").forEach((b) => b.addEventListener("click", () => openStep(b.dataset.step)));
  const wide = document.getElementById("lab-wide");
  function setWide(on) {
    body.classList.toggle("lab-wide", on);
    wide.setAttribute("aria-pressed", on ? "true" : "false");
    localStorage.setItem("maglev.lab.wide", on ? "1" : "");
  }
  wide.addEventListener("click", () => setWide(!body.classList.contains("lab-wide")));
  setWide(localStorage.getItem("maglev.lab.wide") === "1");
  const first = body.dataset.firstStep;
  document.querySelectorAll("section.step").forEach((s) => s.classList.toggle("current", s.dataset.step === first));

  // -- questions ----------------------------------------------------------------------------
  function formOf(step, q) {
    return document.querySelector(`form.question[data-step="${CSS.escape(step)}"][data-question="${CSS.escape(q)}"]`);
  }
  function showFeedback(f, fb, attempt, stored, late) {
    const box = f.querySelector(".feedback");
    box.className = "feedback " + (fb.correct ? "ok" : (fb.valid === false ? "invalid" : "no"));
    box.textContent = "";
    const pending = f.dataset.kind === "text";  // graded by hand: neither right nor wrong here
    if (pending) box.className = "feedback pending";
    const head = document.createElement("strong");
    head.textContent = pending ? "✎ " : (fb.correct ? "✔ " : "✘ ");
    box.appendChild(head);
    box.appendChild(document.createTextNode(fb.message || ""));
    if (fb.hint && !fb.correct) {
      const h = document.createElement("div"); h.className = "auto-hint";
      if (fb.hint_html) h.innerHTML = "💡 " + fb.hint_html; else h.textContent = "💡 " + fb.hint;  // server-rendered
      box.appendChild(h);
    }
    if (fb.explain && fb.correct) {
      const e = document.createElement("div"); e.className = "explain";
      if (fb.explain_html) e.innerHTML = fb.explain_html; else e.textContent = fb.explain;  // server-rendered
      box.appendChild(e);
    }
    if (attempt) {
      const a = document.createElement("small"); a.className = "attempts";
      a.textContent = " (" + (attempt === 1 ? S.attempt1 : S.attempts.replace("{n}", attempt)) + ")";
      box.appendChild(a);
    }
    if (late) {  // after the worksheet's due: stored, and marked
      const l = document.createElement("div"); l.className = "late-mark"; l.textContent = "⏰ " + S.late;
      box.appendChild(l);
    }
    if (stored === "queued") {  // checked, fsynced on the server; the database takes it when it is back
      const q = document.createElement("div"); q.className = "queued"; q.textContent = "⏳ " + S.queued;
      box.appendChild(q);
    }
    f.classList.toggle("done", !!fb.correct);
    if (fb.correct) revealReproduction(f.dataset.step);
  }
  // a step's table from the source holds its answers: fetched once every question of the step is right
  async function revealReproduction(step) {
    const box = document.querySelector(`details.repro-box[data-later="1"][data-step="${CSS.escape(step)}"]`);
    if (!box || box.dataset.shown) return;
    const forms = document.querySelectorAll(`form.question[data-step="${CSS.escape(step)}"]`);
    if (![...forms].every((x) => x.classList.contains("done"))) return;
    box.dataset.shown = "1";
    const r = await fetch(`/api/worksheets/${encodeURIComponent(wsId)}/reproduction?step=${encodeURIComponent(step)}`
                          + `&lang=${lang}`, {credentials: "same-origin"});
    if (!r.ok) { delete box.dataset.shown; return; }
    const d = await r.json();
    box.querySelector(".repro-body").innerHTML = d.html;  // rendered (escaped) by the server
    box.open = true;
  }
  function answerOf(f) {
    if (f.dataset.kind === "choice") {
      const c = f.querySelector("input[type=radio]:checked");
      return c ? c.value : "";
    }
    if (f.dataset.kind === "controller" || f.dataset.kind === "text") return f.querySelector("textarea").value;
    return f.querySelector("input[type=text]").value.trim();
  }
  document.querySelectorAll("form.question").forEach((f) => {
    f.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const box = f.querySelector(".feedback");
      if (!name()) { box.className = "feedback invalid"; box.textContent = S.need_name; input.focus(); return; }
      const answer = answerOf(f);
      if (!answer) return;
      box.className = "feedback"; box.textContent = S.sent;
      const r = await fetch("/api/worksheets/" + encodeURIComponent(wsId) + "/answers", {
        method: "POST", headers: {"Content-Type": "application/json"}, credentials: "same-origin",
        body: JSON.stringify({step: f.dataset.step, question: f.dataset.question, answer: answer, name: name(),
                              session: labSession(), lang: lang})});
      const data = await r.json().catch(() => ({}));
      if (!r.ok) {
        box.className = "feedback invalid";
        const d = data.detail;
        box.textContent = Array.isArray(d) ? d.map((x) => (x.loc || []).slice(-1)[0] + ": " + x.msg).join("; ")
                                           : (d || r.statusText);
        return;
      }
      const mine = f.querySelector(".mine");
      if (mine) mine.textContent = "";  // the server's earlier state (a grade of an older text) is superseded
      showFeedback(f, data.feedback, data.attempt, data.stored, data.late);
    });
    const hb = f.querySelector(".hint-btn");
    if (hb) hb.addEventListener("click", async () => {
      const n = Number(hb.dataset.n) + 1, max = Number(hb.dataset.max);
      const hints = f.querySelector(".hints");
      if (n > max) { hb.disabled = true; return; }
      const r = await fetch(`/api/worksheets/${encodeURIComponent(wsId)}/hint?step=${encodeURIComponent(f.dataset.step)}`
                            + `&question=${encodeURIComponent(f.dataset.question)}&n=${n}&lang=${lang}`);
      if (!r.ok) return;
      const d = await r.json();
      const p = document.createElement("p"); p.className = "hint";
      p.innerHTML = "💡 " + (d.html || "");  // rendered (escaped Markdown + MathML) by the server
      hints.appendChild(p);
      hb.dataset.n = String(n);
      if (n >= max) hb.disabled = true;
    });
  });

  // -- the student's earlier answers (their own only: the server keys them by the student cookie)
  fetch("/api/worksheets/" + encodeURIComponent(wsId) + "/answers", {credentials: "same-origin"})
    .then((r) => r.ok ? r.json() : {answers: []})
    .then((d) => {
      if (d.student && d.student.name && !name()) { localStorage.setItem(NAME_KEY, d.student.name); showName(); }
      const last = {};
      (d.answers || []).forEach((a) => { last[a.step + "/" + a.question] = a; });
      Object.values(last).forEach((a) => {
        const f = formOf(a.step, a.question);
        if (!f) return;
        if (f.dataset.kind === "choice") {
          const c = f.querySelector(`input[type=radio][value="${CSS.escape(a.answer)}"]`);
          if (c) c.checked = true;
        } else if (f.dataset.kind === "controller" || f.dataset.kind === "text") {
          f.querySelector("textarea").value = a.answer;
        } else {
          f.querySelector("input[type=text]").value = a.answer;
        }
        // a text question's grade (or its waiting) and a late mark are on the page already (server-rendered)
        if (f.dataset.kind === "text" && f.querySelector(".mine").childElementCount) return;
        showFeedback(f, a, a.attempt, a.stored, a.late && !f.querySelector(".mine .late-mark"));
      });
    });
})();
