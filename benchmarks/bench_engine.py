"""Speed of the compiled engine against a plain-Python loop of the same model, in the same run.

    python benchmarks/bench_engine.py [--seconds 20]

Prints, for the pabst-pid preset at 10 us steps with the full (Morrison) drag model:
  - ns per step and simulated seconds per wall second of the compiled kernel (one core);
  - the same for the same kernel run as plain Python (NUMBA_DISABLE_JIT=1, in a subprocess);
  - the largest relative difference between the engine's drag and eqs. 26-29 evaluated directly;
  - the wall time a second process needs to its first result (compiled code cached on disk).
  - a control law (examples/laws/pabst-pd.law, the whole pabst-pd controller) against the built-in
    pabst-pd cascade, per simulated second, in turns in this process;
  - the whole call ``maglev.simulate("pabst-pid", duration=10)`` (the result's signals built too).
Targets (issue 1 of 5): >= 250 simulated s per wall s (<= 40 ns a step); drag within 1e-6; < 2 s.
Issue 4 of 8: a law costs at most 1.5x the built-in cascade; the whole call >= 250 simulated s per wall s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import json, time, sys
import maglev
cfg = maglev.load_config("pabst-pid", overrides={"output.sample_rate": 1000})
sim = maglev.Simulation(cfg)
n = int(sys.argv[1])
t = time.perf_counter(); sim.advance(n * cfg.integration.dt); w = time.perf_counter() - t
print(json.dumps({"ns_per_step": w / n * 1e9}))
"""

FIRST = "import time; t=time.perf_counter(); import maglev; maglev.simulate('pabst-pid', duration=0.01); print(time.perf_counter()-t)"


def compiled(seconds: float) -> float:
    import maglev

    cfg = maglev.load_config("pabst-pid", overrides={"output.sample_rate": 1000})
    sim = maglev.Simulation(cfg)
    sim.advance(0.05)  # compile / load from cache
    best = math.inf
    for _ in range(3):
        t = time.perf_counter()
        sim.advance(seconds / 3)
        best = min(best, (time.perf_counter() - t) / (seconds / 3 / cfg.integration.dt))
    return best * 1e9


def law_against_built_in(seconds: float) -> tuple[float, float]:
    """ns per step of pabst-pd with its law and built in: the best of 3 turns each, alternated."""
    import maglev

    law = (Path(__file__).resolve().parents[1] / "examples" / "laws" / "pabst-pd.law").read_text()
    sims = {}
    for name, over in (("law", {"law.source": law}), ("built-in", {})):
        cfg = maglev.load_config("pabst-pd", overrides={"output.sample_rate": 1000, **over})
        sims[name] = (maglev.Simulation(cfg), cfg.integration.dt)
        sims[name][0].advance(0.05)
    best = {name: math.inf for name in sims}
    for _ in range(3):
        for name, (sim, dt) in sims.items():
            t = time.perf_counter()
            sim.advance(seconds / 3)
            best[name] = min(best[name], (time.perf_counter() - t) / (seconds / 3 / dt))
    return best["law"] * 1e9, best["built-in"] * 1e9


def whole_call(duration: float = 10.0) -> float:
    """Simulated seconds per wall second of ``maglev.simulate("pabst-pid", duration)``, best of 3."""
    import maglev

    maglev.simulate("pabst-pid", duration=0.05)
    best = math.inf
    for _ in range(3):
        t = time.perf_counter()
        maglev.simulate("pabst-pid", duration=duration)
        best = min(best, time.perf_counter() - t)
    return duration / best


def plain_python(steps: int) -> float:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", CHILD, str(steps)], capture_output=True, text=True, env=env, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["ns_per_step"]


def drag_agreement() -> float:
    from maglev.plant import DRAG_MORRISON, PabstParams, drag_force, drag_force_direct, drag_table

    p = PabstParams()
    tab = drag_table()
    ks, kre = 3 * math.pi * p.eta * p.D, p.rho * p.D / p.eta
    worst = 0.0
    for c in np.concatenate([np.logspace(-9, 3.5, 4000), -np.logspace(-9, 3.5, 400)]):
        worst = max(worst, abs(drag_force(c, ks, kre, DRAG_MORRISON, tab, 0) / drag_force_direct(c, p) - 1))
    return worst


def call_cost(n: int = 3000) -> tuple[float, float]:
    """Microseconds of one one-step kernel call from Python: the law given as a function argument (the
    dispatcher resolves it on every call) against the built-in entry point, which takes none."""
    import maglev
    from maglev.engine.kernels import cascade as K

    sim = maglev.Simulation(maglev.load_config("pabst-pid"))
    sim.advance(0.01)
    out = np.empty((4, len(sim.model.signals)))
    times = []
    for call in (lambda: K.run(sim.P, sim.S, out, sim._events, 1, 1, K.no_law),
                 lambda: K.run_builtin(sim.P, sim.S, out, sim._events, 1, 1)):
        call()
        t = time.perf_counter()
        for _ in range(n):
            call()
        times.append((time.perf_counter() - t) / n * 1e6)
    return times[0], times[1]


def second_start() -> float:
    subprocess.run([sys.executable, "-c", FIRST], check=True, capture_output=True)  # make sure the cache is warm
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", FIRST], check=True, capture_output=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds of the compiled run")
    ap.add_argument("--python-steps", type=int, default=3000, help="steps of the plain-Python run")
    args = ap.parse_args()
    ns_c = compiled(args.seconds)
    ns_p = plain_python(args.python_steps)
    drag = drag_agreement()
    start = second_start()
    ns_law, ns_built = law_against_built_in(min(args.seconds, 10.0))
    whole = whole_call()
    with_arg, bound = call_cost()
    print("engine benchmark: pabst-pid, Euler, dt = 10 us, Morrison drag, one core")
    print(f"  compiled kernel : {ns_c:8.1f} ns/step   {1e9 / ns_c * 1e-5:8.1f} simulated s per wall s")
    print(f"  plain Python    : {ns_p:8.1f} ns/step   {1e9 / ns_p * 1e-5:8.3f} simulated s per wall s")
    print(f"  speed-up        : {ns_p / ns_c:8.0f} x")
    print(f"  drag vs eqs. 26-29 direct: max relative difference {drag:.2e}")
    print(f"  second process to its first result: {start:.2f} s")
    print(f"  one-step kernel call: {with_arg:6.1f} us with the law as an argument, {bound:6.1f} us built-in"
          f" ({with_arg / bound:.0f} x)")
    print(f"  control law pabst-pd.law: {ns_law:6.1f} ns/step against the built-in pabst-pd {ns_built:6.1f}:"
          f" {ns_law / ns_built:.2f} x")
    print(f"  whole call simulate('pabst-pid', duration=10): {whole:6.1f} simulated s per wall s")
    ok = ns_c <= 40 and drag <= 1e-6 and start < 2
    print(f"  targets (<= 40 ns/step, drag <= 1e-6, start < 2 s): {'met' if ok else 'NOT met'}")
    ok4 = ns_law <= 1.5 * ns_built and whole >= 250
    print(f"  targets of issue 4 (law <= 1.5 x built-in, whole call >= 250 s/s): {'met' if ok4 else 'NOT met'}")


if __name__ == "__main__":
    main()
