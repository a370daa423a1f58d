// One session per browser tab (app/routes/pages.py puts this first in the lab page's head, before viser connects).
// The session id is in the URL (a reload keeps it); a URL copied into another tab, a bookmark or a link shared
// with a neighbour would open the same session, and two students would steer one sphere. A tab remembers the
// sessions it opened in its sessionStorage (per tab, kept over a reload): /lab/<preset> and a worksheet step hand
// a new session over with the marker #new; a session id this tab did not open starts a new session of the same
// preset. Without sessionStorage (blocked) the tab keeps the URL's session.
(function () {
  var m = location.pathname.match(/^\/lab\/([^\/]+)\/([^\/]+)\/?$/);
  if (!m) return;
  var key = "maglev-lab-sessions", own;
  try { own = JSON.parse(sessionStorage.getItem(key) || "[]"); } catch (e) { return; }
  if (location.hash === "#new") {
    own.push(m[2]);
    try { sessionStorage.setItem(key, JSON.stringify(own.slice(-50))); } catch (e) { return; }
    history.replaceState(null, "", location.pathname + location.search);
  } else if (own.indexOf(m[2]) < 0) {
    location.replace("/lab/" + m[1] + location.search);
  }
})();
