"""Cost of one design (what a slider move asks for) and of the margins of the loop as built, in the same run.

    python benchmarks/bench_design.py [--repeat 5]

Prints, for each preset: the milliseconds of one whole design (``app.live.session.run_design``, the job a
slider move queues); then, for the sampled loops of ``maglev.design.as_built`` over sampling rates
500 Hz-10 kHz with the x filter on and off (pabst-pid and pabst-pd), the phase margin and the
milliseconds of ``control.stability_margins`` against ``maglev.design.loop.margins``, and their ratio.
A row marked ``differs`` is one where the two disagree by more than 0,5 deg; the figure to trust is the
one the loop's own frequency response gives (printed as ``|L| at wc``: 1 at a true crossover).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

import control as ct
import numpy as np

import maglev
from app.live.session import run_design
from maglev.design import as_built as ab
from maglev.design import loop


def design_ms(preset: str, repeat: int) -> float:
    cfg = maglev.load_config(preset)
    run_design(cfg)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        run_design(cfg)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3


def sampled_loops():
    """(label, L) for every sampled loop as_built analyses, over the grid of the module text."""
    seen = []
    real = ab._figures

    def keep(L):
        seen.append(L)
        return real(L)

    ab._figures = keep
    out = []
    try:
        for preset in ("pabst-pid", "pabst-pd"):
            for f0 in (500, 1000, 2000, 5000, 10000):
                for xf in (True, False):
                    cfg = maglev.load_config(preset, overrides={"sampling.f0": f0, "outer.x_filter": xf})
                    seen.clear()
                    run_design(cfg)
                    for name, L in zip(("outer", "inner", "outer unsampled"), list(seen)):
                        if L.isdtime(strict=True):
                            out.append((f"{preset} {f0:>5} Hz x filter {'on ' if xf else 'off'} {name}", L))
    finally:
        ab._figures = real
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print("one design (run_design), median of", args.repeat)
    for preset in maglev.list_presets():
        print(f"  {preset:24s} {design_ms(preset, args.repeat):7.1f} ms")
    print("\nmargins of the sampled loops as built: python-control vs loop.margins")
    ratios, differs = [], 0
    for label, L in sampled_loops():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t = time.perf_counter()
            gm, pm, _sm, _wpc, wgc, _ = ct.stability_margins(L)
            t_ct = time.perf_counter() - t
        t = time.perf_counter()
        m = loop.margins(L)
        t_ours = time.perf_counter() - t
        ratios.append(t_ct / t_ours)
        mark = ""
        if abs(pm - m["phase_margin_deg"]) > 0.5:
            differs += 1
            at_ct = abs(complex(L(np.exp(1j * wgc * L.dt)))) if np.isfinite(wgc) else float("nan")
            at_ours = abs(complex(L(np.exp(1j * m["w_gain_crossover"] * L.dt))))
            mark = f"  differs (|L| at wc: {at_ct:.3g} vs {at_ours:.3g})"
        print(f"  {label:44s} PM {pm:7.2f} vs {m['phase_margin_deg']:7.2f} deg  {t_ct * 1e3:6.1f} vs {t_ours * 1e3:5.1f} ms{mark}")
    print(f"\npython-control / loop.margins time: median {statistics.median(ratios):.1f}x, min {min(ratios):.1f}x;"
          f" {differs} of {len(ratios)} loops differ by more than 0.5 deg")


if __name__ == "__main__":
    main()
