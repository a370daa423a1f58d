"""The law editor: the student's own controller, its text, what it sets, Apply / Example / Back, and its
refusal inline. :func:`law_status` (what runs, or why the text was refused) needs no viser."""

from __future__ import annotations

import logging
import re
from typing import Callable

from app.live.i18n import t
from app.live.panels.context import ViewContext
from maglev.controls import Control
from maglev.law import example as example_law

log = logging.getLogger("maglev.view")


def law_status(law, lang: str, problems: list[str] | None = None, source: str = "") -> str:
    """What runs now (``law``: the configuration's ``law``), or why the text was refused: the line quoted,
    a caret under the column."""
    if problems:
        lines = [t("law_refused", lang)]
        code = source.split("\n")
        for p in problems:
            p = p.removeprefix("law.source: ")
            lines.append(f"- {p}")
            m = re.match(r"(?:line|linha) (\d+), (?:column|coluna) (\d+)", p)
            if m and 1 <= int(m.group(1)) <= len(code):
                n, col = int(m.group(1)), int(m.group(2))
                quoted = code[n - 1][:120]
                lines.append(f"\n```\n{n:>3} | {quoted}\n      {' ' * (col - 1)}^\n```")
        return "\n".join(lines)
    if law.source.strip():
        return t("law_in_use", lang, n=len(law.source.strip().splitlines()), out=law.output)
    return t("law_builtin", lang)


class LawEditor:
    def __init__(self, ctx: ViewContext, control: Callable):
        self.ctx = ctx
        self.control = control  # ControlsPanel.control: a locked law is shown as a locked control

    def status(self, problems: list[str] | None = None, source: str = "") -> str:
        return law_status(self.ctx.session.cfg.law, self.ctx.lang, problems, source)

    def build(self, g, items: list[Control]) -> None:
        """Nothing is applied while the student types: Apply compiles the text (a refused law changes
        nothing and the previous controller keeps running) and shows the line it refuses."""
        ctx = self.ctx
        ses = ctx.session
        by_key = {c.key: c for c in items}
        src_c, out_c = by_key["law.source"], by_key.get("law.output")
        g.add_markdown(ctx.L("law_help"))
        if not ses.is_open("law.source"):  # a worksheet step shows its law, locked
            for c in (out_c, src_c):
                if c is not None:
                    self.control(g, c)
            return
        out = None
        if out_c is not None:
            out = g.add_dropdown(ctx.label(out_c), tuple(ch.label(ctx.lang) for ch in out_c.choices),
                                 initial_value=out_c.choice_label(ses.cfg.law.output, ctx.lang),
                                 hint=out_c.hint(ctx.lang) or ctx.L("law_output_hint"))
            ctx.handles["law.output"] = out
        text = g.add_text(ctx.label(src_c), initial_value=ses.cfg.law.source, multiline=True,
                          hint=src_c.hint(ctx.lang))
        ctx.handles["law.source"] = text
        actions = (ctx.L("law_apply"), ctx.L("law_example"), ctx.L("law_remove"))
        buttons = g.add_button_group(ctx.L("law_actions"), actions)
        ctx.handles["law_buttons"] = buttons
        status = g.add_markdown(self.status())
        ctx.handles["law_status"] = status

        @buttons.on_click
        def _(event) -> None:
            ses.touch()
            try:
                which = event.target.value
                if which == actions[0]:  # compiled here, on the callback thread (seconds at most), not on the writer
                    output = "v"
                    if out is not None and out_c is not None:
                        output = next(ch.value for ch in out_c.choices if ch.label(ctx.lang) == out.value)
                    code = text.value
                    problems = ctx.apply({"law.source": code, "law.output": output}, source=buttons)
                    ctx.later(lambda: setattr(status, "content", self.status(problems, code)), source=buttons)
                elif which == actions[1]:
                    def example() -> None:
                        text.value = example_law(ses.preset)
                        status.content = self.status() + "  \n" + ctx.L("law_example_loaded")
                    ctx.later(example, source=buttons)
                elif which == actions[2]:
                    ctx.apply({"law.source": ""}, source=buttons)
                    ctx.later(lambda: setattr(status, "content", self.status()), source=buttons)
            except Exception:  # never let a callback take the lab down; the student learns it did nothing
                log.exception("law editor")
                ctx.later(lambda: setattr(status, "content", self.status() + "  \n" + ctx.L("law_failed")),
                          source=buttons)
