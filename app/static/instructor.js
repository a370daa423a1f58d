// Instructor page: times in the instructor's own time zone (the Portuguese CSV's too: its links carry the
// browser's zone), the class view refreshed every 20 s without a reload (the page fetches itself and swaps
// its content; an open "every answer" stays open), and the grading form's shortcuts: Ctrl+Enter saves and
// goes to the next answer waiting, Ctrl+Shift+Enter skips to it without saving.
(function () {
  "use strict";
  const PERIOD_MS = 20000;
  function localTimes(root) {
    for (const el of root.querySelectorAll("time[datetime]")) {
      const d = new Date(el.getAttribute("datetime"));
      if (!isNaN(d)) el.textContent = d.toLocaleString(document.documentElement.lang || "pt-BR");
    }
  }
  function zoneLinks(root) {
    let zone = "";
    try { zone = Intl.DateTimeFormat().resolvedOptions().timeZone || ""; } catch (e) { /* the server's default */ }
    if (!zone) return;
    for (const a of root.querySelectorAll("a[href^='/api/instructor/grades.csv?lang=pt']")) {
      const u = new URL(a.getAttribute("href"), location.href);
      u.searchParams.set("tz", zone);
      a.setAttribute("href", u.pathname + u.search);
    }
  }
  async function refresh() {
    if (document.hidden) return;
    try {
      const r = await fetch(location.href, {credentials: "same-origin", cache: "no-store"});
      if (!r.ok) return;
      const doc = new DOMParser().parseFromString(await r.text(), "text/html");
      const fresh = doc.querySelector("main");
      const main = document.querySelector("main");
      if (!fresh || !main) return;
      const open = new Set([...main.querySelectorAll("section.sheet details[open]")]
        .map((d) => d.closest("section").dataset.worksheet));
      main.replaceWith(fresh);
      for (const sec of fresh.querySelectorAll("section.sheet")) {
        if (open.has(sec.dataset.worksheet)) sec.querySelector("details").open = true;
      }
      localTimes(fresh);
      zoneLinks(fresh);
      const stamp = fresh.querySelector("#refreshed");
      if (stamp) stamp.dataset.at = new Date().toLocaleTimeString(document.documentElement.lang || "pt-BR");
    } catch (e) { /* the next period tries again */ }
  }
  localTimes(document);
  zoneLinks(document);
  const gradeForm = document.querySelector("form.hand-grade-form");
  if (gradeForm) {
    const points = gradeForm.querySelector("input[name=points]");  // ready to type the grade
    if (points && (!document.activeElement || document.activeElement === document.body)) points.focus();
    document.addEventListener("keydown", (ev) => {
      if (ev.key !== "Enter" || !(ev.ctrlKey || ev.metaKey)) return;
      ev.preventDefault();
      if (ev.shiftKey) {
        const skip = document.getElementById("skip-next");
        if (skip) location.href = skip.href;
        return;
      }
      const next = gradeForm.querySelector("button[name=then][value=next]");
      if (gradeForm.reportValidity()) gradeForm.requestSubmit(next || undefined);
    });
  }
  // the class page refreshes; not the login, a grading form, nor the class list's pages (a file being chosen)
  if (!document.querySelector("form.login, form.hand-grade-form, .no-refresh")) setInterval(refresh, PERIOD_MS);
  // a form that undoes something (a code reissued: the old one stops working) asks first
  document.addEventListener("submit", (ev) => {
    const f = ev.target;
    if (f instanceof HTMLFormElement && f.dataset.confirm && !window.confirm(f.dataset.confirm)) ev.preventDefault();
  });
})();
