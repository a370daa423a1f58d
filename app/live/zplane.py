"""The z-plane of the Projeto tab: the unit circle, the digital loop's closed-loop poles and the
continuous design's poles mapped by z = e^{s T0}, drawn as an SVG the page shows as it is.

A pole inside the circle is a stable mode of the sampled loop; its angle is its frequency as a
fraction of the sampling rate (angle pi = f0/2). Drawing the continuous poles mapped at the same T0
beside the digital ones shows what sampling, the hold and the filters did to the design: at
f0 = 2 kHz pabst-inner's designed pair (-400 +- 444j 1/s) maps to 0.799 +- 0.180j and the digital
loop has it near, at 0.812 +- 0.158j, plus a pair the continuous design does not have, at
0.187 +- 0.778j (|z| = 0.80, about 425 Hz: the anti-aliasing filter and the hold).

The picture is made here from numbers only (the design report's poles and T0): no text a user
typed reaches it, so it can go to the page as HTML. viser's uPlot plots cannot draw a scatter of
points (its series are functions of one ascending x), hence an SVG.
"""
from __future__ import annotations

import cmath
import math
from html import escape

from app.live.i18n import name_of, t
from maglev.controls import format_number

SIZE = 300  # viewBox side; the page scales it to the panel's width
MARGIN = 34
# one colour per digital set, in the report's order; the mapped continuous poles are drawn hollow
COLOURS = ("#1f5fbf", "#c46a1f", "#2a9d3a", "#7a3db8")
MAPPED_COLOUR = "#555555"


def as_complex(p) -> complex | None:
    """A pole given as a number or ``{"re", "im"}``; None for anything else or not finite."""
    if isinstance(p, dict) and "re" in p:
        z = complex(p.get("re") or 0.0, p.get("im") or 0.0)
    elif isinstance(p, (int, float, complex)) and not isinstance(p, bool):
        z = complex(p)
    else:
        return None
    return z if math.isfinite(z.real) and math.isfinite(z.imag) else None


def _poles(ps) -> list[complex]:
    return [z for z in map(as_complex, ps if isinstance(ps, (list, tuple)) else [ps]) if z is not None]


def largest_z(poles) -> float | None:
    """The largest |z| of a digital pole set (numbers or ``{"re", "im"}``), None when there is none."""
    zs = _poles(poles)
    return max(abs(z) for z in zs) if zs else None


def format_pole(p, lang: str = "pt") -> str | None:
    """``-1,2+3,4j`` (pt-BR) for a pole given as a number or ``{"re", "im"}``; None for anything else.

    An imaginary part below 5e-4 of the pole's size does not show in 4 significant digits; it is the
    eigen-solver's round-off of a repeated pole (Specht's triple -16 was shown as "-16-0.0001339j",
    8e-6 of its size, the cube root of the float's precision): shown as a real pole."""
    z = as_complex(p)
    if z is None:
        return None
    if abs(z.imag) <= 5e-4 * abs(z) or abs(z.imag) < 1e-12:
        return format_number(z.real, lang, 4)
    return f"{format_number(z.real, lang, 4)}{'+' if z.imag >= 0 else '−'}{format_number(abs(z.imag), lang, 4)}j"


def pole_sets(poles: dict, T0: float | None) -> tuple[list[tuple[str, list[complex]]], list[tuple[str, list[complex]]]]:
    """The digital sets (names ending in ``_z``) and the continuous ones mapped by e^{s T0}.

    Continuous sets are mapped only when the report has a digital set too (the loop is sampled)
    and T0 is known; a set of gains or anything not a list of poles is left out."""
    digital = [(k, _poles(v)) for k, v in poles.items() if k.endswith("_z")]
    digital = [(k, zs) for k, zs in digital if zs]
    mapped = []
    if digital and T0 and T0 > 0:
        for k, v in poles.items():
            if k.endswith("_z") or not isinstance(v, (list, tuple)):
                continue
            ss = _poles(v)
            if ss and len(ss) == len(v):  # a list of poles, not of gain rows
                mapped.append((k, [cmath.exp(s * T0) for s in ss]))
    return digital, mapped


