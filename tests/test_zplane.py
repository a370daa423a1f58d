"""The Projeto tab's z-plane: each digital pole drawn where it is, the continuous ones where e^{s T0}
puts them, the legend's verdict from the largest |z|, nothing for a continuous controller."""

import cmath
import xml.etree.ElementTree as ET

import pytest

from app.live.session import design_of_dict
from app.live.zplane import MARGIN, SIZE, largest_z, pole_sets, zplane_svg
from maglev.config import load_config

NS = "{http://www.w3.org/2000/svg}"


def _report(preset, **over):
    cfg = load_config(preset, overrides=over) if over else load_config(preset)
    return design_of_dict(cfg.model_dump(mode="json")), 1.0 / cfg.sampling.f0


def _drawn(svg: str):
    """The poles as the picture places them, read back from the SVG's coordinates."""
    root = ET.fromstring(svg)
    circle = next(c for c in root.iter(NS + "circle") if c.get("data-mapped") is None)
    R_px, cx, cy = float(circle.get("r")), float(circle.get("cx")), float(circle.get("cy"))

    def z(x, y):
        return complex((x - cx) / R_px, (cy - y) / R_px)
    crosses = []
    for g in root.iter(NS + "g"):
        line = next(g.iter(NS + "line"))
        x = (float(line.get("x1")) + float(line.get("x2"))) / 2
        y = (float(line.get("y1")) + float(line.get("y2"))) / 2
        crosses.append((g.get("data-pole"), z(x, y)))
    mapped = [(c.get("data-mapped"), z(float(c.get("cx")), float(c.get("cy"))))
              for c in root.iter(NS + "circle") if c.get("data-mapped")]
    text = " ".join("".join(t.itertext()) for t in root.iter(NS + "text"))
    return crosses, mapped, text


def _close(drawn, want, tol):
    """Every wanted pole has a drawn one within ``tol`` (a pixel of the picture is ~1/100 of R)."""
    return all(min(abs(d - w) for d in drawn) < tol for w in want)


def test_the_current_loop_is_drawn_where_the_design_puts_it():
    rep, T0 = _report("pabst-inner")  # f0 = 2 kHz
    digital, mapped = pole_sets(rep["poles"], T0)
    zs = dict(digital)["inner_discrete_z"]
    assert len(zs) == 4 and any(abs(z - (0.187 + 0.778j)) < 2e-3 for z in zs)  # the ~425 Hz pair of pabst-4
    svg = zplane_svg(rep["poles"], T0, "pt")
    crosses, circles, text = _drawn(svg)
    assert len(crosses) == 4 and {n for n, _ in crosses} == {"inner_discrete_z"}
    assert _close([z for _, z in crosses], zs, 0.02)
    s = [complex(p["re"], p["im"]) for p in rep["poles"]["inner_analog"]]
    assert len(circles) == 3 and _close([z for _, z in circles], [cmath.exp(p * T0) for p in s], 0.02)
    assert _close([z for _, z in circles], [0.3679, 0.7986 + 0.1801j], 0.02)  # e^{-1}, e^{(-400+443.7j) 0.5 ms}
    assert "malha interna, digital (z)" in text and "estável" in text and "INSTÁVEL" not in text
    assert f"max |z| = {largest_z(zs):.4g}".replace(".", ",") in text and "T0 = 0,5 ms" in text
    assert "." not in text.replace("e^(s·T0)", "")  # decimal commas only


def test_a_loop_that_leaves_the_circle_is_judged_unstable_and_still_drawn():
    """Without the anti-aliasing filter the design's sampled loop has a pole at z = -4.8 (pabst-4):
    the view widens to hold it and the legend says UNSTABLE."""
    rep, T0 = _report("pabst-inner", **{"inner.anti_aliasing": False})
    zs = dict(pole_sets(rep["poles"], T0)[0])["inner_discrete_z"]
    assert largest_z(zs) > 4
    svg = zplane_svg(rep["poles"], T0, "en")
    crosses, _, text = _drawn(svg)
    assert "UNSTABLE" in text
    assert _close([z for _, z in crosses], zs, 0.1)  # the far pole where it is, not clipped to the edge
    root = ET.fromstring(svg)
    for g in root.iter(NS + "g"):
        for line in g.iter(NS + "line"):
            assert all(0 <= float(line.get(k)) <= SIZE for k in ("x1", "x2", "y1", "y2"))


def test_specht_draws_both_digital_sets_and_elias_nothing():
    rep, T0 = _report("specht-observer")
    crosses, circles, text = _drawn(zplane_svg(rep["poles"], T0, "pt"))
    assert {n for n, _ in crosses} == {"closed_loop_digital_z", "observer_digital_z"} and len(crosses) == 6
    assert len(circles) == 6  # closed loop and observer, continuous, mapped
    assert "observador, digital (z)" in text
    rep, T0 = _report("elias-ts-fuzzy")
    assert zplane_svg(rep["poles"], T0, "pt") is None  # a continuous controller: no z-plane


@pytest.mark.parametrize("bad", [{"re": float("nan"), "im": 0.0}, "x", None, True])
def test_what_is_not_a_pole_is_left_out(bad):
    assert largest_z([bad]) is None
    assert zplane_svg({"a_z": [bad]}, 1e-3) is None
    assert SIZE > 2 * MARGIN
