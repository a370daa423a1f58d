"""Computations of the digital implementation's effects (worksheet ``pabst-4b-efeitos-digitais``): the
converters' step and rounding error, a first-order estimate of what the rounding puts on the voltage, and
the ratio of a design figure or a measurement between two settings (noise amplification as f0 rises).

Registered in :data:`maglev.labs.compute.computations.COMPUTATIONS` by importing this module there; the
formulas live in :mod:`maglev.analysis` (converters) and :mod:`maglev.design.cascade` (the PID's q0).
"""

from __future__ import annotations

from maglev.analysis import converter_span, quantization_rms, quantization_step
from maglev.config import Config, ConfigError, with_overrides
from maglev.labs.compute.computations import computation
from maglev.labs.compute.sources import AnswerError, cached_design, cached_simulate, design_value
from maglev.measurements import MeasureError, measure


def _span(cfg: Config, quantity: str) -> float:
    try:
        return converter_span(cfg, quantity)
    except ValueError as exc:
        raise AnswerError(str(exc)) from None


def _bits(cfg: Config, bits: int | None, quantity: str) -> int:
    b = int(bits if bits is not None else (cfg.digital.dac_bits if quantity == "v" else cfg.digital.adc_bits))
    if not 1 <= b <= 24:
        raise AnswerError(f"bits must be 1 to 24 (got {b}); the configuration's converter is ideal (0 bits)"
                          " unless bits is given")
    return b


@computation("converter_step")
def _step(cfg, quantity: str = "i", bits: int | None = None):
    """One code (LSB) of the converter of x [m], i [A] (ADC) or v [V] (DAC): its span / 2^bits."""
    return quantization_step(_span(cfg, quantity), _bits(cfg, bits, quantity))


@computation("converter_error_rms")
def _err_rms(cfg, quantity: str = "i", bits: int | None = None):
    """RMS rounding error of that converter, step / sqrt(12) (the signal moving over many codes)."""
    return quantization_rms(_step(cfg, quantity, bits))


@computation("quantization_voltage_estimate")
def _v_estimate(cfg, bits: int | None = None):
    """q0 x the RMS rounding error of the current's ADC [V]: the voltage noise if each sample's rounding
    reached v only through the inner PID's first coefficient (eq. 43; a first-order estimate)."""
    q0 = cached_design(cfg).gains["inner"]["q"][0]
    return abs(q0) * _err_rms(cfg, "i", bits)


def _at(cfg: Config, key: str, value) -> Config:
    try:
        return with_overrides(cfg, {key: value})
    except ConfigError as exc:
        raise AnswerError(f"{key} = {value!r}: {exc}") from None


@computation("design_ratio")
def _design_ratio(cfg, path: str, key: str, a: float, b: float):
    """A design report's number (path, e.g. gains.inner.q.0) with key = b over the same with key = a."""
    num, den = design_value(_at(cfg, key, b), path), design_value(_at(cfg, key, a), path)
    if isinstance(num, bool) or not isinstance(num, (int, float)) or not isinstance(den, (int, float)) or den == 0:
        raise AnswerError(f"design_ratio: {path} is not a nonzero number here")
    return float(num) / float(den)


@computation("measure_ratio")
def _measure_ratio(cfg, what: str, key: str, a: float, b: float, t0: float = 0.0, t1: float | None = None,
                   duration: float | None = None):
    """A measurement of the run (what, e.g. std(v), over [t0, t1] s) with key = b over the same with key = a."""
    vals = []
    for value in (b, a):
        c = _at(cfg, key, value)
        res = cached_simulate(c, duration)
        end = t1 if t1 is not None else float(res.signals["t"][-1])
        try:
            vals.append(measure(res.signals, what, (float(t0), float(end))))
        except MeasureError as exc:
            raise AnswerError(f"measure_ratio: {exc}") from None
    if vals[1] == 0:
        raise AnswerError(f"measure_ratio: {what} is 0 with {key} = {a!r}")
    return vals[0] / vals[1]
