"""The controls: the Laboratório tab (language, experiment, time, export), every control of maglev.controls
in its tab and folder (one table for the view, the locks and the labs check), the poke, and the sync that
shows a change made elsewhere (another tab of the session, a reset)."""

from __future__ import annotations

import logging
from typing import Any, Callable

import viser

from app.live.i18n import LANGS
from app.live.panels.context import (ViewContext, designed_value, dotted, finite, locked_text, numbers_text)
from app.live.panels.law import LawEditor
from app.live.session import TIME_SCALES
from app.live.viser_compat import is_removed
from maglev.config import preset_title
from maglev.controls import DESIGNED_GAINS, GROUPS, Control, controls_for, format_number, parse_numbers

log = logging.getLogger("maglev.view")
NUMBER_STEP = 1e-3  #: a number box's step (and so its decimals) where its control gives none, in shown units
_SCALE_LABELS = {s: ("1" if s == 1 else f"1/{round(1 / s)}") for s in TIME_SCALES}
_UNSEEN = object()  # no value shown yet (ControlsPanel.seen)

#: preset -> (title_pt, title_en): a preset's titles, read once per process
_TITLES: dict[str, tuple[str, str]] = {}


def preset_titles(presets, lang: str) -> dict[str, str]:
    """``{preset id: its title in lang}``, in the order given: the lab's "Experimento" dropdown shows
    titles, never file names (a preset that does not load, or has no title, by its id); two presets of
    one title are told apart by their ids."""
    out: dict[str, str] = {}
    for name in presets:
        key = name
        if key not in _TITLES:
            pt, en = preset_title(name, "pt"), preset_title(name, "en")
            if pt == en == name:  # a preset being written: by its id (not kept: it may load next time)
                out[name] = name
                continue
            _TITLES[key] = (pt, en)
        pt, en = _TITLES[key]
        out[name] = en if lang == "en" else pt
    seen: dict[str, int] = {}
    for title in out.values():
        seen[title] = seen.get(title, 0) + 1
    return {k: (f"{v} ({k})" if seen[v] > 1 else v) for k, v in out.items()}


def control_value(session, c: Control, locked: bool, lang: str) -> Any:
    """What the widget of ``c`` shows for the session's configuration (``_UNSEEN``: nothing to show yet)."""
    v = dotted(session.cfg, c.key)
    if locked:
        return locked_text(session, c, v, lang)
    if c.kind in ("slider", "number"):
        v = v if v is not None else designed_value(session, c)
        return _UNSEEN if v is None else float(v) * c.scale
    if c.kind == "choice":
        return c.choice_label(v, lang)
    if c.kind == "toggle":
        return bool(v)
    if c.kind == "law":
        return v or ""
    return numbers_text(v, lang)


