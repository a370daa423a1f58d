"""The simulation engine: one compiled kernel per control architecture, run whole or chunk by chunk.

An architecture (:class:`Model`) turns a validated :class:`~maglev.config.Config` into a parameter
vector ``P`` and an initial state vector ``S`` and names a compiled kernel::

    rows = kernel(P, S, out, events, n_steps, decim)

The kernel advances ``n_steps`` fixed integration steps, writes one row of ``out`` (columns
:attr:`Model.signals`) every ``decim`` steps, appends events (``[kind, time, value]``) to ``events``
and returns the number of rows written. It stops early, with ``S[STATUS] = diverged``, when a state
leaves the finite range, and never writes a non-finite row. Everything that must survive between
chunks lives in ``S``; so a chunked run gives the same samples as a whole run, and a parameter
change between chunks (a new ``P``) acts without a restart.

The engine knows nothing of sessions or the web: :class:`Simulation` is the object a session holds.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from maglev.config import Config, ConfigError, check_duration, load_config, with_overrides
from maglev.engine import layout as L
from maglev.law import overrides as law_overrides


class Model:
    """Base of an architecture: subclasses set ``signals`` and ``kernel`` and fill P and S."""

    signals: tuple[str, ...] = ()
    units: dict[str, str] = {}  #: signal -> its SI unit ("" for a code such as ``contact``)
    kernel: Callable = None

    def __init__(self, cfg: Config):
        self.cfg = cfg

    def params(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def initial_state(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def carry_state(self, old_S: np.ndarray, old_model: "Model") -> np.ndarray:
        """State to continue from after a parameter change (default: unchanged)."""
        return old_S

    def design(self):  # pragma: no cover - abstract
        """The design report the model's gains come from (state feedback, TS fuzzy). The cascade's model has
        none: its report is assembled above the engine (:func:`maglev.report.design_report`; its paper check
        runs the engine). Ask :func:`maglev.design_report` for any architecture's."""
        raise NotImplementedError

    def run_kernel(self, P, S, out, events, n_steps, decim) -> int:
        """Call the kernel (a model whose kernel takes more than the contract's arguments overrides it)."""
        return type(self).kernel(P, S, out, events, n_steps, decim)

    def describe_status(self, S: np.ndarray, chunk: dict) -> str:
        """A one-word status for the live view: tracking, off_reference, saturated, on_coil, fell, diverged
        (the cascade adds law_stopped: a control law's output was not finite)."""
        if S[L.STATUS] == L.STATUS_DIVERGED:
            return "diverged"
        if S[L.CONTACT] == 1:
            return "on_coil"
        if S[L.CONTACT] == 2:
            return "fell"
        if self.input_saturated(chunk):
            return "saturated"
        return "tracking" if self.near_reference(chunk) else "off_reference"

    def near_reference(self, chunk: dict) -> bool:
        """True when the position is near its reference at the chunk's end: within 1 mm, or within 20 %
        of the reference's amplitude (the current loop alone has no position reference: always True)."""
        x, xr = chunk.get("x"), chunk.get("x_ref")
        if x is None or xr is None or len(x) == 0 or not np.isfinite(xr[-1]):
            return True
        if self.cfg.current_loop_only:
            return True
        band = max(1e-3, 0.2 * abs(self.cfg.reference.amplitude))
        return bool(abs(x[-1] - xr[-1]) <= band)

    def input_saturated(self, chunk: dict) -> bool:
        """True when the input sat at its limit over most of the chunk (default: the coil voltage)."""
        v = chunk.get("v")
        vmax = self.cfg.limits.v_max
        return v is not None and len(v) > 0 and 2 * np.count_nonzero(np.abs(v) >= vmax * (1 - 1e-9)) > len(v)


_REGISTRY: dict[str, Callable[[Config], Model]] = {}


def register(architecture: str):
    def deco(cls):
        _REGISTRY[architecture] = cls
        return cls
    return deco


def _model_class(cfg: Config) -> type[Model]:
    if cfg.architecture not in _REGISTRY:
        # one module per architecture, imported on first use: the cascade never pays for cvxpy
        importlib.import_module(f"maglev.engine.kernels.{cfg.architecture}")
    try:
        return _REGISTRY[cfg.architecture]
    except KeyError:
        raise ConfigError([f"architecture: '{cfg.architecture}' has no engine (known: {', '.join(sorted(_REGISTRY))})"]) from None


