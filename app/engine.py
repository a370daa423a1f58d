"""The one place the service touches the simulation core.

The service is written against the core's interface (``maglev.load_config``, ``Simulation``,
``simulate``, ``design_report``, ``list_presets``, ``ConfigError``); :func:`default_engine` returns the real
core. Tests may hand ``create_app`` another object with the same attributes.
"""

from __future__ import annotations

from types import ModuleType


def default_engine() -> ModuleType:
    import maglev

    return maglev


def config_error_type(engine) -> type[Exception]:
    err = getattr(engine, "ConfigError", None)
    if err is None:
        from maglev.config import ConfigError as err  # noqa: N813
    return err
