"""One answer specification evaluated: the source it names (:mod:`.sources`, :mod:`.computations`),
then its scale and true/false conversion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from maglev.config import Config, config_value, load_config

from maglev.labs.compute.computations import COMPUTATIONS
from maglev.labs.compute.sources import (AnswerError, design_value, paper_value,
                                         simulate_value)


def evaluate(spec, cfg: Config, duration: float | None = None) -> Any:
    """The value of one :class:`~maglev.labs.schema.AnswerSpec` on ``cfg`` (its ``set`` already applied)."""
    if spec.design is not None:
        val = design_value(cfg, spec.design)
    elif spec.paper_check is not None:
        val = paper_value(cfg, spec.paper_check, spec.field)
    elif spec.simulate is not None:
        val = simulate_value(cfg, spec.simulate, spec.duration or duration, spec.window, spec.f_min)
    else:
        fn = COMPUTATIONS.get(spec.compute)
        if fn is None:
            raise AnswerError(f"compute: unknown computation '{spec.compute}'; registered: {', '.join(sorted(COMPUTATIONS))}")
        try:
            val = fn(cfg, **{k: _setting_arg(cfg, k, v) for k, v in spec.args.items()})
        except TypeError as exc:
            raise AnswerError(f"compute: {spec.compute}: {exc}") from None
        except KeyError as exc:
            raise AnswerError(f"compute: {spec.compute}: the design of this configuration has no {exc}") from None
    if isinstance(val, dict) and set(val) == {"re", "im"}:
        val = complex(val["re"], val["im"])
    if isinstance(val, complex):
        val = abs(val)
    if isinstance(val, (bool, np.bool_)):
        return bool(val)
    if isinstance(val, str):
        return val
    if isinstance(val, (int, float, np.integer, np.floating)):
        v = float(val) * spec.scale
        if not math.isfinite(v):
            raise AnswerError(f"the computed value is {v} (not finite): the configuration does not give this quantity")
        if spec.greater_than is not None or spec.less_than is not None:
            return bool((spec.greater_than is None or v > spec.greater_than)
                        and (spec.less_than is None or v < spec.less_than))
        return v
    if val is None:
        raise AnswerError("the computed value is empty (null): the configuration does not give this quantity")
    raise AnswerError(f"the computed value is a {type(val).__name__}, not a number, text or true/false; "
                      "give a longer path (e.g. '.0' for the first item)")


def _setting_arg(cfg: Config, name: str, value: Any) -> Any:
    """An argument of a computation: ``"@reference.mean"`` is that setting's value in the configuration the
    answer runs on (a student's own, where the worksheet varies it), anything else itself."""
    if not (isinstance(value, str) and value.startswith("@")):
        return value
    try:
        return config_value(cfg, value[1:])
    except KeyError:
        raise AnswerError(f"args.{name} = '{value}': '{value[1:]}' is not a setting of the configuration") from None


def config_with(preset: str, *layers: dict) -> Config:
    merged: dict = {}
    for layer in layers:
        merged.update(layer or {})
    return load_config(preset, overrides=merged)


