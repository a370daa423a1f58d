"""The Projeto tab: the design report in words (poles, step figures, gains, margins, the loop as built, the
check against the source), its Bode plots and z-plane, and the equilibrium marker it places.

The text is pure functions of the report (:func:`design_lines` and the functions it calls), tested without
viser in tests/test_live_panels.py; :class:`DesignPanel` only puts them on screen, on the writer.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.live.i18n import name_of, t
from app.live.panels.context import ViewContext, fmt
from app.live.zplane import format_pole, largest_z, zplane_svg
from maglev.controls import format_number

_UNSEEN = object()  # no report shown yet


def _pct(v):
    return None if v is None else v * 100


def _ms(v):
    return None if v is None else v * 1e3


def _entry_text(entry: dict, name: str, lang: str) -> str:
    """A paper check entry's ``quantity`` or ``note`` in ``lang`` (its ``*_pt`` field in pt-BR)."""
    return (entry.get(f"{name}_pt") if lang == "pt" else None) or entry.get(name) or ""


# -- the report in words (no viser) -------------------------------------------------------------------
def design_note(rep: dict | None, err: str | None, conceal: bool, conceal_free: bool, lang: str) -> str | None:
    """The tab's whole text when there is no report to show (computing, failed, or concealed by the step);
    None when :func:`design_lines` gives it."""
    if rep is None:
        return (f"*{t('design_failed', lang)}*: `{err}`") if err else f"*{t('design_wait', lang)}*"
    if conceal:  # a question of this step asks for these values: the student computes them
        return f"*{t('design_concealed_free' if conceal_free else 'design_concealed', lang)}*"
    return None


def report_T0(rep: dict, fallback: float) -> float:
    """The T0 the report was designed at (the config may be newer)."""
    g_ = rep.get("gains") or {}
    return (g_.get("inner") or {}).get("T0") or g_.get("T0") or fallback


def equilibrium_x(rep: dict) -> float | None:
    """The equilibrium x_e of the design (where the green ring goes), or None."""
    x_e = ((rep.get("gains") or {}).get("inner_spec") or {}).get("x_e")
    return float(x_e) if isinstance(x_e, (int, float)) and math.isfinite(x_e) else None


def bode_of(rep: dict) -> tuple[str | None, dict | None]:
    """The report's open-loop frequency response: (its name, the figure)."""
    figs = rep.get("figures") or {}
    return next(((k, v) for k, v in figs.items() if isinstance(v, dict) and "omega" in v
                 and "magnitude_db" in v), (None, None))


def design_lines(rep: dict, lang: str) -> list[str]:
    """The Projeto tab's markdown lines for a design report (as a dict, app/live/session.py)."""
    L = lambda key, **f: t(key, lang, **f)  # noqa: E731
    lines = []
    poles = rep.get("poles") or {}
    if poles:
        lines.append(f"**{L('poles')}**")
        for name, ps in poles.items():
            vals = [format_pole(p, lang) for p in (ps if isinstance(ps, (list, tuple)) else [ps])[:6]]
            vals = [v for v in vals if v is not None]
            if vals:
                sep = "; " if lang == "pt" else ", "  # a decimal comma inside each pole
                lines.append(f"- {name_of(name, lang)}: {sep.join(vals)}")
                z = largest_z(ps) if name.endswith("_z") else None
                if z is not None:
                    verdict = L("z_stable") if z < 1.0 else L("z_unstable")
                    lines.append(f"  - {L('z_max', z=fmt(z, 4, lang=lang), verdict=verdict)}")
    figs = rep.get("figures") or {}
    steps = {k: v for k, v in figs.items() if isinstance(v, dict) and "overshoot" in v}
    for name, f in steps.items():
        lines.append("")
        lines.append(f"**{L('step_figures')}** ({name_of(name, lang)}): "
                     f"Mp = {fmt(_pct(f.get('overshoot')), 3, lang=lang)} %, t_r = {fmt(_ms(f.get('rise_time')), 3, lang=lang)} ms, "
                     f"t_s = {fmt(_ms(f.get('settling_time')), 3, lang=lang)} ms")
    gains = rep.get("gains") or {}
    lines.append("")
    for loop in ("inner", "outer"):
        gl = gains.get(loop)
        if isinstance(gl, dict) and "kp" in gl:
            lines.append(f"- {L('loop_' + loop)}: K_p = {fmt(gl.get('kp'), lang=lang)}, T_i = {fmt(_ms(gl.get('ti')), lang=lang)} ms,"
                         f" T_d = {fmt(_ms(gl.get('td')), lang=lang)} ms")
    if rep.get("problems"):
        said = rep.get("problems_pt") if lang == "pt" and len(rep.get("problems_pt") or []) == len(rep["problems"]) \
            else rep["problems"]
        lines.append("⚠ " + "; ".join(map(str, said)))
    bode_name, bode = bode_of(rep)
    if bode is not None:
        lines.append("")
        lines.append(f"**Bode** ({name_of(bode_name, lang)})")
        lines += [f"- {line}" for line in margin_lines(bode, lang)]
    lines += as_built_lines(figs, bode, poles, lang)
    lines += paper_check_lines(rep.get("paper_check") or [], lang)
    return lines


