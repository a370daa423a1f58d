"""The pages' templates (``app/templates/``): Jinja2 with autoescape, so a student's, an instructor's or an author's
text is escaped wherever a page shows it unless the code marks it as HTML (:class:`Markup`: the MathML of
app/worksheet_render.py, an icon). One environment for the app, made once; templates are read at the first use."""

from __future__ import annotations

from pathlib import Path

from jinja2 import Environment, FileSystemLoader, StrictUndefined, select_autoescape
from markupsafe import Markup

__all__ = ["Markup", "TEMPLATES", "env", "render"]

TEMPLATES = Path(__file__).resolve().parent.parent / "templates"

#: StrictUndefined: a misspelt name in a template is an error in the tests, not an empty string on a page
env = Environment(loader=FileSystemLoader(TEMPLATES), autoescape=select_autoescape(["html"]),
                  undefined=StrictUndefined, auto_reload=False)


def render(template: str, /, **context) -> Markup:
    """The template ``template`` with ``context``, as HTML (so a page that includes it does not escape it again)."""
    return Markup(env.get_template(template).render(**context))
