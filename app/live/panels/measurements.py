"""The Medições tab: the eq. 80 powers, peaks, means, frequencies, step figures and contacts over a window
the student sees and sets (default: since the last change or reset).

:func:`measurements_markdown` (a ``LabSession.measurements()`` dict to the tab's text) needs no viser.
"""

from __future__ import annotations

import random
import time

from app.live.i18n import t
from app.live.panels.context import ViewContext
from app.live.viser_compat import set_markdown
from maglev.controls import format_number

# the Measurements tab is recomputed every 2 s: 1.5-3.5 ms of CPU over a 10 s window (measured with
# LabSession.measurements on pabst-pid), so 60 students cost ~0.1 core instead of ~0.2 at 1 Hz
MEASURE_PERIOD = 2.0  # [s] the Medições panel's refresh while the student uses the lab
MEASURE_IDLE_PERIOD = 15.0  # [s] ... and while nobody touched it for MEASURE_ACTIVE seconds
MEASURE_ACTIVE = 120.0


def measurements_markdown(m: dict, lang: str) -> str:
    """The Medições tab's text for one ``LabSession.measurements()`` dict (not changed): the window, then
    a table of every measurement, each value in a span the worksheet's checks find by its key."""
    from maglev.measurements import READOUT_BY_KEY

    m = dict(m)
    t0, t1 = m.pop("window")
    why = m.pop("why", {})
    head = t("window_shown", lang, t0=format_number(t0, lang, 4), t1=format_number(t1, lang, 4))
    if "error" in m:
        kind, _, at = m["error"].partition(":")
        lines = [head, "", t("window_" + kind if kind in ("gone", "not_yet") else "measure_wait", lang,
                             t=format_number(float(at or 0), lang, 4))]
    else:
        lines = [head, "", f"| {t('measure_what', lang)} | {t('measure_value', lang)} |", "|---|---|"]
        for key, v in m.items():
            r = READOUT_BY_KEY[key]
            val = (t("why_" + why[key], lang) if key in why else "—") if v is None else \
                f"{format_number(v * r.scale, lang, 4)} {r.unit}".strip()
            lines.append(f"| {r.label(lang).replace('|', chr(92) + '|')} | <span data-measure='{key}'>{val}</span> |")
    return "\n".join(lines)


class MeasurePanel:
    def __init__(self, ctx: ViewContext):
        self.ctx = ctx
        self.stamp: tuple | None = None
        self.last = time.monotonic() - random.random() * MEASURE_PERIOD  # spread over the period, as the spectra

    def build(self, g) -> None:
        ctx = self.ctx
        ses = ctx.session
        self.stamp = None
        ctx.handles["measure_md"] = g.add_markdown(ctx.L("measure_wait"))
        t0 = g.add_number(ctx.L("window_from"), 0.0, min=0.0, step=0.001)  # 1 ms: a window like 0.12-0.165 s (pabst-1) was rounded to 0.16
        t1 = g.add_number(ctx.L("window_to"), 0.0, min=0.0, step=0.001, hint=ctx.L("window_to_hint"))
        ctx.handles["window_from"], ctx.handles["window_to"] = t0, t1
        b = g.add_button_group(ctx.L("window"), (ctx.L("window_set"), ctx.L("window_now"), ctx.L("window_all")))
        ctx.handles["window_buttons"] = b

        @b.on_click
        def _(event) -> None:
            ses.touch()
            v, a, z = event.target.value, float(t0.value), float(t1.value)

            def pressed() -> None:
                if v == ctx.L("window_set"):
                    if z and z <= a:
                        ctx.show_problems([ctx.L("window_bad")])
                        return
                    ses.set_measure_window(a, z or None)
                elif v == ctx.L("window_now"):
                    ses.set_measure_window(None, from_now=True)
                else:
                    ses.set_measure_window(0.0, None)
                ctx.show_problems([])
                self.stamp = None
                self.push()
            ctx.later(pressed, source=b)

    def push(self) -> None:
        md = self.ctx.handles.get("measure_md")
        if md is None:
            return
        set_markdown(md, measurements_markdown(self.ctx.session.measurements(), self.ctx.lang))

    def due(self, now: float) -> None:
        """A lab a student is using refreshes its Medições every MEASURE_PERIOD, one only watched every
        MEASURE_IDLE_PERIOD, and all the panels of this process share a CPU budget (manager): a refresh
        over a 10 s window costs 15-25 ms, 60 sessions every 2 s would take 0.6 of a core."""
        ses = self.ctx.session
        manager = self.ctx.manager
        active = time.monotonic() - ses.last_input < MEASURE_ACTIVE
        base = MEASURE_PERIOD if active else MEASURE_IDLE_PERIOD
        # the budget's period (it counts the sessions under the manager's lock) only once the base one passed
        if now - self.last >= base and now - self.last >= manager.measure_period(base):
            self.last = now
            stamp = (ses.record_stamp(), ses.window())
            if stamp != self.stamp:
                self.stamp = stamp
                c0 = time.thread_time()
                self.push()
                manager.note_measure_cost(time.thread_time() - c0)
