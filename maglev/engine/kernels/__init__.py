"""One compiled kernel per control architecture; importing this package registers them all."""

from maglev.engine.kernels import cascade  # noqa: F401

for _name in ("state_feedback", "ts_fuzzy"):
    try:
        __import__(f"maglev.engine.kernels.{_name}")
    except ModuleNotFoundError as _exc:  # an architecture still being written
        if _exc.name != f"maglev.engine.kernels.{_name}":
            raise
