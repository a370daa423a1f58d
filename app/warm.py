"""Warm the compiled engine's cache (``python -m app.warm``): the Docker image runs it at build time.

Runs a short simulation and a design of every preset, so the numba kernels are compiled and cached
(``NUMBA_CACHE_DIR``) before the first student arrives. Prints one line per preset; exit 1 if none ran.

It imports the simulation core only (``maglev``, not the rest of ``app``): the image runs it in the layer
after ``maglev/`` and before ``app/``, so an edit of the service does not compile the kernels again
(~60-120 s of the build on a 2-core machine).
"""

from __future__ import annotations

import sys
import time


def main() -> int:
    import maglev

    ok = 0
    for name in maglev.list_presets():
        t0 = time.perf_counter()
        try:
            cfg = maglev.load_config(name)
            sim = maglev.Simulation(cfg)
            sim.advance(0.01)
            maglev.simulate(cfg, duration=0.01)
            maglev.design_report(cfg).to_json()  # what the live lab's design process runs
            ok += 1
            print(f"warm {name}: {time.perf_counter() - t0:.1f} s", flush=True)
        except Exception as exc:  # one preset that cannot run must not stop the image build
            print(f"warm {name}: FAILED {type(exc).__name__}: {exc}", flush=True)
    try:  # the control-law language's own functions (maglev/lawbuild.py: clip, sign, **), baked with the kernels
        maglev.simulate("pabst-pd", law="e = r - x\nv = clip(-900 * e, -v_max, v_max) + 0 * sign(e) * e ** 2",
                        duration=0.01)
        print("warm law functions: ok", flush=True)
    except Exception as exc:  # noqa: BLE001 - the image works without: a first law compiles them in /tmp
        print(f"warm law functions: FAILED {type(exc).__name__}: {exc}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