def make_model(cfg: Config) -> Model:
    return _model_class(cfg)(cfg)


def signal_units(cfg: Config) -> dict[str, str]:
    """The SI unit of each signal of ``cfg``'s architecture (no design is run)."""
    return dict(_model_class(cfg).units)


@dataclass
class Chunk:
    """Samples produced by one call of :meth:`Simulation.advance`.

    ``rows`` holds the same samples as one array, a row per sample and a column per signal in the
    model's order (``signals`` are its columns); a live record appends it in one copy.
    """

    signals: dict[str, np.ndarray]
    events: list[dict]
    status: str
    time: float
    rows: np.ndarray

    def __len__(self) -> int:
        return len(self.signals.get("t", ()))


@dataclass(frozen=True)
class Prepared:
    """A change of a running simulation, built and not yet in place (:meth:`Simulation.prepare`)."""

    base: Config  #: the configuration it was built from
    cfg: Config
    model: Model
    P: np.ndarray


class Simulation:
    """A running simulation that advances chunk by chunk and takes parameter changes between chunks.

    >>> sim = Simulation(load_config("pabst-pid"))
    >>> chunk = sim.advance(0.05)        # 50 ms of simulated time
    >>> sim.update({"sampling.f0": 4000})  # acts from the next chunk on, no restart
    """

    def __init__(self, cfg: Config):
        self.cfg = cfg
        self.model = make_model(cfg)
        self.P = self.model.params()
        self.S = self.model.initial_state()
        self._events = np.zeros((L.MAX_EVENTS, 3))

    # -- properties -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.S[L.T])

    @property
    def diverged(self) -> bool:
        return self.S[L.STATUS] == L.STATUS_DIVERGED

    @property
    def signals(self) -> tuple[str, ...]:
        return self.model.signals

    @property
    def decimation(self) -> int:
        return max(1, int(round(1.0 / (self.cfg.output.sample_rate * self.cfg.integration.dt))))

    # -- control ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state of the current configuration."""
        self.S = self.model.initial_state()

    def update(self, overrides: dict[str, Any]) -> Config:
        """Apply dotted overrides to the running simulation; raises ConfigError and changes nothing on bad input."""
        return self.commit(self.prepare(overrides))

    def prepare(self, overrides: dict[str, Any]) -> Prepared:
        """What ``overrides`` make of the running simulation (configuration, model, parameters), built
        without touching it: the slow part of :meth:`update` (a control law's compile, a design), which
        a live session runs while its frames go on; :meth:`commit` puts it in place."""
        new_cfg = with_overrides(self.cfg, overrides)
        model = make_model(new_cfg)
        return Prepared(self.cfg, new_cfg, model, model.params())

    def commit(self, prepared: Prepared) -> Config:
        """Put a :meth:`prepare`'d change in place, the state carried over; ValueError when the
        configuration changed since it was prepared (prepare it again)."""
        if prepared.base is not self.cfg:
            raise ValueError("commit: the configuration changed since this change was prepared")
        self._swap(prepared.cfg, prepared.model, prepared.P)
        return prepared.cfg

    def replace_config(self, new_cfg: Config) -> None:
        new_model = make_model(new_cfg)
        self._swap(new_cfg, new_model, new_model.params())

    def _swap(self, new_cfg: Config, new_model: Model, new_P: np.ndarray) -> None:
        if new_cfg.architecture != self.cfg.architecture or new_cfg.plant.model != self.cfg.plant.model:
            new_S = new_model.initial_state()
        else:
            new_S = new_model.carry_state(self.S.copy(), self.model)
        self.cfg, self.model, self.P, self.S = new_cfg, new_model, new_P, new_S

    def advance(self, seconds: float) -> Chunk:
        """Simulate ``seconds`` more (rounded to whole integration steps) and return the new samples."""
        if not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"advance: seconds must be a finite number >= 0 (got {seconds!r})")
        dt = self.cfg.integration.dt
        n_steps = int(round(seconds / dt))
        decim = self.decimation
        rows_max = n_steps // decim + 2
        out = np.empty((rows_max, len(self.model.signals)))
        self.S[L.N_EVENTS] = 0.0
        rows = 0
        if n_steps > 0 and not self.diverged:
            rows = int(self.model.run_kernel(self.P, self.S, out, self._events, n_steps, decim))
        n_ev = int(min(self.S[L.N_EVENTS], L.MAX_EVENTS))
        events = [{"kind": L.EVENT_NAMES.get(int(k), str(int(k))), "t": float(t), "value": float(v)}
                  for k, t, v in self._events[:n_ev]]
        block = out[:rows]  # ``out`` is this call's own: its columns are handed out without a copy
        sig = {name: block[:, j] for j, name in enumerate(self.model.signals)}
        status = self.model.describe_status(self.S, sig)
        return Chunk(signals=sig, events=events, status=status, time=self.time, rows=block)

    # -- results ----------------------------------------------------------------------------
    def metrics(self) -> dict[str, float]:
        """Signal powers (eq. 80) over [metrics.t_start, now] and the event counters."""
        T = self.S[L.ACC_T]
        inv = 1.0 / T if T > 0 else 0.0
        return {
            "P_ex": float(self.S[L.ACC_EX] * inv),
            "P_ei": float(self.S[L.ACC_EI] * inv),
            "P_fd": float(self.S[L.ACC_FD] * inv),
            "P_ea": float(self.S[L.ACC_EA] * inv),
            "power_window": float(T),
            "contacts": int(self.S[L.N_CONTACT]),
            "fell": int(self.S[L.N_FELL]),
            "diverged": bool(self.diverged),
            "t_diverged": float(self.S[L.T_DIVERGED]) if self.diverged else None,
            "samples": int(self.S[L.N_SAMPLES]),
            "saturated_fraction": float(self.S[L.N_SATURATED] / self.S[L.N_SAMPLES]) if self.S[L.N_SAMPLES] else 0.0,
        }