def zplane_svg(poles: dict, T0: float | None, lang: str = "pt") -> str | None:
    """The z-plane as an SVG element, or None when the report has no digital poles (a continuous
    controller: nothing to draw)."""
    digital, mapped = pole_sets(poles, T0)
    if not digital:
        return None
    largest = max(abs(z) for _, zs in digital + mapped for z in zs)
    # the view holds the unit circle with a margin and every pole up to |z| = 50 (the loop without
    # the anti-aliasing filter has one at z = -4.8); farther ones sit on the edge, their value in the hover
    R = min(max(1.25, 1.1 * largest), 50.0)
    half = (SIZE - 2 * MARGIN) / 2
    cx = cy = SIZE / 2

    def X(z: complex) -> float:
        return cx + max(-R, min(R, z.real)) / R * half

    def Y(z: complex) -> float:
        return cy - max(-R, min(R, z.imag)) / R * half

    def num(v: float) -> str:
        return format_number(v, lang, 4)

    def pole_text(z: complex) -> str:
        return f"z = {format_pole(z, lang)}, |z| = {num(abs(z))}"

    r1 = half / R
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {SIZE} {SIZE + 18 * len(digital) + 33 * bool(mapped)}"'
           f' width="100%" style="max-width:{SIZE + 40}px;font:11px sans-serif" data-zplane="1"'
           f' role="img" aria-label="{escape(t("zplane_title", lang))}">',
           f'<line x1="{MARGIN}" y1="{cy}" x2="{SIZE - MARGIN}" y2="{cy}" stroke="#999"/>',
           f'<line x1="{cx}" y1="{MARGIN}" x2="{cx}" y2="{SIZE - MARGIN}" stroke="#999"/>',
           f'<circle cx="{cx}" cy="{cy}" r="{r1:.2f}" fill="none" stroke="#d62828" stroke-width="1.5"/>',
           f'<text x="{SIZE - MARGIN}" y="{cy - 4}" text-anchor="end" fill="#555">Re</text>',
           f'<text x="{cx - 4}" y="{MARGIN + 10}" text-anchor="end" fill="#555">Im</text>']
    for v in (-1.0, 1.0) if R < 3 else (-R, -1.0, 1.0, R):  # the circle's ends, and the view's when it is wide
        xv = cx + v / R * half
        side = "end" if v < 0 else "start"  # beside the circle's crossing, not on it
        out.append(f'<text x="{xv + (-3 if v < 0 else 3):.1f}" y="{cy + 13}" text-anchor="{side}" fill="#555">'
                   f'{num(v if abs(v) == 1 else round(v, 1))}</text>')
    out.append(f'<text x="{cx + 4}" y="{cy - r1 - 3:.1f}" fill="#555">{num(1.0)}j</text>')
    k = 6  # half the size of a pole's cross
    for (name, zs), colour in zip(digital, COLOURS * 4):
        for z in zs:
            x, y = X(z), Y(z)
            out.append(f'<g data-pole="{escape(name)}" stroke="{colour}" stroke-width="2"><title>{escape(pole_text(z))}</title>'
                       f'<line x1="{x - k:.1f}" y1="{y - k:.1f}" x2="{x + k:.1f}" y2="{y + k:.1f}"/>'
                       f'<line x1="{x - k:.1f}" y1="{y + k:.1f}" x2="{x + k:.1f}" y2="{y - k:.1f}"/></g>')
    for name, zs in mapped:
        for z in zs:
            out.append(f'<circle data-mapped="{escape(name)}" cx="{X(z):.1f}" cy="{Y(z):.1f}" r="4.5" fill="none"'
                       f' stroke="{MAPPED_COLOUR}" stroke-width="1.5"><title>{escape(t("zplane_mapped_one", lang, name=name_of(name, lang)))}: '
                       f'{escape(pole_text(z))}</title></circle>')
    y = SIZE + 4
    for (name, zs), colour in zip(digital, COLOURS * 4):
        m = max(abs(z) for z in zs)
        word = t("zplane_in" if m < 1 else "zplane_out", lang)
        out.append(f'<text x="6" y="{y}" fill="{colour}">× {escape(name_of(name, lang))}: '
                   f'max |z| = {num(m)} ({escape(word)})</text>')
        y += 18
    if mapped:
        out.append(f'<text x="6" y="{y}" fill="{MAPPED_COLOUR}">○ {escape(t("zplane_mapped", lang))}</text>')
        out.append(f'<text x="18" y="{y + 15}" fill="{MAPPED_COLOUR}">T0 = {num(T0 * 1e3)} ms</text>')
    out.append("</svg>")
    return "".join(out)
