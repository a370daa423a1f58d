// Instructor page: times in the instructor's own time zone, and the class view refreshed every 20 s
// without a reload (the page fetches itself and swaps its content; an open "every answer" stays open).
(function () {
  "use strict";
  const PERIOD_MS = 20000;
  function localTimes(root) {
    for (const el of root.querySelectorAll("time[datetime]")) {
      const d = new Date(el.getAttribute("datetime"));
      if (!isNaN(d)) el.textContent = d.toLocaleString(document.documentElement.lang || "pt-BR");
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
      const stamp = fresh.querySelector("#refreshed");
      if (stamp) stamp.dataset.at = new Date().toLocaleTimeString(document.documentElement.lang || "pt-BR");
    } catch (e) { /* the next period tries again */ }
  }
  localTimes(document);
  // the class page refreshes; not the login, a grading form, nor the class list's pages (a file being chosen)
  if (!document.querySelector("form.login, form.hand-grade-form, .no-refresh")) setInterval(refresh, PERIOD_MS);
  // a form that undoes something (a code reissued: the old one stops working) asks first
  document.addEventListener("submit", (ev) => {
    const f = ev.target;
    if (f instanceof HTMLFormElement && f.dataset.confirm && !window.confirm(f.dataset.confirm)) ev.preventDefault();
  });
})();