@dataclass
class Result:
    """A whole run: ``signals`` (name -> array, SI units), ``metrics``, ``events`` and the config."""

    config: Config
    signals: dict[str, np.ndarray]
    metrics: dict[str, Any]
    events: list[dict] = field(default_factory=list)
    status: str = "tracking"


def simulate(preset_or_config: str | Config, duration: float | None = None,
             overrides: dict[str, Any] | None = None, chunk: float | None = None,
             law: str | None = None, law_output: str | None = None) -> Result:
    """Run a preset (by name) or a Config for ``duration`` seconds (default: the config's own).

    ``chunk`` splits the run into pieces of that many seconds (the result is the same). ``law`` is
    the text of a control law (:mod:`maglev.law`; :func:`maglev.law.from_control` writes one from
    python-control systems) that replaces the digital controller; ``law_output`` is what it sets,
    ``"v"`` or ``"u"`` (default: v if the text sets v, else u).
    """
    if law is not None:
        overrides = {**(overrides or {}), **law_overrides(law, law_output)}
    if isinstance(preset_or_config, Config):
        cfg = with_overrides(preset_or_config, overrides) if overrides else preset_or_config
    else:
        cfg = load_config(preset_or_config, overrides=overrides)
    if duration is None:
        duration = cfg.duration
    check_duration(duration)
    sim = Simulation(cfg)
    if chunk is None:
        pieces = [sim.advance(duration)]
    else:
        n = int(math.ceil(duration / chunk - 1e-9))
        steps_total = int(round(duration / cfg.integration.dt))
        steps_chunk = int(round(chunk / cfg.integration.dt))
        pieces = []
        done = 0
        for _ in range(n):
            k = min(steps_chunk, steps_total - done)
            pieces.append(sim.advance(k * cfg.integration.dt))
            done += k
    # each signal a contiguous array of its own (the chunk's columns are strided views of its rows: a
    # caller's .view() or a buffer handed to C needs them contiguous), ~14 ms of a 10 s pabst-pid run
    signals = {name: np.concatenate([p.signals[name] for p in pieces]) for name in sim.signals}
    events = [e for p in pieces for e in p.events]
    from maglev.analysis import run_metrics  # lazy: scipy.fft (~0.25 s) waits for the first run's metrics

    metrics = sim.metrics()
    metrics.update(run_metrics(signals, cfg))
    return Result(config=cfg, signals=signals, metrics=metrics, events=events, status=pieces[-1].status)
