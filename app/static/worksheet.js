// Worksheet page: the student (name, personal code, "Sair", the idle log-out of a shared computer), answers
// checked by the server, hints on request, and the live lab iframe switched to a step's settings. No external code.
(function () {
  "use strict";
  const body = document.body;
  const wsId = body.dataset.worksheet;
  const lang = body.dataset.lang || "pt";
  const S = JSON.parse(body.dataset.strings || "{}");
  const lab = document.getElementById("lab");
  const labStep = document.getElementById("lab-step");

  // -- the student: the name (the server's record), the personal code, "Já tenho um código", "Sair" ---------
  // Nothing of the student is kept in the browser's storage: on a shared computer the next person must find
  // none of it (an older version kept the name in localStorage: removed here).
  try { localStorage.removeItem("maglev.student.name"); } catch (e) { /* storage blocked */ }
  const studentBox = document.getElementById("student");
  const mode = studentBox.dataset.mode || "open";
  const form = document.getElementById("name-form");  // none in roster mode: the class list names the students
  const input = document.getElementById("student-name");
  const show = document.getElementById("name-show");
  const value = document.getElementById("name-value");
  const nameError = document.getElementById("name-error");
  const change = document.getElementById("name-change");
  const codeShow = document.getElementById("code-show");
  const codeValue = document.getElementById("code-value");
  const codeMissing = document.getElementById("code-missing");
  const codeEntry = document.getElementById("code-entry");
  const codeForm = document.getElementById("code-form");
  const codeInput = document.getElementById("code-input");
  const codeError = document.getElementById("code-error");
  const logoutForm = document.getElementById("logout-form");
  const dialog = document.getElementById("logout-dialog");
  let known = studentBox.dataset.known === "1";
  function name() { return known ? value.textContent : ""; }
  function setKnown(n, code) {
    known = !!n;
    value.textContent = n || "";
    show.hidden = !known;
    if (codeShow) codeShow.hidden = !known;  // no personal codes in an LMS class (mode "lti")
    codeEntry.hidden = known;
    if (form) form.hidden = known;
    if (code !== undefined && codeValue) {
      codeValue.textContent = code || "";
      codeMissing.hidden = !!code;
      document.getElementById("logout-code").textContent = code || "";
    }
  }
  function detailText(data, r) {
    const d = data.detail;
    return Array.isArray(d) ? d.map((x) => String(x.msg || "").replace(/^.*?Value error, /, "")).join("; ")
                            : (d || r.statusText);
  }
  if (form) {
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      const n = input.value.trim();
      if (!n) return;
      const r = await fetch("/api/student", {method: "POST", headers: {"Content-Type": "application/json"},
                                             body: JSON.stringify({name: n}), credentials: "same-origin"});
      const data = await r.json().catch(() => ({}));
      nameError.hidden = r.ok;
      // the spelling the server stored (spaces and invisible characters cleaned): the one sent with answers
      if (r.ok) { setKnown(data.name || n, data.code || ""); return; }
      // refused (a control character; a record with answers keeps its name): the reason, and what was typed
      // stays to be fixed; "Sair" stays in reach
      nameError.textContent = detailText(data, r);
      if (r.status === 409 && known) show.hidden = false;
      input.focus();
    });
    if (change) change.addEventListener("click", () => {
      input.value = name(); form.hidden = false; show.hidden = true; input.focus();
    });
  }
  // "Já tenho um código": that record's id comes into this browser; the page opens again as theirs (what was
  // typed into the questions meanwhile is put back)
  const TYPED = "maglev.typed." + wsId;
  if (codeForm) codeForm.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const code = codeInput.value.trim();
    if (!code) { codeInput.focus(); return; }
    const r = await fetch("/api/student/code", {method: "POST", headers: {"Content-Type": "application/json"},
                                                body: JSON.stringify({code: code, lang: lang}), credentials: "same-origin"});
    const data = await r.json().catch(() => ({}));
    if (!r.ok) {
      codeError.hidden = false; codeError.textContent = detailText(data, r); codeInput.focus(); return;
    }
    const typed = {};
    document.querySelectorAll("form.question").forEach((f) => {
      const a = answerOf(f);
      if (a) typed[f.dataset.step + "/" + f.dataset.question] = a;
    });
    try { sessionStorage.setItem(TYPED, JSON.stringify(typed)); } catch (e) { /* storage blocked */ }
    location.reload();
  });
  if (mode === "roster" && !known && codeInput) codeInput.focus();
  // "Sair": a warning that the code is needed to come back, then the server forgets this browser's student
  function logout(why) {
    try { sessionStorage.clear(); } catch (e) { /* storage blocked */ }
    logoutForm.elements.why.value = why || "";
    logoutForm.submit();
  }
  document.getElementById("logout-btn").addEventListener("click", () => {
    if (!codeValue) { logout(""); return; }  // an LMS class: the way back is the LMS's activity, no code to warn of
    const code = codeValue.textContent.trim();
    document.getElementById("logout-warn").hidden = !code;
    document.getElementById("logout-nocode").hidden = !!code;
    if (dialog.showModal) dialog.showModal(); else logout("");
  });
  document.getElementById("logout-no").addEventListener("click", () => dialog.close());
  document.getElementById("logout-yes").addEventListener("click", () => logout(""));
  // after "Sair" the address says so once (?saiu=): the note is on the page; a reload does not repeat it
  if (/[?&]saiu=/.test(location.search)) {
    const q = new URLSearchParams(location.search); q.delete("saiu");
    history.replaceState(null, "", location.pathname + (q.toString() ? "?" + q : "") + location.hash);
  }
  // a page brought back by the browser's Back button after "Sair" is asked for again (it may be the previous
  // student's)
  window.addEventListener("pageshow", (ev) => { if (ev.persisted) location.reload(); });

  // -- a shared computer (MAGLEV_SHARED_IDLE_MINUTES): log out after the idle time, and say so first ----------
  const idle = Number(body.dataset.idle || 0) * 1000;
  if (idle > 0) {
    const ping = Math.max(1000, Number(body.dataset.ping || 60) * 1000);
    const warnBefore = Math.min(60000, idle / 4);
    const warn = document.getElementById("idle-warn");
    const warnText = document.getElementById("idle-text");
    let last = Date.now(), pinged = Date.now();
    const active = () => {
      last = Date.now();
      warn.hidden = true;
      if (known && Date.now() - pinged >= ping) {  // the server's stamp of activity (it forgets a stale one)
        pinged = Date.now();
        fetch("/api/student/alive?lang=" + lang, {method: "POST", credentials: "same-origin"})
          .then((r) => { if (r.status === 401) logout("idle"); }).catch(() => {});
      }
    };
    const EVENTS = ["pointerdown", "pointermove", "keydown", "wheel", "touchstart", "scroll", "input"];
    const listen = (doc) => EVENTS.forEach((e) => doc.addEventListener(e, active, {capture: true, passive: true}));
    listen(document);
    const listenLab = () => { try { listen(lab.contentWindow.document); } catch (e) { /* not the lab's page yet */ } };
    lab.addEventListener("load", listenLab);  // input in the lab counts too (same origin)
    listenLab();
    document.getElementById("idle-stay").addEventListener("click", active);
    setInterval(() => {
      if (!known) { last = Date.now(); return; }  // nobody's record on this page yet: nothing to protect
      const quiet = Date.now() - last;
      if (quiet >= idle) { logout("idle"); return; }
      if (quiet >= idle - warnBefore) {
        warn.hidden = false;
        warnText.textContent = S.idle_warn.replace("{s}", String(Math.ceil((idle - quiet) / 1000)));
      }
    }, 1000);
  }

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
    // storage is denied inside an LMS's iframe when the browser blocks third-party data (Chrome's incognito,
    // Safari): an uncaught error here stopped the rest of the page (no answer could be checked)
    try { localStorage.setItem("maglev.lab.wide", on ? "1" : ""); } catch (e) { /* storage blocked */ }
  }
  wide.addEventListener("click", () => setWide(!body.classList.contains("lab-wide")));
  let wideKept = false;
  try { wideKept = localStorage.getItem("maglev.lab.wide") === "1"; } catch (e) { /* storage blocked */ }
  setWide(wideKept);
  const first = body.dataset.firstStep;
  document.querySelectorAll("section.step").forEach((s) => s.classList.toggle("current", s.dataset.step === first));

  // -- questions ----------------------------------------------------------------------------
  function formOf(step, q) {
    return document.querySelector(`form.question[data-step="${CSS.escape(step)}"][data-question="${CSS.escape(q)}"]`);
  }
  // "3 tentativas" before the first try, "restam 2 de 3" after (the server's words: app/routes/worksheets.py tries_text)
  function triesText(allowed, used) {
    if (used <= 0) return (allowed === 1 ? S.tries_1 : S.tries_n).replace("{n}", allowed);
    const left = Math.max(allowed - used, 0);
    if (left === 0) return S.tries_none.replaceAll("{n}", allowed);
    return (left === 1 ? S.tries_left_1 : S.tries_left).replace("{left}", left).replace("{n}", allowed);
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
    if (fb.correct && fb.points_text) box.appendChild(document.createTextNode(" " + fb.points_text));  // the points given
    if (fb.hint && !fb.correct) {
      const h = document.createElement("div"); h.className = "auto-hint";
      h.innerHTML = S.icons.hint + " ";  // our own SVG (S comes from the server)
      if (fb.hint_html) h.insertAdjacentHTML("beforeend", fb.hint_html); else h.appendChild(document.createTextNode(fb.hint));  // server-rendered
      box.appendChild(h);
    }
    if (fb.explain && fb.correct) {
      const e = document.createElement("div"); e.className = "explain";
      if (fb.explain_html) e.innerHTML = fb.explain_html; else e.textContent = fb.explain;  // server-rendered
      box.appendChild(e);
    }
    const tries = f.querySelector(".q-attempts");
    if (attempt && tries) tries.textContent = triesText(Number(tries.dataset.allowed), attempt);
    if (attempt) {
      const a = document.createElement("small"); a.className = "attempts";
      a.textContent = " (" + (attempt === 1 ? S.attempt1 : S.attempts.replace("{n}", attempt)) + ")";
      box.appendChild(a);
    }
    if (late) {  // after the worksheet's due: stored, and marked
      const l = document.createElement("div"); l.className = "late-mark"; l.innerHTML = S.icons.late + " ";
      l.appendChild(document.createTextNode(S.late));
      box.appendChild(l);
    }
    if (stored === "queued") {  // checked, fsynced on the server; the database takes it when it is back
      const q = document.createElement("div"); q.className = "queued"; q.innerHTML = S.icons.queued + " ";
      q.appendChild(document.createTextNode(S.queued));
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
      if (mode === "lti" && !known) { box.className = "feedback invalid"; box.textContent = S.lti_lead; return; }
      if (mode === "roster" && !known) {
        box.className = "feedback invalid"; box.textContent = S.need_code; codeInput.focus(); return;
      }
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
        const tries = f.querySelector(".q-attempts");
        if (r.status === 409 && tries && data.attempts_allowed) tries.textContent = triesText(data.attempts_allowed, data.attempts_allowed);
        const worth = f.querySelector(".q-worth");
        if (r.status === 409 && worth && data.attempts_allowed) worth.remove();  // no try left: worth nothing more
        box.className = "feedback invalid";
        const d = data.detail;
        box.textContent = Array.isArray(d) ? d.map((x) => (x.loc || []).slice(-1)[0] + ": " + x.msg).join("; ")
                                           : (d || r.statusText);
        return;
      }
      if (data.stored === "not_read" || data.stored === "not_checked") {  // not a try: nothing stored
        showFeedback(f, data.feedback, null, data.stored, false);
        return;
      }
      studentBox.dataset.locked = "1";  // the record has an answer now: its name is fixed
      if (change) change.hidden = true;
      const mine = f.querySelector(".mine");
      if (mine) mine.textContent = "";  // the server's earlier state (a grade of an older text) is superseded
      showFeedback(f, data.feedback, data.attempt, data.stored, data.late);
      const worth = f.querySelector(".q-worth");  // what a right answer earns at the next try (server's text)
      if (worth && (data.feedback.correct || !data.worth)) worth.remove();
      else if (worth) worth.textContent = data.worth;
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
      p.innerHTML = S.icons.hint + " " + (d.html || "");  // our icon; the hint rendered (escaped Markdown + MathML) by the server
      hints.appendChild(p);
      hb.dataset.n = String(n);
      if (n >= max) hb.disabled = true;
    });
  });

  // -- the student's earlier answers (their own only: the server keys them by the student cookie)
  fetch("/api/worksheets/" + encodeURIComponent(wsId) + "/answers", {credentials: "same-origin"})
    .then((r) => r.ok ? r.json() : {answers: []})
    .then((d) => {
      // the name when the page could not read it (the database was away as it was made)
      if (d.student && d.student.name && !known && mode === "open") setKnown(d.student.name);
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
      restoreTyped();
    }, restoreTyped);
  // what was typed into the questions before the code was entered, put back where nothing was answered
  function restoreTyped() {
    let typed = null;
    try { typed = JSON.parse(sessionStorage.getItem(TYPED) || "null"); sessionStorage.removeItem(TYPED); } catch (e) { return; }
    if (!typed) return;
    Object.entries(typed).forEach(([k, v]) => {
      const i = k.indexOf("/");
      const f = formOf(k.slice(0, i), k.slice(i + 1));
      if (!f) return;
      if (f.dataset.kind === "choice") {
        if (f.querySelector("input[type=radio]:checked")) return;
        const c = f.querySelector(`input[type=radio][value="${CSS.escape(v)}"]`);
        if (c) c.checked = true;
        return;
      }
      const el = f.querySelector("textarea, input[type=text]");
      if (el && !el.value.trim()) el.value = v;
    });
  }
})();

