"""The readout above the tabs: status, t, x, x_ref (and i, v, u where the step does not ask for them),
and the notes of a lab slowed by its CPU budget, restarted, or drawn by a browser that lags.

:func:`readout_text` reads a session (a :class:`app.live.session.LabSession`, no viser) and returns the text.
"""

from __future__ import annotations

import time

from app.live.i18n import t
from app.live.panels.context import fmt
from maglev.controls import format_number

RESTART_NOTICE = 120.0  # [s] a session that replaced one lost with its lab process says so this long
_COLORS = {"tracking": "green", "open_loop": "gray", "off_reference": "orange", "saturated": "orange",
           "on_coil": "orange", "fell": "red", "diverged": "red", "law_stopped": "red"}


def readout_text(ses, lang: str, slow: float | None = None, frame_rate: float | None = None) -> str:
    """``slow``: the frames/s a lagging browser draws (None: it keeps up); ``frame_rate``: the full rate."""
    L = lambda key, **f: t(key, lang, **f)  # noqa: E731
    r = ses.readout()
    st = ses.status
    if getattr(ses, "ended", False) and not ses.running:  # a step's run length reached: Rodar starts again
        paused = L("run_ended", s=fmt(ses.run_length, lang=lang))
    else:
        paused = L("idle_paused" if ses.idle_paused else "paused")
    word = L(st) if ses.running or st in ("diverged", "law_stopped") else f"{L(st)} · {paused}"
    color = _COLORS.get(st, "gray")
    x = r.get("x")
    xr = r.get("x_ref")
    xs = fmt(x * 1e3 if x is not None else None, lang=lang) + " mm"
    xrs = fmt(xr * 1e3 if xr is not None else None, lang=lang) + " mm"
    if st == "open_loop" or (st in ("on_coil", "fell") and getattr(ses.cfg.inner, "open_loop_x_e", None) is not None
                             and ses.cfg.architecture == "cascade"):
        xrs = L("no_reference")  # the open loop holds a voltage: the x_ref column is not a reference
    text = (f"{L('status')}: <b style='color:{color}' data-status='{st}'>{word}</b>  \n"
            f"t = {fmt(ses.sim.time, 5, lang=lang)} s · x = {xs} · x_ref = {xrs}")
    if not ses.conceal_design:  # at rest i, v and u are the equilibrium values questions ask to compute
        text += (f"  \ni = {fmt(r.get('i'), lang=lang)} A · v = {fmt(r.get('v'), lang=lang)} V"
                 f" · u = {fmt(r.get('u'), lang=lang)}")
    if ses.cpu_limited and ses.running:
        text += f"  \n<span data-cpu-limited='1'>{L('cpu_limited', pct=f'{ses.speed:.0%}')}</span>"
    if ses.restarted is not None and time.monotonic() - ses.restarted < RESTART_NOTICE:
        text += f"  \n<span data-restarted='1'>{L('restarted')}</span>"
    if slow is not None and ses.running:
        rate = format_number(round(slow), lang)
        text += (f"  \n<span data-slow-client='{slow:.1f}'>"
                 f"{L('slow_client', rate=rate, full=format_number(frame_rate, lang))}</span>")
    return text