def margin_lines(bode: dict, lang: str) -> list[str]:
    """The margins in words: where each is read and what it means for this loop."""
    def hz(w):
        return fmt(w / (2 * math.pi), 4, lang=lang) if isinstance(w, (int, float)) and math.isfinite(w) else "—"
    pm, gm = bode.get("phase_margin_deg"), bode.get("gain_margin_db")
    out = []
    if isinstance(pm, (int, float)) and math.isfinite(pm):
        out.append(t("pm_line", lang, pm=fmt(pm, 3, lang=lang), fc=hz(bode.get("w_gain_crossover"))))
    else:
        out.append(t("pm_none", lang))
    if not isinstance(gm, (int, float)) or not math.isfinite(gm):
        out.append(t("gm_inf", lang))
    else:
        key = "gm_neg" if gm < 0 else "gm_pos"
        wpc = bode.get("w_phase_crossover")  # none with a finite margin: the crossing is at f = 0
        out.append(t(key, lang, gm=fmt(gm, 3, lang=lang), agm=fmt(abs(gm), 3, lang=lang),
                     fp=hz(wpc) if isinstance(wpc, (int, float)) and math.isfinite(wpc) else "0"))
    return out


def as_built_lines(figs: dict, bode: dict | None, poles: dict, lang: str) -> list[str]:
    """The outer loop as designed (on 1/s^2) beside the loop as simulated (maglev/design/as_built.py): a
    table, then what differs in words."""
    built = figs.get("outer_as_built")
    if not isinstance(built, dict) or not bode:
        return []
    L = lambda key, **f: t(key, lang, **f)  # noqa: E731
    samp = built.get("outer_sampled") or {}

    def margin(pm, f):
        ok = isinstance(pm, (int, float)) and math.isfinite(pm)
        return f"{fmt(pm, 3, lang=lang)}° @ {fmt(f, 3, lang=lang)} Hz" if ok else "—"

    def ms(v):
        ok = isinstance(v, (int, float)) and math.isfinite(v)
        return f"{fmt(v * 1e3, 3, lang=lang)} ms" if ok else "—"

    def pair(ps):
        cs = [complex(v) if not isinstance(v, dict) else complex(v.get("re", 0), v.get("im", 0)) for v in ps or []
              if v is not None]
        cs = [c for c in cs if c.imag > 1e-9]
        if not cs:
            return "—"
        c = max(cs, key=lambda v: v.real)
        return f"{format_pole(c, lang)} (ζ = {fmt(-c.real / abs(c), 2, lang=lang)})"

    step_d = figs.get("outer_step") or {}
    step_b = built.get("step") or {}
    wgc = bode.get("w_gain_crossover")
    designed_pm = margin(bode.get("phase_margin_deg"), wgc / (2 * math.pi) if isinstance(wgc, (int, float)) else None)
    law = built.get("law") or {}
    at_v = law.get("output") == "v"  # a law that is the whole controller: its one loop, broken at v
    rows = [(L("ab_pm_v" if at_v else "ab_pm"), "—" if at_v else designed_pm,
             margin(samp.get("phase_margin_deg"), samp.get("crossover_hz"))),
            (L("ab_pair"), pair(poles.get("outer_analog")), pair([built.get("outer_pair")])),
            (L("ab_ts"), ms(step_d.get("settling_time")), ms(step_b.get("settling_time")))]
    zs = [abs(complex(v) if not isinstance(v, dict) else complex(v.get("re", 0), v.get("im", 0)))
          for v in built.get("poles_z") or [] if v is not None]
    if zs and max(zs) >= 1.0:  # the table's other rows would look like a working loop
        rows.append((L("ab_zmax"), "—", f"{fmt(max(zs), 4, lang=lang)} ({L('ab_unstable')})"))
    inner = built.get("inner_sampled") or {}
    if inner:  # the current loop as sampled (designed by its poles, not by a margin: no left-hand figure)
        rows.append((L("ab_pm_inner"), "—", margin(inner.get("phase_margin_deg"), inner.get("crossover_hz"))))
    out = ["", f"**{L('ab_title')}**", "",
           f"| | {L('ab_designed')} | {L('ab_built_law' if law else 'ab_built')} |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    out.append("")
    out += [f"- ⚠ {v.get(lang) or v.get('en')}" for v in built.get("verdict") or []]
    return out


def paper_check_lines(entries: list, lang: str) -> list[str]:
    """The check against the source: ✔/✘, quantity, printed, ours, and why where they differ."""
    if not entries:
        return []
    L = lambda key: t(key, lang)  # noqa: E731
    out = ["", f"**{L('paper_check')}**", "",
           f"| | {L('pc_quantity')} | {L('pc_printed')} | {L('pc_ours')} | {L('pc_why')} |",
           "|---|---|---|---|---|"]
    for e in entries:
        if not isinstance(e, dict):
            continue
        ok = e.get("agrees")
        mark = "✔" if ok else ("✘" if ok is False else "·")
        printed = str(e.get("paper", "")).replace(",", ".") if lang == "en" else str(e.get("paper", ""))
        comp = e.get("computed")
        ours = format_number(comp, lang, 5) if isinstance(comp, (int, float)) and not isinstance(comp, bool) else str(comp)
        unit = e.get("unit") or ""
        note = (_entry_text(e, "note", lang) or "").replace("|", "/")
        q = str(_entry_text(e, "quantity", lang) or "").replace("|", chr(92) + "|")  # a |z| would split the cell
        out.append(f"| {mark} | {q} | {printed} {unit} | {ours} {unit} | {note} |")
    return out


def bode_series(bode: dict) -> tuple[tuple | None, tuple | None]:
    """The Bode plots' data: (f, |L| dB) and (f, phase, -180 line), each None with fewer than 2 points."""
    w = np.asarray(bode["omega"], dtype=float) / (2 * np.pi)
    m = np.asarray([v if v is not None else np.nan for v in bode["magnitude_db"]], dtype=float)
    ph = np.asarray([v if v is not None else np.nan for v in bode.get("phase_deg") or [np.nan] * len(w)],
                    dtype=float)
    ok = np.isfinite(w) & np.isfinite(m) & (w > 0)
    if ok.sum() < 2:
        return None, None
    okp = ok & np.isfinite(ph)
    phase = (w[okp], ph[okp], np.full(int(okp.sum()), -180.0)) if okp.sum() >= 2 else None
    return (w[ok], m[ok]), phase


# -- on screen --------------------------------------------------------------------------------------
class DesignPanel:
    """The Projeto tab's widgets (the spectrum below them is the plots panel's)."""

    def __init__(self, ctx: ViewContext, scene: Any, show_designed_values):
        self.ctx = ctx
        self.scene = scene  # places the equilibrium marker (ScenePanel.show_equilibrium)
        self.show_designed_values = show_designed_values  # the controls' gains, once designed
        self.shown: Any = _UNSEEN  # the report (and error) the panel shows
        self.error_shown: str | None = None

    def forget(self) -> None:
        self.shown = _UNSEEN

    def changed(self) -> bool:
        ses = self.ctx.session
        return ses.design is not self.shown or ses.design_error is not self.error_shown

    def build(self, g) -> None:
        ctx = self.ctx
        ctx.handles["design_md"] = g.add_markdown(ctx.L("design_wait"))
        empty = np.ones(2)
        ctx.plots["bode"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty * 0), ({"label": "f [Hz]"}, {"label": "|L| [dB]", "stroke": "#1f5fbf", "width": 2}),
            title=ctx.L("bode"), height=170, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": True}, legend={"show": True, "live": True})
        ctx.plots["bode_phase"] = g.add_uplot(
            (np.array([1.0, 10.0]), empty * 0, empty * -180.0),
            ({"label": "f [Hz]"}, {"label": "∠L [°]", "stroke": "#1f5fbf", "width": 2},
             {"label": "−180°", "stroke": "#d62828", "width": 1}),
            title=ctx.L("bode_phase"), height=150, scales={"x": {"time": False, "distr": 3}},
            cursor={"show": True}, legend={"show": True, "live": True})
        ctx.handles["zplane"] = g.add_html("", visible=False)

    def refresh(self) -> None:
        ctx = self.ctx
        ses = ctx.session
        rep, err = ses.design, ses.design_error
        if rep is self.shown and err is self.error_shown:
            return
        self.shown, self.error_shown = rep, err
        md = ctx.handles.get("design_md")
        if md is None:
            return
        note = design_note(rep, err, ses.conceal_design, ses.conceal_free, ctx.lang)
        zp = ctx.handles.get("zplane")
        if rep is None:
            md.content = note
            return
        if note is not None:  # concealed
            md.content = note
            if zp is not None:
                zp.visible = False
            return
        if zp is not None:
            svg = zplane_svg(rep.get("poles") or {}, report_T0(rep, ses.cfg.sampling.T0), ctx.lang)
            zp.content = f"<b>{ctx.L('zplane_title')}</b>{svg}" if svg else ""
            zp.visible = svg is not None
        x_e = equilibrium_x(rep)
        if x_e is not None:
            self.scene.show_equilibrium(x_e)
        lines = design_lines(rep, ctx.lang)
        self.show_designed_values()
        md.content = "\n".join(lines) or "—"
        _, bode = bode_of(rep)
        if bode is not None:
            mag, phase = bode_series(bode)
            if mag is not None:
                ctx.plots["bode"].data = mag
                if phase is not None:
                    ctx.plots["bode_phase"].data = phase
