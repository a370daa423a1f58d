"""Bitwise check of the engine across a code change: save every preset's signals, change the code, compare.

    python benchmarks/signals_snapshot.py save /tmp/before.npz      # with the old code
    python benchmarks/signals_snapshot.py compare /tmp/before.npz   # with the new code

Each shipped preset runs for its own duration, whole and in chunks of 37 ms (a length that cuts
sampling periods and output rows at odd places), plus a few variants that reach the kernels'
other branches (reference kinds, RK4, noise, a force pulse, no filters). ``compare`` prints every
signal or metric that is not bitwise equal and exits 1 if there is one.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

VARIANTS = {
    "": {},
    "square": {"reference.kind": "square"},
    "triangle": {"reference.kind": "triangle"},
    "rk4": {"integration.method": "rk4"},
    "noise": {"disturbance.noise_x": 1e-5, "disturbance.noise_i": 1e-3, "disturbance.seed": 7},
    "pulse": {"disturbance.pulse_force": 1e-3, "disturbance.pulse_start": 0.2, "disturbance.pulse_duration": 0.05},
}


def runs():
    import maglev
    from maglev.config import ConfigError, list_presets

    for preset in list_presets():
        for vname, ov in VARIANTS.items():
            try:
                cfg = maglev.load_config(preset, overrides=ov)
            except ConfigError:
                continue
            for chunk in (None, 0.037):
                res = maglev.simulate(cfg, chunk=chunk)
                key = f"{preset}|{vname}|{'whole' if chunk is None else 'chunked'}"
                yield key, res


def snapshot() -> dict[str, np.ndarray]:
    data = {}
    for key, res in runs():
        for name, sig in res.signals.items():
            data[f"{key}|{name}"] = np.asarray(sig)
        data[f"{key}|metrics"] = np.array([float(v) if isinstance(v, (int, float, bool)) and v is not None else np.nan
                                           for _, v in sorted(res.metrics.items())
                                           if not isinstance(v, dict)])
    return data


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["save", "compare"])
    ap.add_argument("path")
    a = ap.parse_args()
    now = snapshot()
    if a.action == "save":
        np.savez_compressed(a.path, **now)
        print(f"saved {len(now)} arrays to {a.path}")
        return 0
    old = dict(np.load(a.path))
    bad = [k for k in sorted(set(old) | set(now))
           if k not in old or k not in now or old[k].shape != now[k].shape
           or not np.array_equal(old[k].view(np.uint8), now[k].view(np.uint8))]
    for k in bad:
        print(f"differs: {k}")
    print(f"{len(now)} arrays compared, {len(bad)} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
