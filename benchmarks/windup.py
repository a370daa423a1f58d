"""Windup of the inner PID, measured: the 20 -> 40 mm step with ``inner.anti_windup`` on and off.

    python benchmarks/windup.py

For each scenario and discretization (1: position form, 2: incremental form), with the anti-windup
on (the lab's default) and off (the textbook without protection), prints: how long v stays at the
limit after the step, the overshoot of x above 40 mm, the peak current and the peak |e_i| before the
first contact, the contacts with the coil and the first one, and P_ei, P_ex over [0.1, 0.6] s.
The worksheet pabst-4 (step ``windup``) asks the pabst-pd rows; ``tests/test_windup.py`` checks them.
"""

from __future__ import annotations

import numpy as np

#: the 20 -> 40 mm step at t = 0.1 s (pabst-2's positions), 0.6 s simulated
STEP = {"reference.kind": "step", "reference.mean": 0.02, "reference.amplitude": 0.02, "reference.step_time": 0.1,
        "reference.prefilter": "first_order", "initial.x": 0.02}
T_STEP, T_END = 0.1, 0.6
#: (name, preset, v_max): the thesis's +-50 V with the PD of pabst-6's first step and with the final
#: PID (which hardly saturates there), and the PID with the limit lowered until it saturates long
SCENARIOS = (("pabst-pd, 50 V", "pabst-pd", 50.0), ("pabst-pid, 50 V", "pabst-pid", 50.0),
             ("pabst-pid, 20 V", "pabst-pid", 20.0))


def overrides(v_max: float, disc: int, anti_windup: bool) -> dict:
    return {**STEP, "limits.v_max": v_max, "inner.discretization": disc, "inner.anti_windup": anti_windup}


def figures(preset: str, v_max: float, disc: int, anti_windup: bool) -> dict:
    import maglev
    from maglev.measurements import MeasureError, measure

    r = maglev.simulate(preset, duration=T_END, overrides=overrides(v_max, disc, anti_windup))
    s = r.signals
    t = s["t"]
    after = t >= T_STEP
    dt = float(t[1] - t[0])
    win = (T_STEP, T_END)
    try:
        t_hit = measure(s, "contact_time", win)
    except MeasureError:
        t_hit = None
    before = (t >= T_STEP) & (t < (t_hit if t_hit is not None else T_END + 1))
    return {
        "saturated_ms": float(np.count_nonzero(np.abs(s["v"][after]) >= v_max) * dt * 1e3),
        "overshoot_mm": float((s["x"][after].max() - 0.04) * 1e3),
        "peak_i": float(np.max(np.abs(s["i"][before]))),
        "peak_e_i": float(np.max(np.abs(s["e_i"][before]))),
        "contacts": int(measure(s, "contacts", win)),
        "contact_time": t_hit,
        "P_ei": measure(s, "P_ei", win),
        "P_ex": measure(s, "P_ex", win),
    }


def main() -> None:
    print(f"20 -> 40 mm step at t = {T_STEP} s, figures over [{T_STEP}, {T_END}] s")
    print(f"{'scenario':16} {'disc':>4} {'aw':>5} {'v sat':>8} {'x over':>8} {'peak i':>7} {'|e_i|':>6}"
          f" {'cont':>4} {'t hit':>6} {'P_ei':>9} {'P_ex':>9}")
    print(f"{'':16} {'':>4} {'':>5} {'[ms]':>8} {'[mm]':>8} {'[A]':>7} {'[A]':>6} {'':>4} {'[s]':>6}"
          f" {'[A^2]':>9} {'[m^2]':>9}")
    for name, preset, v_max in SCENARIOS:
        for disc in (1, 2):
            for aw in (True, False):
                f = figures(preset, v_max, disc, aw)
                hit = f"{f['contact_time']:.3f}" if f["contact_time"] is not None else "-"
                print(f"{name:16} {disc:>4} {'on' if aw else 'off':>5} {f['saturated_ms']:8.1f} {f['overshoot_mm']:8.3f}"
                      f" {f['peak_i']:7.2f} {f['peak_e_i']:6.2f} {f['contacts']:4d} {hit:>6} {f['P_ei']:9.4f}"
                      f" {f['P_ex']:9.2e}")


if __name__ == "__main__":
    main()