class ControlsPanel:
    def __init__(self, ctx: ViewContext, set_lang: Callable[[str], None]):
        self.ctx = ctx
        self.set_lang = set_lang  # the view's: the session's language, then the whole view again
        # the value each control last showed from the configuration: a sync writes a widget only when
        # the configuration moved since (a change from elsewhere), never over a student's move whose
        # callback has not run yet (it runs in viser's thread pool, after the widget took the value)
        self.seen: dict[str, Any] = {}
        self.law = LawEditor(ctx, self.control)

    # -- the Laboratório tab ------------------------------------------------------------------------
    def build_lab_tab(self, g) -> None:
        ctx = self.ctx
        ses = ctx.session
        lang = g.add_dropdown(ctx.L("language"), tuple(LANGS.values()), initial_value=LANGS[ctx.lang],
                              hint=ctx.L("language_hint"))
        ctx.handles["lang"] = lang
        ctx.on(lang, None, lambda v: self.set_lang(next(k for k, name in LANGS.items() if name == v)))
        presets = tuple(ctx.manager.presets())
        if ses.preset not in presets:
            presets = (ses.preset,) + presets
        # the experiments by their titles in the student's language (a preset id is a file name)
        titles = preset_titles(presets, ctx.lang)
        locked = ses.open_keys is not None
        pre = g.add_dropdown(ctx.L("preset"), tuple(titles.values()), initial_value=titles[ses.preset],
                             hint=ctx.L("preset_locked_hint" if locked else "preset_hint"))
        ctx.handles["preset"] = pre
        ctx.on(pre, None, lambda v: ctx.manager.switch_preset(
            ses, next((k for k, title in titles.items() if title == v), ses.preset)))
        tb = g.add_button_group(ctx.L("time"), (ctx.L("run"), ctx.L("pause"), ctx.L("step"), ctx.L("reset")),
                                hint=ctx.L("step_hint"))
        ctx.handles["time_buttons"] = tb

        @tb.on_click
        def _(event) -> None:
            ses.touch()  # before the button: Pause after an idle pause stays a plain pause
            v = event.target.value

            def pressed() -> None:
                if v == ctx.L("run"):
                    ses.set_running(True)
                elif v == ctx.L("pause"):
                    ses.set_running(False)
                elif v == ctx.L("step"):
                    ses.step_once()
                elif v == ctx.L("reset"):
                    ses.reset()
            ctx.later(pressed, source=tb)

        ts = g.add_dropdown(ctx.L("time_scale"), tuple(_SCALE_LABELS.values()),
                            initial_value=_SCALE_LABELS.get(ses.time_scale, "1"), hint=ctx.L("time_scale_hint"))
        ctx.handles["time_scale"] = ts

        def set_scale(v):
            ses.set_time_scale(next(s for s, lab in _SCALE_LABELS.items() if lab == v))
        ctx.on(ts, None, set_scale)
        with g.add_folder(ctx.L("export"), expand_by_default=False):
            secs = g.add_slider(ctx.L("export_seconds"), min=0.1, max=float(ctx.settings.history_seconds),
                                step=0.1, initial_value=float(ses.export_seconds))
            ctx.handles["export_seconds"] = secs
            ctx.on(secs, None, lambda v: ses.set_export_seconds(float(v)))
            for fmt in ("csv", "json"):
                b = g.add_button(ctx.L(f"export_{fmt}"), icon=viser.Icon.DOWNLOAD)
                b.on_click(lambda event, fmt=fmt: self._export(event, fmt))

    def _export(self, event, fmt: str) -> None:
        """Built here, off the frame loop (it reads the record under the session's lock); sent by the writer."""
        ctx = self.ctx
        name, data = ctx.session.export(fmt)
        ctx.later(lambda: (event.client or ctx.client).send_file_download(name, data, save_immediately=True),
                  source=event.target)

    # -- the controls, from maglev.controls ----------------------------------------------------------
    def build_controls(self, g, cfg, tab: str) -> None:
        """Every control of ``tab`` that acts in this configuration, grouped in folders."""
        ctx = self.ctx
        groups: dict[str, list[Control]] = {}
        for c in controls_for(cfg):
            if c.tab == tab:
                groups.setdefault(c.group, []).append(c)
        for group, items in groups.items():
            pt, en = GROUPS.get(group, (group, group))
            if group == "law":
                # open when a law runs, or when a worksheet step opens the editor (the step is about it)
                asked = ctx.session.open_keys is not None and ctx.session.is_open("law.source")
                with g.add_folder(en if ctx.lang == "en" else pt, expand_by_default=bool(cfg.law.source.strip()) or asked):
                    self.law.build(g, items)
                continue
            with g.add_folder(en if ctx.lang == "en" else pt):
                for c in items:
                    self.control(g, c)
                if group in DESIGNED_GAINS and any(k in {c.key for c in items} for k in DESIGNED_GAINS[group]):
                    self._designed_button(g, group)
        if tab == "reference" and not any(c.tab == "reference" for c in controls_for(cfg)):
            if cfg.architecture == "ts_fuzzy":  # Elias et al.: regulation at the operating point y0
                g.add_markdown(ctx.L("ref_regulation", y0=format_number(cfg.plant.y0 * 1e3, ctx.lang)))
            else:
                g.add_markdown(ctx.L("ref_none"))

    def control(self, g, c: Control):
        """One widget for one control: enabled if the worksheet step leaves it open, else shown locked."""
        ctx = self.ctx
        ses = ctx.session
        cfg = ses.cfg
        label = ctx.label(c)
        value = dotted(cfg, c.key)
        hint = c.hint(ctx.lang) or None
        if not ses.is_open(c.key):
            # a locked control is text that cannot be edited: a disabled slider still takes typing in
            # its number box in viser's client (the value shown then differs from the one simulated)
            h = g.add_text(label, initial_value=locked_text(ses, c, value, ctx.lang), disabled=True,
                           hint=ctx.L("locked_hint"), multiline=c.kind == "law")
            ctx.handles[c.key] = h
            ctx.locked[c.key] = h

            @h.on_update
            def _(event) -> None:  # a client that edits it anyway: the session refuses, the text comes back
                if event.client is None:
                    return
                problems = ses.apply({c.key: dotted(ses.cfg, c.key)})

                def refused() -> None:
                    ctx.show_problems(problems)
                    h.value = locked_text(ses, c, dotted(ses.cfg, c.key), ctx.lang)
                ctx.later(refused, source=h)
            return h
        if c.kind == "slider":
            lo, hi = c.range(cfg)
            cur = finite(value, lo / c.scale if lo is not None else 0.0) * c.scale
            lo2, hi2 = min(lo, cur), max(hi, cur)
            step = c.step or (hi2 - lo2) / 100
            cur = min(max(round(cur / step) * step, lo2), hi2)
            h = g.add_slider(label, min=lo2, max=hi2, step=step, initial_value=cur, hint=hint)
            ctx.on(h, c, lambda v: float(v) / c.scale)
        elif c.kind == "choice":
            labels = tuple(ch.label(ctx.lang) for ch in c.choices)
            h = g.add_dropdown(label, labels, initial_value=c.choice_label(value, ctx.lang), hint=hint)
            ctx.on(h, c, lambda v: next(ch.value for ch in c.choices if ch.label(ctx.lang) == v))
        elif c.kind == "toggle":
            h = g.add_checkbox(label, initial_value=bool(value), hint=hint)
            ctx.on(h, c, bool)
        elif c.kind == "number":
            shown = value if value is not None else designed_value(ses, c)
            # the box's step sets its decimals (viser: precision from the step): left to viser, a box made while
            # the design was computed (value 0) kept 0 decimals and showed K_p 191,62 as 192 and T_i 2,735 ms as 3
            h = g.add_number(label, finite(shown) * c.scale, hint=hint, step=c.step or NUMBER_STEP,
                             visible=shown is not None)  # hidden while the design is computed
            if shown is None:
                wait = (("design_hidden_free" if ses.conceal_free else "design_hidden")
                        if ses.conceal_design else "design_wait")
                ctx.pending[c.key] = g.add_markdown(f"{label}: *{ctx.L(wait)}*")
            ctx.on(h, c, lambda v: float(v) / c.scale)
        elif c.kind == "numbers":
            h = g.add_text(label, initial_value=numbers_text(value, ctx.lang), hint=hint or ctx.L("numbers_hint"))

            def parse(text: str, c=c):
                vals = parse_numbers(text, c.count)
                if not vals:
                    return None
                if c.count == 1:
                    if len(vals) != 1:
                        raise ValueError(ctx.L("one_number"))
                    return vals[0]
                return vals
            ctx.on(h, c, parse)
        else:  # pragma: no cover - the table's kinds are checked by tests
            raise ValueError(f"unknown control kind {c.kind!r}")
        ctx.handles[c.key] = h
        return h

    def _designed_button(self, g, group: str) -> None:
        ctx = self.ctx
        keys = DESIGNED_GAINS[group]
        b = g.add_button(ctx.L("designed_gains"), icon=viser.Icon.REFRESH,
                         disabled=not all(ctx.session.is_open(k) for k in keys))
        ctx.handles[f"designed:{group}"] = b

        @b.on_click
        def _(_e) -> None:
            if all(ctx.session.is_open(k) for k in keys):
                ctx.apply({k: None for k in keys}, source=b)

    def build_reference_tab(self, g, cfg) -> None:
        if not any(c.tab == "reference" for c in controls_for(cfg)):  # a regulator, or the open loop
            g.add_markdown(self.ctx.L("no_reference_regulator" if cfg.architecture == "ts_fuzzy" else "no_reference_open"))
            return
        self.build_controls(g, cfg, "reference")

    def build_disturbance_tab(self, g, cfg) -> None:
        ctx = self.ctx
        ses = ctx.session
        poke_keys = ("disturbance.pulse_force", "disturbance.pulse_start", "disturbance.pulse_duration")
        if controls_for(cfg) and any(c.key == "disturbance.vibration_amplitude" for c in controls_for(cfg)):
            with g.add_folder(ctx.L("poke")):
                f = g.add_slider(ctx.L("pulse_force"), min=-50.0, max=50.0, step=0.5, initial_value=10.0)
                d = g.add_slider(ctx.L("pulse_duration"), min=1.0, max=100.0, step=1.0, initial_value=10.0)
                ctx.handles["pulse_force"], ctx.handles["pulse_duration"] = f, d
                locked = not all(ses.is_open(k) for k in poke_keys)
                b = g.add_button(ctx.L("poke"), icon=viser.Icon.HAND_FINGER, disabled=locked,
                                 hint=ctx.L("locked_hint") if locked else None)
                ctx.handles["poke"] = b

                @b.on_click
                def _(_e) -> None:
                    ses.touch()
                    problems = ses.poke(f.value * 1e-3, d.value * 1e-3)
                    ctx.later(lambda: ctx.show_problems(problems), source=b)
        self.build_controls(g, cfg, "disturbance")

    # -- shown values ---------------------------------------------------------------------------------
    def show_designed_values(self) -> None:
        """Controls whose field is None show the design's value once it is known."""
        ctx = self.ctx
        cfg = ctx.session.cfg
        for c in controls_for(cfg):
            if not c.designed or dotted(cfg, c.key) is not None:
                continue
            h = ctx.handles.get(c.key)
            v = designed_value(ctx.session, c)
            if h is None or v is None or is_removed(h):
                continue
            if c.key in ctx.locked:
                h.value = c.shown(v, ctx.lang)
            elif c.kind == "number":
                h.value = float(v) * c.scale
                h.visible = True
                note = ctx.pending.pop(c.key, None)
                if note is not None:
                    note.visible = False

    def sync(self, write: bool = True) -> None:
        """After a change from elsewhere (another tab of this session, a reset), show the current values.

        Only a control whose configured value moved since it was last shown is written: under load a
        student's move sat in the widget while the frame thread synced the other control's change, and
        writing the old value over it made its callback apply the old value (a 2 mm amplitude ran as 5).
        ``write=False`` (a fresh build) only notes what the widgets show.
        """
        ctx = self.ctx
        for c in controls_for(ctx.session.cfg):
            h = ctx.handles.get(c.key)
            if h is None or is_removed(h):
                continue  # no widget, or removed by a rebuild (a preset switch)
            try:
                locked = c.key in ctx.locked
                want = control_value(ctx.session, c, locked, ctx.lang)
                if want is _UNSEEN:
                    continue
                if self.seen.get(c.key, _UNSEEN) == want:
                    continue  # the configuration did not move: the widget may hold a move in flight
                self.seen[c.key] = want
                if not write:
                    continue
                if c.kind in ("slider", "number") and not locked:
                    if abs(float(h.value) - want) <= 0.5 * (c.step or 0.0) + 1e-12 * abs(float(h.value)):
                        continue
                if h.value != want:
                    h.value = want
            except Exception:  # a value the widget cannot show: leave it
                log.debug("sync %s", c.key, exc_info=True)
