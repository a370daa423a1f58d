"""What every panel of a lab view shares: the client, the session, the manager, the language, the handles,
and the few calls that bind a widget to the session (:class:`ViewContext`).

One writer (app/live/session.py): a panel's handles are touched only by its session's writer, the frame
loop's thread. A viser callback reads the value the student gave, applies a change of settings (prepared
there, put in place by the writer) and hands the rest to the writer as a message (:meth:`ViewContext.later`).

The helpers at the top need no viser: what a control shows, read from the session.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Protocol

from app.live.i18n import t
from app.live.viser_compat import is_removed
from maglev.controls import Control, format_number

log = logging.getLogger("maglev.view")


class ViewHost(Protocol):
    """What a view asks of the lab manager that made it (:class:`app.live.manager.LabManager`), and nothing
    more: the view writes the student's controls to its session; these are the calls that concern the
    worker beyond the one session (its design queue, its frame loop, its presets, its shared budgets)."""

    settings: Any

    def design_soon(self, session: Any) -> None: ...
    def rebuild_views(self, session: Any) -> None: ...
    def switch_preset(self, session: Any, preset: str) -> None: ...
    def presets(self) -> list[str]: ...
    def measure_period(self, base: float) -> float: ...
    def note_measure_cost(self, seconds: float) -> None: ...


# -- values a control shows (no viser) ------------------------------------------------------------
def dotted(cfg, key: str) -> Any:
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def finite(v: float | None, default: float = 0.0) -> float:
    return float(v) if v is not None and math.isfinite(v) else default


def fmt(v: float | None, digits: int = 4, lang: str = "pt") -> str:
    """A number as the student's language writes it (decimal comma in pt-BR; maglev/controls.py)."""
    return format_number(v, lang, digits)


def label_of(c: Control, lang: str) -> str:
    return f"{c.label(lang)} [{c.unit}]" if c.unit else c.label(lang)


def numbers_text(vals, lang: str) -> str:
    if vals is None:
        return ""
    vals = vals if isinstance(vals, (list, tuple)) else [vals]
    return "; ".join(format_number(float(v), lang, 6) for v in vals)


def designed_value(session, c: Control):
    """The value a control shows while its field is None: the design's (or the plant's) value."""
    if not c.designed or (session.conceal_design and not c.designed.startswith("plant.")):
        return None
    if c.designed.startswith("plant."):
        return dotted(session.cfg, c.designed)
    cur: Any = session.design
    for part in ("gains." + c.designed if c.designed == "prefilter_tau" else c.designed).split("."):
        if part == "prefilter_tau":
            cur = ((cur or {}).get("prefilter") or {}).get("tau")
            break
        if not isinstance(cur, dict):
            return None
        cur = cur.get(part)
    if isinstance(cur, (int, float)) and not isinstance(cur, bool) and math.isfinite(cur):
        return float(cur)
    if isinstance(cur, list) and all(isinstance(v, (int, float)) for v in cur):
        return cur
    return None


def shown_text(session, c: Control, value, lang: str) -> str:
    if value is None and c.designed:
        value = designed_value(session, c)
        if value is None:
            return t("design_wait", lang)
    return c.shown(value, lang)


def locked_text(session, c: Control, value, lang: str) -> str:
    """What a locked control shows: its value as read (a law: its whole text, to read, not to edit)."""
    return (value or "") if c.kind == "law" else shown_text(session, c, value, lang)


