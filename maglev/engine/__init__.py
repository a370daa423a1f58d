"""Simulation engine: compiled kernels behind a chunked :class:`Simulation` and a batch :func:`simulate`."""

from maglev.engine.base import Chunk, Model, Result, Simulation, make_model, register, signal_units, simulate

__all__ = ["Chunk", "Model", "Result", "Simulation", "make_model", "register", "signal_units", "simulate"]
