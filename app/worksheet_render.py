"""HTML of worksheet texts: Markdown with LaTeX turned into MathML on the server, tables and SVG plots.

Nothing is fetched by the browser: MathML is rendered by Chromium/Firefox natively, the plots are
inline SVG. Raw HTML in a worksheet's Markdown is escaped (an author's file is text, not markup).
"""

from __future__ import annotations

import html
import math
import re
from functools import lru_cache

from latex2mathml.converter import convert as _latex_to_mathml
from markdown_it import MarkdownIt

_MD = MarkdownIt("commonmark", {"html": False, "linkify": False, "typographer": False})
_PH = "MATHPH{}X"
_PH_RE = re.compile(r"MATHPH(\d+)X")
_DISPLAY_RE = re.compile(r"<p>\s*MATHPH(\d+)X\s*</p>")


#: operator names latex2mathml does not know (it writes a literal backslash-argz): given as \operatorname, which it reads
_OPERATORS_RE = re.compile(r"\\(arg|deg|dim|ker|hom|sgn)(?![A-Za-z])")


#: a decimal comma written the LaTeX way, ``9{,}81``: latex2mathml makes it an operator (``<mo>,</mo>``),
#: which browsers space as a list separator ("9, 81"); one number, as LaTeX prints it
_DECIMAL_COMMA_RE = re.compile(r"<mn>(\d+)</mn><mrow><mo>&#x0002C;</mo></mrow><mn>(\d+)</mn>")


@lru_cache(maxsize=4096)
def mathml(latex: str, display: bool = False) -> str:
    """MathML of one LaTeX formula; a formula latex2mathml cannot read is shown as its source."""
    try:
        out = _latex_to_mathml(_OPERATORS_RE.sub(r"\\operatorname{\1}", latex), display="block" if display else "inline")
    except Exception:  # noqa: BLE001 - an author's typo must not break the page
        cls = "math-src display" if display else "math-src"
        return f"<code class='{cls}' title='LaTeX'>{html.escape(latex)}</code>"
    out = _DECIMAL_COMMA_RE.sub(r"<mn>\1,\2</mn>", out)
    return f"<span class='math-block'>{out}</span>" if display else out


def render_segments(segments: list[dict], inline: bool = False) -> str:
    """HTML of a text given as ``math_segments`` (text pieces are Markdown, math pieces are LaTeX)."""
    parts, maths = [], []
    for seg in segments or []:
        kind, value = seg.get("kind"), seg.get("value", "")
        if kind in ("math_inline", "math_display"):
            disp = kind == "math_display"
            maths.append(mathml(value, disp))
            ph = _PH.format(len(maths) - 1)
            parts.append(f"\n\n{ph}\n\n" if disp and not inline else ph)
        else:
            parts.append(value)
    src = "".join(parts)
    out = _MD.renderInline(src) if inline else _MD.render(src)
    out = _DISPLAY_RE.sub(lambda m: maths[int(m.group(1))], out)
    return _PH_RE.sub(lambda m: maths[int(m.group(1))], out)


def render_text(txt: dict | None, inline: bool = False) -> str:
    """HTML of a ``{markdown, segments}`` text of ``Worksheet.to_json``."""
    if not txt:
        return ""
    return render_segments(txt.get("segments") or [{"kind": "text", "value": txt.get("markdown") or ""}], inline)


def render_plain(text: str | None, inline: bool = True) -> str:
    """HTML of a bare string that may hold ``$...$`` math (e.g. the 'things to do')."""
    if not text:
        return ""
    from maglev.labs import math_segments

    try:
        segs = math_segments(text)
    except Exception:  # noqa: BLE001
        segs = [{"kind": "text", "value": text}]
    return render_segments(segs, inline=inline)


# ---------------------------------------------------------------------------------------------
# reproductions: a table, or series drawn as small SVG plots (one per unit)
# ---------------------------------------------------------------------------------------------
def _label(x, lang: str) -> str:
    if isinstance(x, dict):
        return str(x.get(lang) or x.get("pt") or x.get("en") or "")
    return "" if x is None else str(x)


def _cell(v, lang: str) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return ("sim" if v else "não") if lang == "pt" else ("yes" if v else "no")
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        s = f"{v:.4g}"
        return s.replace(".", ",") if lang == "pt" else s
    return html.escape(_label(v, lang))