// -- phones and narrow windows: "Texto" / "Laboratório" tabs (worksheet.css shows them below
// 900 px). Each tab keeps its place: the text its scroll position (also over a reload of this tab), the lab its
// session and its panel (the iframe stays loaded, only hidden). "Abrir esta etapa no laboratório" goes to the lab.
(function () {
  "use strict";
  const body = document.body;
  const bar = document.querySelector("nav.ws-tabs");
  if (!bar) return;
  const narrow = window.matchMedia("(max-width: 900px)");
  const KEY = "maglev.tab." + (body.dataset.worksheet || "");
  let textY = 0;
  let current = "text";
  function save() {
    try { sessionStorage.setItem(KEY, JSON.stringify({tab: current, y: textY})); } catch (e) { /* storage blocked */ }
  }
  function show(tab, keep) {
    if (tab === current && !keep) return;
    if (current === "text" && narrow.matches) textY = window.scrollY;
    current = tab;
    body.classList.toggle("tab-lab", tab === "lab");
    bar.querySelectorAll("button[data-tab]").forEach((b) => b.setAttribute("aria-selected", b.dataset.tab === tab ? "true" : "false"));
    if (tab === "text") window.scrollTo(0, textY);
    save();
  }
  bar.querySelectorAll("button[data-tab]").forEach((b) => b.addEventListener("click", () => show(b.dataset.tab)));
  // on a phone a step's "open in the lab" is the way to the lab: the tab follows (after the page's own handler)
  document.querySelectorAll("button.to-lab").forEach((b) => b.addEventListener("click", () => { if (narrow.matches) show("lab"); }));
  window.addEventListener("scroll", () => { if (current === "text" && narrow.matches) textY = window.scrollY; }, {passive: true});
  window.addEventListener("pagehide", save);
  let kept = null;
  try { kept = JSON.parse(sessionStorage.getItem(KEY) || "null"); } catch (e) { /* storage blocked */ }
  bar.hidden = false;
  body.classList.add("tabs");
  if (kept && typeof kept.y === "number") textY = kept.y;
  if (kept && kept.tab === "lab" && narrow.matches) show("lab", true);
  else if (textY && narrow.matches) window.scrollTo(0, textY);
})();