# -- the shared context -----------------------------------------------------------------------------
class ViewContext:
    """One browser tab's shared state: what every panel reads and the calls that bind a widget."""

    def __init__(self, client, session, manager: ViewHost):
        self.client = client
        self.session = session
        self.manager = manager
        self.lang: str = session.lang
        self.settings = manager.settings
        self.closed = False
        self.handles: dict[str, Any] = {}
        self.plots: dict[str, Any] = {}  # the uPlot handles, by name (live plots, Bode, spectrum)
        self.locked: dict[str, Any] = {}  # locked controls (text showing the value): key -> handle
        self.pending: dict[str, Any] = {}  # "computing the design..." notes of gains shown once designed

    def clear(self) -> None:
        """Forget the handles of a build (a rebuild removed them)."""
        self.handles.clear()
        self.plots.clear()
        self.locked.clear()
        self.pending.clear()

    def L(self, key: str, **fmt_) -> str:
        return t(key, self.lang, **fmt_)

    def label(self, c: Control) -> str:
        return label_of(c, self.lang)

    def later(self, fn: Callable[[], Any], wake: bool = True, source: Any = None) -> None:
        """Run ``fn`` on the session's writer (at once if this is it), unless this view has closed by then.

        ``source``: the widget whose callback posts it. A student's click on a widget a rebuild has removed
        since (the rebuild's message ran first) still acts on the session; its writes to the removed
        build's other widgets (a law's status, the problems line) are dropped."""
        def run() -> None:
            if self.closed:
                return
            try:
                fn()
            except RuntimeError:
                if source is None or not is_removed(source):
                    raise
                log.debug("a message of a removed widget wrote to another removed one", exc_info=True)
        run.__qualname__ = getattr(fn, "__qualname__", "view message")
        self.session.post(run, wake)

    def apply(self, overrides: dict[str, Any] | Callable[[], dict[str, Any]], source: Any = None) -> list[str]:
        """A change of settings from a callback thread; the problems shown by the writer (the frame that
        shows the change follows at once: the writer's message wakes the frame loop)."""
        self.session.touch()  # the buttons that apply (designed gains) come here without on()
        problems = self.session.apply(overrides)
        self.later(lambda: self.show_problems(problems), source=source)
        if not problems:
            self.manager.design_soon(self.session)
        return problems

    def show_problems(self, problems: list[str]) -> None:
        h = self.handles.get("problems")
        if h is None:
            return
        if problems:
            h.content = f"**{self.L('problem')}:** " + "; ".join(problems)
            h.visible = True
        else:
            h.visible = False

    def on(self, handle, c: Control | None, convert: Callable[[Any], Any]):
        """On a student's move: the converted value goes to the session; a refusal puts the widget back.

        A configuration control's change is applied here (prepared on this callback thread, put in place
        by the writer); everything else (a view's own setting, the widgets' answer) runs on the writer."""
        @handle.on_update
        def _(event) -> None:
            if event.client is None:  # a value the server set (never a student's move)
                return
            given = handle.value  # what the student gave (viser set it before this callback)
            self.session.touch()
            try:
                if c is None:
                    self.later(lambda: convert(given), source=handle)
                    return
                if c.kind == "slider" and not (handle.min <= float(given) <= handle.max):
                    # a value typed into the slider's box passes through its first digits (200 Hz is
                    # typed 2, 20, 200): one outside the slider's range is not applied (the walk saw
                    # f0 = 2 Hz applied and the rest of the typing lost); the box clamps it on leaving
                    return
                try:
                    value = convert(given)
                except ValueError as exc:
                    said = [f"{self.label(c)}: {exc}"]
                    self.later(lambda: self.show_problems(said), source=handle)
                    return
                def latest() -> dict[str, Any]:  # the widget's value when this change's turn comes (the last move)
                    now = handle.value
                    if now == given or (c.kind == "slider" and not (handle.min <= float(now) <= handle.max)):
                        return {c.key: value}
                    try:
                        return {c.key: convert(now)}
                    except ValueError:
                        return {c.key: value}
                problems = self.apply(latest, source=handle)

                def answered() -> None:
                    if problems:
                        self.restore(c, handle)
                    elif c.rebuild:
                        self.manager.rebuild_views(self.session)
                self.later(answered, source=handle)
            except Exception:  # never let a callback take the lab down
                log.exception("control %s", getattr(handle, "label", "?"))
        return handle

    def restore(self, c: Control, handle) -> None:
        """Show the value the simulation runs with again (after a refused input)."""
        value = dotted(self.session.cfg, c.key)
        try:
            if c.kind in ("slider", "number"):
                v = value if value is not None else designed_value(self.session, c)
                if v is not None:
                    handle.value = float(v) * c.scale
            elif c.kind == "choice":
                handle.value = c.choice_label(value, self.lang)
            elif c.kind == "toggle":
                handle.value = bool(value)
            elif c.kind == "numbers":
                handle.value = numbers_text(value, self.lang)
        except Exception:  # a removed handle (a rebuild in between)
            pass
