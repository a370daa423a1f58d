"""Maglev Lab core: physics, digital control, design from specification, simulation and analysis.

Quick use::

    import maglev
    result = maglev.simulate("pabst-pid", duration=1.0, overrides={"sampling.f0": 4000})
    result.signals["x"], result.metrics["P_ex"]
    report = maglev.design_report(maglev.load_config("pabst-pid"))
    report.paper_check   # printed numbers beside the numbers our code computes
    own = maglev.simulate("pabst-pd", law=maglev.law.example("pabst-pd"))  # a student's controller

No web imports here: the service in ``app/`` builds on this package, never the other way.
"""

from maglev._kernel_cache import use_versioned_cache

use_versioned_cache()  # before any kernel is compiled or loaded (see maglev/_kernel_cache.py)

from maglev.config import Config, ConfigError, list_presets, load_config  # noqa: E402
from maglev.engine import Result, Simulation, signal_units, simulate  # noqa: E402
from maglev import law  # noqa: E402  (the control-law language: maglev.law.from_control, maglev.law.example)


def design_report(cfg: Config):
    """Design report (gains, closed-loop poles, paper check) of a configuration's controller
    (:func:`maglev.report.design_report`)."""
    from maglev.report import design_report as report  # lazy: python-control waits for the first report

    return report(cfg)


__all__ = ["Config", "ConfigError", "Result", "Simulation", "design_report", "law", "list_presets", "load_config",
           "signal_units", "simulate"]
__version__ = "0.1.0"
