"""The cascade as the engine runs it, linearized: margins and poles of the loop as built.

The design of :mod:`maglev.design.cascade` analyses the outer loop on ``1/s^2`` (the inner loop and the
feedback linearization taken as perfect) and the inner loop on ``G_vi H_f``. The kernel
(:mod:`maglev.engine.kernels.cascade`) runs more than that: the x filter before sampling (section 3.2.2),
the anti-aliasing filter on the current, sampling with a held voltage, the discrete PID forms, the
feedback linearization of eq. 36 evaluated on the *filtered* x, and where set, one sample of computation
delay. This module writes that loop down, linearized about the equilibrium ``x_e``, and answers the
design's questions on it.

Small-signal model (``x_e``, ``c = 0``, ``i_e = x_e sqrt((m g - f_e)/k)``, eq. 60), continuous part with
the voltage held over each period ``T_0``::

    dx'   = dc
    dc'   = (2 k i_e^2 / (m x_e^3)) dx - (2 k i_e / (m x_e^2)) di - (3 pi eta D / m) dc     (58)
    di'   = (dv - R di + 2 k i_e dc / x_e^2) / L(x_e)                                       (59)
    di_f' = (di - di_f) / tau_f          (anti-aliasing filter, when on)
    dx_f' = (dx - dx_f) / tau_x          (x filter, when on)

discretized exactly (zero-order hold) at ``T_0``; the controllers at the sampling instants::

    u      = C_o(z) (r - x_s)                               outer PID (velocity form)
    i_ref  = x_s sqrt(-m_c u / k_c)                         eq. 36, linearized:
    di_ref = (i_e / x_e) dx_s - (m_c x_e^2 / (2 k_c i_e)) du
    v      = z^-d C_i(z) (i_ref - i_s)                      inner PID, d = 1 with digital.delay

with ``x_s``, ``i_s`` the filtered signals where the filters are on. Left out, because they are not
linear: saturation of ``v`` (the margins hold while it does not saturate), the converters' rounding,
noise and jitter. The integration step's own discretization of the two filters (an exponential per step)
is taken as continuous: at ``h = 10 us`` it differs by ``h / (2 tau)`` = 0.1 % of ``tau_x``.

:func:`as_built` returns, for the outer and the inner loop broken at the controller's output, the
gain and phase margins and the crossover of the sampled loop (discrete, at ``T_0``) and of the same loop
without sampling (continuous filters and controllers: the loop "before sampling", the comparison the
thesis's continuous design invites); the closed loop's poles in z and as ``s = ln(z) / T_0``, the
dominant pair's damping, and the 2 % settling time of the sampled closed loop's step from x_ref (the
prefilter left out, as in the design's own step figures).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg as sl
from scipy.optimize import least_squares

from maglev import law as law_lang
from maglev.design import loop
from maglev.design.cascade import compensator_model
from maglev.design.report import pt_number


@dataclass
class LoopFigures:
    """One loop's margins (the loop broken at its controller's output)."""

    phase_margin_deg: float
    gain_margin_db: float
    crossover_hz: float  #: where |L| = 1
    phase_crossover_hz: float  #: where the phase is -180 degrees (nan: none)

    def as_dict(self) -> dict:
        return {"phase_margin_deg": self.phase_margin_deg, "gain_margin_db": self.gain_margin_db,
                "crossover_hz": self.crossover_hz, "phase_crossover_hz": self.phase_crossover_hz}


@dataclass
class AsBuilt:
    """The loop as the engine runs it (module text)."""

    what: list = field(default_factory=list)  #: the parts included, ``{"pt", "en"}`` each (x filter, delay, ...)
    outer_sampled: LoopFigures | None = None
    outer_continuous: LoopFigures | None = None
    inner_sampled: LoopFigures | None = None
    poles_z: list = field(default_factory=list)  #: the sampled closed loop, largest |z| first
    poles_s: list = field(default_factory=list)  #: the same, s = ln(z) / T0, slowest first
    outer_pair: complex | None = None  #: the closed loop's pair nearest the design's dominant pair (upper half)
    dominant_zeta: float = float("nan")  #: its damping
    dominant_hz: float = float("nan")  #: the dominant pair's natural frequency |s| / (2 pi)
    stable: bool = True
    step: dict = field(default_factory=dict)  #: loop.step_figures of x / x_ref (no prefilter, as the design's)
    law: dict | None = None  #: the student's law in the loop: ``{"output": "u" | "v", "linear": bool}``

    def as_dict(self) -> dict:
        out = {"what": list(self.what), "poles_z": list(self.poles_z), "poles_s": list(self.poles_s), "law": self.law,
               "outer_pair": self.outer_pair,
               "dominant_zeta": self.dominant_zeta, "dominant_hz": self.dominant_hz, "stable": self.stable,
               "step": dict(self.step)}
        for name in ("outer_sampled", "outer_continuous", "inner_sampled"):
            f = getattr(self, name)
            out[name] = f.as_dict() if f is not None else None
        return out


def _figures(L) -> LoopFigures:
    m = loop.margins(L)
    gm = m["gain_margin"]
    return LoopFigures(phase_margin_deg=m["phase_margin_deg"],
                       gain_margin_db=float(20 * math.log10(gm)) if math.isfinite(gm) and gm > 0 else float("inf"),
                       crossover_hz=m["w_gain_crossover"] / (2 * math.pi),
                       phase_crossover_hz=m["w_phase_crossover"] / (2 * math.pi))


def plant_model(p, x_e: float, tau_f: float | None, tau_x: float | None):
    """The linearized plant with its filters: input ``v``; outputs ``x_s`` (x filtered where ``tau_x``),
    ``i_s`` (i filtered where ``tau_f``) and ``x``. A python-control StateSpace (continuous)."""
    i_e = p.i_e(x_e)
    Lx = p.L(x_e)
    n = 3 + (tau_f is not None) + (tau_x is not None)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0, 1] = 1.0
    A[1, 0] = 2 * p.k * i_e ** 2 / (p.m * x_e ** 3)
    A[1, 1] = -p.stokes_pole  # Morrison's quadratic part has no slope at c = 0
    A[1, 2] = -2 * p.k * i_e / (p.m * x_e ** 2)
    A[2, 1] = 2 * p.k * i_e / (x_e ** 2 * Lx)
    A[2, 2] = -p.R / Lx
    B[2, 0] = 1.0 / Lx
    C = np.zeros((3, n))
    C[2, 0] = 1.0
    k = 3
    if tau_f is not None:
        A[k, 2], A[k, k] = 1.0 / tau_f, -1.0 / tau_f
        C[1, k] = 1.0
        k += 1
    else:
        C[1, 2] = 1.0
    if tau_x is not None:
        A[k, 0], A[k, k] = 1.0 / tau_x, -1.0 / tau_x
        C[0, k] = 1.0
    else:
        C[0, 0] = 1.0
    return ct.ss(A, B, C, np.zeros((3, 1)), inputs=["v"], outputs=["xs", "is", "x"], name="plant")


def linearization_gains(p, x_e: float, comp_m: float, comp_k: float) -> tuple[float, float]:
    """``(d i_ref / d x_s, d i_ref / d u)`` of eq. 36 at the equilibrium (``u_e`` that gives ``i_e``)."""
    i_e = p.i_e(x_e)
    return i_e / x_e, -comp_m * x_e ** 2 / (2 * comp_k * i_e)


def _system(p, x_e, d, cfg, comp, sampled: bool, open_at: str | None, law=None):
    """The closed cascade as one python-control system (``open_at``: "u" or "v" broken there, the loop's
    input ``<name>_in`` and its output ``<name>``; None: closed, input r, output x). ``law``: the block of
    :func:`law_block` in place of the outer PID (a law that sets u) or of the whole controller (one that sets v)."""
    tau_f = d.inner_gains["tau_f"] if cfg.inner.anti_aliasing else None
    tau_x = d.tau_x if (cfg.outer.x_filter and d.outer is not None) else None
    P = plant_model(p, x_e, tau_f, tau_x)
    T0 = cfg.sampling.T0
    ax, au = linearization_gains(p, x_e, *comp)
    g = d.inner_gains
    if sampled:
        P = ct.c2d(P, T0, method="zoh")
        # minreal: a PD in the velocity form is (q0 + q1 z^-1 + q2 z^-2) / (1 - z^-1) with a zero at z = 1 too; the
        # cancelled pair would stay in the loop's state space as a pole on the unit circle
        Co = _io(_minreal(ct.tf(list(d.outer_pid.num), list(d.outer_pid.den), T0)), inputs="ex", outputs="u", name="Co")
        Ci = _io(_minreal(d.inner_pid.tf()), inputs="ei", outputs="vc", name="Ci")
        dly = ct.tf([1.0], [1.0, 0.0], T0) if cfg.digital.delay else ct.tf([1.0], [1.0], T0)
        dt = T0
    else:
        o = d.outer
        Co = _io(_pid_s(o.kp, o.ti, o.td, tau_d=T0 / 10), inputs="ex", outputs="u", name="Co")
        Ci = _io(_pid_s(g["kp"], g["ti"], g["td"], tau_d=T0 / 10), inputs="ei", outputs="vc", name="Ci")
        dly = ct.tf([1.0], [1.0])
        dt = 0
    D = _io(dly, inputs="vc", outputs="v", name="delay")
    lin = ct.ss([], [], [], [[ax, au]], inputs=["xs", "ui"], outputs=["iref"], name="lin", dt=dt)
    e_o = ct.summing_junction(inputs=["r", "-xs"], output="ex", name="e_o", dt=dt)
    e_i = ct.summing_junction(inputs=["iref", "-is"], output="ei", name="e_i", dt=dt)
    if open_at == "v_down":  # what a controller that sets v drives: the (held, delayed) voltage to xs and is
        vin = ct.summing_junction(inputs=["vc_in"], output="vc", name="vin", dt=dt)
        return connect([P, D, vin], ["vc_in"], ["xs", "is"])
    if open_at == "u_down":  # what a controller that sets u drives: eq. 36, the inner PID, the plant
        ui = ct.summing_junction(inputs=["u_in"], output="ui", name="ui", dt=dt)
        return connect([P, Ci, D, lin, e_i, ui], ["u_in"], ["xs", "is"])
    if law is not None and law.output_labels == ["vc"]:  # the law is the whole controller
        if open_at == "v":
            vin = ct.summing_junction(inputs=["v_in"], output="v", name="vin", dt=dt)
            return connect([P, law, _io(dly, inputs="vc", outputs="v_out", name="delay"), vin], ["v_in"], ["v_out"])
        return connect([P, law, D], ["r"], ["x"])
    outer = [Co, e_o] if law is None else [law]  # a law that sets u: eq. 36 and the configured inner PID do the rest
    if open_at == "u":
        ui = ct.summing_junction(inputs=["u_in"], output="ui", name="ui", dt=dt)
        sysins, sysouts = ["u_in"], ["u"]
        blocks = [P, *outer, Ci, D, lin, e_i, ui]
    elif open_at == "v":  # the current loop alone: u held at its equilibrium (the outer PID not acting)
        ui = ct.summing_junction(inputs=["u_hold"], output="ui", name="ui", dt=dt)
        D2 = _io(dly, inputs="vc", outputs="v_out", name="delay")
        vin = ct.summing_junction(inputs=["v_in"], output="v", name="vin", dt=dt)
        sysins, sysouts = ["v_in"], ["v_out"]
        blocks = [P, Ci, D2, lin, e_i, ui, vin]
    else:
        ui = ct.summing_junction(inputs=["u"], output="ui", name="ui", dt=dt)
        sysins, sysouts = ["r"], ["x"]
        blocks = [P, *outer, Ci, D, lin, e_i, ui]
    return connect(blocks, sysins, sysouts)  # r (or u_hold) at rest: the loop from the break's input to its output


def connect(blocks, inputs: list[str], outputs: list[str]):
    """Linear blocks joined by signal name: each block input driven by the block output of the same name,
    ``inputs`` the system's inputs, any other undriven input held at zero; ``outputs`` picked by name.

    ``control.interconnect`` does the same (and a test checks the two agree), through its nonlinear
    machinery: 3-6 ms a system here against 0,9 ms by this algebra (``y = C x + D u``, ``u = Q y + R w``, so
    ``y = (I - D Q)^-1 (C x + D R w)``), and as_built asks for four systems on every design."""
    As, Bs, Cs, Ds = zip(*((np.atleast_2d(b.A), np.atleast_2d(b.B), np.atleast_2d(b.C), np.atleast_2d(b.D))
                           for b in blocks))

    A, B, C, D = (sl.block_diag(*m) for m in (As, Bs, Cs, Ds))
    ins = [n for b in blocks for n in b.input_labels]
    outs = [n for b in blocks for n in b.output_labels]
    Q = np.zeros((len(ins), len(outs)))
    R = np.zeros((len(ins), len(inputs)))
    for j, name in enumerate(ins):
        if name in outs:
            Q[j, outs.index(name)] = 1.0
        elif name in inputs:
            R[j, inputs.index(name)] = 1.0
    M = np.linalg.inv(np.eye(len(outs)) - D @ Q)
    S = np.zeros((len(outputs), len(outs)))
    for k, name in enumerate(outputs):
        S[k, outs.index(name)] = 1.0
    Ac = A + B @ Q @ M @ C
    Bc = B @ (Q @ M @ D @ R + R)
    return ct.ss(Ac, Bc, S @ M @ C, S @ M @ D @ R, blocks[0].dt, inputs=inputs, outputs=outputs)


SETTLE_SECONDS = 2.0  #: [s] the longest :func:`law_block` lets the loop with a law run to find its rest


def law_block(cfg, p, d, x_e: float, comp, rel: float = 1e-6):
    """The student's law (``cfg.law``) as a discrete linear block at ``T0``: inputs ``xs``, ``is``, ``r``, output
    ``u`` (a law that sets u) or ``vc`` (one that sets v); whether the law is linear; and the position ``x_op``
    where the loop with it comes to rest with the reference at ``x_e`` (``x_e`` for a law with integral action;
    None where no rest was found: a nonlinear law's loop about its declared states is not the loop that runs).

    The law runs as plain Python (:func:`maglev.law.python_law`, the same source numba compiles) and is
    differentiated by central differences about the loop's rest: the sampled loop run with the law and the rest
    linearized at ``x_e`` until it settles (at most :data:`SETTLE_SECONDS`), then polished by least squares
    (the states repeat, the output holds ``i_e(x_op)``, the reference at ``x_e``). A law that is linear and
    time-invariant (``maglev.law.from_control``'s) gives its own matrices; for another the derivatives differ at a second point (1 mm, 0,1 A, the states moved,
    ``t`` = 1 s) by more than ``rel``, and ``linear`` is False: the loop about that point."""
    law, fn = law_lang.python_law(cfg.law.source, cfg.law.output)
    params = law_lang.parameters(cfg, p, comp)
    down = _system(p, x_e, d, cfg, comp, sampled=True, open_at="v_down" if law.output == "v" else "u_down")
    base = {"x": x_e, "i": p.i_e(x_e), "r": x_e, "t": 0.0, **params}
    inp0 = np.array([float(base[n]) for n in law_lang.INPUTS])
    s0 = np.array(law.initial_state(params), dtype=float)
    n = s0.size
    at = (0, 1, 2)  # x, i, r in the law's input vector

    def f(z: np.ndarray, inp: np.ndarray) -> np.ndarray:
        """(output, next states) of one sample from inputs ``inp`` (x, i, r set from ``z[:3]``) and states ``z[3:]``."""
        v = inp.copy()
        v[list(at)] = z[:3]
        S = np.zeros(law_lang.PY_STATE_BASE + n)
        S[law_lang.PY_STATE_BASE:] = z[3:]
        y = fn(v, S)
        return np.concatenate([[y], S[law_lang.PY_STATE_BASE:]])

    def jacobian(z0: np.ndarray, inp: np.ndarray) -> np.ndarray:
        cols = []
        for j, h in enumerate(steps):
            e = np.zeros_like(z0)
            e[j] = h
            cols.append((f(z0 + e, inp) - f(z0 - e, inp)) / (2 * h))
        return np.array(cols).T  # rows: y, s_next; columns: x, i, r, states

    def settle(z: np.ndarray) -> np.ndarray:
        """The law in the sampled loop, the rest of it linearized at x_e (``down``), from the sphere at rest at x_e
        and the law's initial states, as a run starting at the reference would begin: the states where it
        comes to rest (the start for the solver below, away from the kinks of a law's min, clip or sqrt)."""
        A, B, C = (np.asarray(m, dtype=float) for m in (down.A, down.B, down.C))
        w = np.zeros(A.shape[0])
        y_e = p.R * p.i_e(x_e) if law.output == "v" else -comp[1] * p.i_e(x_e) ** 2 / (comp[0] * x_e ** 2)
        vmax = cfg.limits.v_max
        still = 0
        for _ in range(int(SETTLE_SECONDS * cfg.sampling.f0)):
            dxs, dis = C @ w
            out = f(np.concatenate([[z[0] + dxs, z[1] + dis, x_e], z[3:]]), inp0)
            y = min(max(out[0], -vmax), vmax) if law.output == "v" else min(out[0], 0.0)
            if not (np.all(np.isfinite(out)) and abs(dxs) < 15e-3):
                return z  # the loop about x_e does not hold the sphere: no rest to start from
            moved = float(np.max(np.abs(out[1:] - z[3:]) / np.maximum(1.0, np.abs(z[3:])), initial=0.0))
            z = np.concatenate([z[:3], out[1:]])
            w = A @ w + B[:, 0] * (y - y_e)
            still = still + 1 if moved < 1e-12 and abs(dxs) < 1e-10 else 0
            if still > 50:
                break
        return z

    def rest(q: np.ndarray) -> np.ndarray:
        """At rest with the sphere at ``x = q[0]``: the states repeat, and the output holds i = i_e(x) (v = R i;
        or u such that eq. 36 asks for i_e), the reference at x_e. Zero at the loop's equilibrium."""
        x = float(q[0])
        i = p.i_e(x)
        y_rest = p.R * i if law.output == "v" else -comp[1] * i ** 2 / (comp[0] * x ** 2)
        got = f(np.concatenate([[x, i, x_e], q[1:]]), inp0)
        return np.concatenate([[(got[0] - y_rest) / max(1.0, abs(y_rest))], (got[1:] - q[1:]) / np.maximum(1.0, np.abs(q[1:]))])

    # the states of the loop at rest (an integrator's or a previous output's: the initial zeros would
    # linearize eq. 36's square root at u = 0); a linear law's matrices do not depend on them
    with np.errstate(all="ignore"):
        s_run = settle(np.concatenate([[x_e, p.i_e(x_e), x_e], s0]))[3:]
        sol = least_squares(rest, np.concatenate([[x_e], s_run]), x_scale=np.concatenate([[1e-3], np.maximum(1.0, np.abs(s_run))]),
                            bounds=(np.concatenate([[p.x_min], np.full(n, -np.inf)]), np.full(n + 1, np.inf)))
    x_op = float(sol.x[0])
    at_rest = bool(sol.success and np.all(np.isfinite(sol.x)) and float(np.max(np.abs(sol.fun), initial=0)) < 1e-6)
    s_op = sol.x[1:] if at_rest else s0
    steps = np.concatenate([[1e-7, 1e-5, 1e-7], 1e-6 * np.maximum(1.0, np.abs(s_op))])
    z0 = np.concatenate([[x_op, p.i_e(x_op), x_e], s_op])
    with np.errstate(all="ignore"):
        J = jacobian(z0, inp0)
        far = inp0.copy()
        far[3] = 1.0
        J2 = jacobian(z0 + np.concatenate([[1e-3, 0.1, 1e-3], 0.1 * np.maximum(1.0, np.abs(s_op))]), far)
    if not np.all(np.isfinite(J)):
        raise ValueError("the law's output is not finite about the equilibrium")
    linear = at_rest and bool(np.all(np.isfinite(J2)) and np.max(np.abs(J2 - J)) <= rel * max(1.0, float(np.max(np.abs(J)))))
    Dm, Cm = J[:1, :3], J[:1, 3:]
    Bm, Am = J[1:, :3], J[1:, 3:]
    out = "u" if law.output == "u" else "vc"
    blk = ct.ss(Am.reshape(n, n), Bm.reshape(n, 3), Cm.reshape(1, n), Dm, cfg.sampling.T0,
                inputs=["xs", "is", "r"], outputs=[out], name="law")
    return blk, linear, x_op if at_rest else None


def _minreal(sys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ct.minreal(sys, tol=1e-9, verbose=False)


def _io(sys, **names):
    """A transfer function as an I/O system with named signals (python-control 0.10: ``ct.tf2ss``)."""
    return ct.tf2ss(sys, **names)


def _pid_s(kp: float, ti: float | None, td: float, tau_d: float):
    """Eq. 39's PID in s, the derivative with a lag ``tau_d`` (one tenth of T0: proper, and off the band)."""
    s = ct.tf("s")
    c = kp * (1 + td * s / (tau_d * s + 1))
    if ti is not None:
        c = c + kp / (ti * s)
    return c


def as_built(cfg, p, d) -> AsBuilt:
    """The cascade of ``cfg`` (designed as ``d``: :class:`maglev.design.cascade.CascadeDesign`) as the engine
    runs it, linearized at the reference's mean (else the design's x_e)."""
    out = AsBuilt()
    if d.outer is None or d.outer_pid is None:
        return out
    x_e = float(getattr(cfg.reference, "mean", None) or cfg.inner.design_x or p.x_min)
    comp = compensator_model(cfg.compensator, p)

    if cfg.outer.x_filter:
        out.what.append({"pt": f"filtro de x τ = {pt_number(d.tau_x * 1e3, '.4g')} ms", "en": f"x filter tau = {d.tau_x * 1e3:.4g} ms"})
    if cfg.inner.anti_aliasing:
        tf = d.inner_gains["tau_f"] * 1e3
        out.what.append({"pt": f"filtro anti-aliasing τ = {pt_number(tf, '.4g')} ms", "en": f"anti-aliasing filter tau = {tf:.4g} ms"})
    if cfg.digital.delay:
        out.what.append({"pt": "um período de atraso de cálculo", "en": "one sample of computation delay"})
    out.what.append({"pt": f"amostragem a {pt_number(cfg.sampling.f0, 'g')} Hz com a tensão retida",
                     "en": f"sampling at {cfg.sampling.f0:g} Hz with the voltage held"})
    law = None
    if cfg.law.source.strip():
        try:
            law, linear, x_op = law_block(cfg, p, d, x_e, comp)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):  # not finite about the rest: no loop to show
            law, linear, x_op = None, False, None
        out.law = {"output": cfg.law.output, "linear": linear, "at_rest": x_op is not None}
        if x_op is None and not linear:
            return out  # verdict() says why there is no table
        x_e = x_op if x_op is not None else x_e  # the plant linearized where the law brings it to rest
        out.what.append({"pt": "a sua lei" + (" (linear)" if linear else f" (linearizada em x = {pt_number(x_e * 1e3, '.4g')} mm)"),
                         "en": "your law" + (" (linear)" if linear else f" (linearized at x = {x_e * 1e3:.4g} mm)")})
    if law is None or cfg.law.output == "u":  # broken at u: the outer loop
        out.outer_sampled = _figures(-_system(p, x_e, d, cfg, comp, sampled=True, open_at="u", law=law))
        out.inner_sampled = _figures(-_system(p, x_e, d, cfg, comp, sampled=True, open_at="v"))
    else:  # a law that sets v is the whole controller: the one loop, broken at v
        out.outer_sampled = _figures(-_system(p, x_e, d, cfg, comp, sampled=True, open_at="v", law=law))
    if law is None:  # the design's controllers have a continuous form; a law has none
        out.outer_continuous = _figures(-_system(p, x_e, d, cfg, comp, sampled=False, open_at="u"))
    cl = _system(p, x_e, d, cfg, comp, sampled=True, open_at=None, law=law)
    T0 = cfg.sampling.T0
    z = loop.closed_loop_poles(cl)
    out.poles_z = [complex(v) for v in z]
    s = np.log(z.astype(complex)) / T0
    s = s[np.lexsort((s.imag, -s.real))]
    out.poles_s = [complex(v) for v in s]
    out.stable = bool(np.max(np.abs(z)) < 1.0)
    pairs = [v for v in s if v.imag > 1e-9]
    designed = [complex(v) for v in d.outer.poles if complex(v).imag > 1e-9] if law is None else []
    if pairs:
        # the outer loop's pair: the one nearest the design's (pabst-pd's current loop rings at 427 Hz with
        # zeta 0.03, a pair that decays about as slowly but belongs to the inner loop); else the slowest pair
        dom = min(pairs, key=lambda v: abs(v - designed[0])) if designed else max(pairs, key=lambda v: v.real)
        out.outer_pair = dom
        out.dominant_zeta = float(-dom.real / abs(dom))
        out.dominant_hz = float(abs(dom) / (2 * math.pi))
    if out.stable and np.max(np.abs(z)) < 1.0 - 1e-7:  # without the prefilter, as the design's own step
        out.step = loop.step_figures(cl)
    return out


PM_TOLERANCE = 3.0  #: [deg] a margin as built this far from the design's is said in words


def verdict(designed_pm: float, designed_poles, built: AsBuilt) -> list[dict]:
    """What differs between the loop as designed and as built, in words (``{"pt": ..., "en": ...}`` each):
    a phase margin more than :data:`PM_TOLERANCE` away, a dominant pair that moved, an unstable loop."""
    out = []
    if built.law is not None and not built.law["linear"] and not built.law.get("at_rest", True):
        return [{"pt": "A malha com a sua lei não tem um repouso encontrado perto de x_ref (a lei não é linear e, dos"
                       " estados iniciais que declara, a malha linearizada não assenta): sem margens a mostrar. Uma lei"
                       " com ação integral, ou escrita com from_control, tem.",
                 "en": "No rest of the loop with your law was found near x_ref (the law is not linear and, from the"
                       " initial states it declares, the linearized loop does not settle): no margins to show. A law"
                       " with integral action, or one written with from_control, has one."}]
    if not built.stable:
        z = max(built.poles_z, key=abs)
        s = built.poles_s[0] if built.poles_s else complex("nan")  # the slowest first: the one growing fastest
        hz = abs(s.imag) / (2 * math.pi)
        out.append({"pt": f"A malha como simulada é INSTÁVEL: um polo de malha fechada em |z| = {pt_number(abs(z), '.4f')} > 1"
                          f" (cresce a {pt_number(s.real, '.4g')} 1/s" + (f", oscilando a {pt_number(hz, '.4g')} Hz)" if hz > 0.5 else ")")
                          + ". Com esse polo a malha diverge; as margens acima não a descrevem.",
                    "en": f"The loop as simulated is UNSTABLE: a closed-loop pole at |z| = {abs(z):.4f} > 1 (growing at"
                          f" {s.real:.4g} 1/s" + (f", oscillating at {hz:.4g} Hz)" if hz > 0.5 else ")")
                          + ". With that pole the loop diverges; the margins above do not describe it."})
        return out
    if built.law is not None:  # the design's PID is not running: what there is to say is about the law
        if built.law["linear"]:
            out.append({"pt": "A sua lei é linear: a coluna da direita é a da malha com ela, exata para pequenos sinais"
                              " em torno do equilíbrio.",
                        "en": "Your law is linear: the right-hand column is the loop with it, exact for small signals"
                              " about the equilibrium."})
        else:
            out.append({"pt": "A sua lei não é linear (ou depende de t): a coluna da direita é a da lei linearizada no"
                              " repouso a que a malha com ela chega; longe dele a malha pode ser outra.",
                        "en": "Your law is not linear (or depends on t): the right-hand column is the law linearized at"
                              " the rest the loop with it reaches; away from it the loop may differ."})
        return out
    pm = built.outer_sampled.phase_margin_deg if built.outer_sampled else float("nan")
    if math.isfinite(designed_pm) and math.isfinite(pm) and abs(pm - designed_pm) > PM_TOLERANCE:
        why_pt = f" (com {', '.join(w['pt'] for w in built.what)})" if built.what else ""
        why_en = f" (with the {', '.join(w['en'] for w in built.what)})" if built.what else ""
        out.append({"pt": f"A margem de fase da malha externa como simulada é {pt_number(pm, '.1f')}°, não os {pt_number(designed_pm, '.1f')}°"
                          f" do projeto{why_pt}: o projeto vale para 1/s², sem o que a malha acrescenta.",
                    "en": f"The outer loop's phase margin as simulated is {pm:.1f} deg, not the design's {designed_pm:.1f}"
                          f" deg{why_en}: the design holds for 1/s^2, without what the loop adds."})
    dp = [complex(v) for v in designed_poles if complex(v).imag > 1e-9]
    if dp and built.outer_pair is not None:
        d0 = max(dp, key=lambda v: v.real)
        zeta_d = -d0.real / abs(d0)
        if abs(built.dominant_zeta - zeta_d) > 0.1:
            b = built.outer_pair
            out.append({"pt": f"O par dominante saiu de {pt_number(d0.real, '.4g')} ± {pt_number(d0.imag, '.4g')}j (ζ = {pt_number(zeta_d, '.2f')}) para"
                              f" {pt_number(b.real, '.4g')} ± {pt_number(b.imag, '.4g')}j (ζ = {pt_number(built.dominant_zeta, '.2f')}).",
                        "en": f"The dominant pair moved from {d0.real:.4g} ± {d0.imag:.4g}j (zeta = {zeta_d:.2f}) to"
                              f" {b.real:.4g} ± {b.imag:.4g}j (zeta = {built.dominant_zeta:.2f})."})
    return out
