"""Helpers of the simulation-core tests."""

import numpy as np

import maglev


def run(preset, duration=None, **overrides):
    """Simulate a preset with dotted overrides given as keyword arguments (dots as '__')."""
    ov = {k.replace("__", "."): v for k, v in overrides.items()}
    return maglev.simulate(preset, duration=duration, overrides=ov)


def tail(result, fraction=0.4):
    """Boolean mask of the last ``fraction`` of a run."""
    t = result.signals["t"]
    return t >= t[-1] - fraction * (t[-1] - t[0])


def assert_finite(result):
    for name, arr in result.signals.items():
        assert np.all(np.isfinite(arr)), f"non-finite values in {name}"