def render_reproduction(data: dict | None, lang: str) -> str:
    if not data:
        return ""
    title = html.escape(_label(data.get("title"), lang))
    cap = f"<figcaption>{title}</figcaption>" if title else ""
    if "rows" in data:
        head = "".join(f"<th>{html.escape(_label(c, lang))}</th>" for c in data.get("columns", []))
        body = "".join("<tr>" + "".join(f"<td>{_cell(v, lang)}</td>" for v in row) + "</tr>"
                       for row in data.get("rows", []))
        return (f"<figure class='repro'>{cap}<div class='table-wrap'><table><thead><tr>{head}</tr></thead>"
                f"<tbody>{body}</tbody></table></div></figure>")
    if "series" in data and "x" in data:
        groups: dict[str, list[dict]] = {}
        for s in data["series"]:
            groups.setdefault(s.get("unit") or "", []).append(s)
        plots = "".join(svg_plot(data["x"], ss, unit, lang) for unit, ss in groups.items())
        return f"<figure class='repro'>{cap}{plots}</figure>"
    return ""


PALETTE = ["#1f6feb", "#d1242f", "#1a7f37", "#9a6700", "#8250df", "#bf3989", "#0a7f8f", "#57606a"]


def _num(v: float) -> str:
    return f"{v:.3g}"


def svg_plot(x: dict, series: list[dict], unit: str, lang: str, width: int = 560, height: int = 220,
             max_points: int = 500) -> str:
    xs = [float(v) for v in x.get("values", [])]
    if len(xs) < 2:
        return ""
    step = max(1, len(xs) // max_points)
    idx = list(range(0, len(xs), step))
    ys_all = [float(v) for s in series for i, v in enumerate(s.get("values", [])) if v is not None
              and i % step == 0 and math.isfinite(float(v))]
    if not ys_all:
        return ""
    x0, x1 = min(xs), max(xs)
    y0, y1 = min(ys_all), max(ys_all)
    if y1 == y0:
        y0, y1 = y0 - 1, y1 + 1
    pad = 0.05 * (y1 - y0)
    y0, y1 = y0 - pad, y1 + pad
    L, R, T, B = 56, 8, 8, 26
    pw, ph = width - L - R, height - T - B

    def px(v):
        return L + (v - x0) / (x1 - x0 or 1) * pw

    def py(v):
        return T + (y1 - v) / (y1 - y0) * ph

    lines, legend = [], []
    for k, s in enumerate(series):
        vals = s.get("values", [])
        pts = " ".join(f"{px(xs[i]):.1f},{py(float(vals[i])):.1f}" for i in idx
                       if i < len(vals) and vals[i] is not None and math.isfinite(float(vals[i])))
        color = PALETTE[k % len(PALETTE)]
        lines.append(f"<polyline fill='none' stroke='{color}' stroke-width='1.4' points='{pts}'/>")
        legend.append(f"<span><i style='background:{color}'></i>{html.escape(_label(s.get('name'), lang))}</span>")
    xl = html.escape(f"{_label(x.get('name'), lang)} [{x.get('unit', '')}]")
    yl = html.escape(f"[{unit}]") if unit else ""
    grid = "".join(f"<line x1='{L}' x2='{L + pw}' y1='{T + f * ph:.1f}' y2='{T + f * ph:.1f}' class='grid'/>"
                   for f in (0.25, 0.5, 0.75))
    ticks = (f"<text x='{L - 4}' y='{T + 10}' text-anchor='end'>{_num(y1)}</text>"
             f"<text x='{L - 4}' y='{T + ph}' text-anchor='end'>{_num(y0)}</text>"
             f"<text x='{L - 4}' y='{T + ph / 2 + 4:.0f}' text-anchor='end'>{yl}</text>"
             f"<text x='{L}' y='{height - 8}'>{_num(x0)}</text>"
             f"<text x='{L + pw}' y='{height - 8}' text-anchor='end'>{_num(x1)}</text>"
             f"<text x='{L + pw / 2:.0f}' y='{height - 8}' text-anchor='middle'>{xl}</text>")
    return (f"<div class='plot'><svg viewBox='0 0 {width} {height}' role='img' aria-label='{yl} / {xl}'>"
            f"<rect x='{L}' y='{T}' width='{pw}' height='{ph}' class='frame'/>{grid}{''.join(lines)}{ticks}</svg>"
            f"<div class='legend'>{''.join(legend)}</div></div>")
