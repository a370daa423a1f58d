"""Independent cross-check of the cascade engine against a small-signal sampled-data model.

What is compared
    The nonlinear engine (``maglev.simulate("pabst-pid")``: Euler at ``dt = 10 us``, controller at
    ``T0 = 1/f0``) and a linear discrete model of the same loop built here with python-control from
    the physics, not from the kernel: the response ``x(t) - x_e`` to a small step of the position
    reference, at the controller's sampling instants, over 0.3 s after the step.

Why
    For a small enough step the nonlinear loop must behave like its linearization. The engine's
    sequencing (what is sampled when, the velocity-form PIDs, eq. 36, ZOH, the filter states) and
    the design numbers it runs with show in that response. Measured sensitivity of the figure
    (0.087 % as it stands), by perturbing this linear model: one sample of delay in v gives
    100 %, no x filter 27 %; tau_x 10 % off, 3.2 %; tau_f 10 % off, 1.1 %; the gain d i_ref/du of eq. 36
    2 % off, 1.1 %. What the loop hides: the high-gain loops reject plant errors, so a 2 % error of
    the magnetic stiffness 2 k i_e^2/(m x_e^3) moves the figure only to 0.12 %, and the motional EMF
    term of eq. 59 and the drag slope change it by < 0.001 points (removed, sign flipped or x10): this
    comparison does not check those two terms of the plant.
    What remains is (a) the nonlinearity, growing with the amplitude, and (b) the engine's own
    discretization (Euler, filters fed by the state held over dt), O(dt). The second and third tests
    show that the residual behaves as both predict, so it is not a modelling error on either side.

The linear model (every number from the engine's config and design objects, none pasted)
    Plant, eqs. 57-59, linearized at ``x_e`` (the reference mean), ``c_e = 0``,
    ``i_e = x_e sqrt((m g - f_e)/k)`` (eq. 60), ``v_e = R i_e``; states ``(dx, dc, di)``, input ``dv``::

        d(dx)/dt = dc
        d(dc)/dt = (2 k i_e^2 / (m x_e^3)) dx - (f_d'(0)/m) dc - (2 k i_e / (m x_e^2)) di
        d(di)/dt = (2 k i_e / (x_e^2 L_e)) dc - (R / L_e) di + dv / L_e,   L_e = L1 + 2 k / x_e  (eq. 56)

    (in eq. 59 the numerator ``v - R i + 2 k i c / x^2`` is 0 at the equilibrium, so ``L(x)`` adds no
    term in ``dx``; the motional EMF gives the ``dc`` term; ``f_d'(0) = 3 pi eta D``, Stokes' slope,
    for Stokes and Morrison drag alike, eq. 25). Analog filters before the samplers: the x filter
    ``1/(tau_x s + 1)`` on x and the anti-aliasing filter ``1/(tau_f s + 1)`` on i (eq. 75). Plant
    and filters together are discretized exactly with the voltage held over ``T0`` (ZOH), which is
    what the engine approximates with steps of ``dt``.

    Controller at the sampling instants (no computation delay: ``v[n]`` acts from ``n T0`` on):
    outer PID, velocity form (eqs. 42-45), ``du = C_o(z) (dx_ref - dx_f)``; the feedback
    linearization ``i_ref = x_s sqrt(-M u / K)`` (eq. 36, M, K the compensator's model) linearized at
    ``(x_e, u_e)``, ``u_e = -K i_e^2 / (M x_e^2)`` (the u that makes ``i_ref = i_e``)::

        d i_ref = (i_e / x_e) dx_f - (M x_e^2 / (2 K i_e)) du

    and the inner PID, Discretization 2, ``dv = C_i(z) (d i_ref - d i_f)`` with
    ``C_i = (q0 + q1 z^-1 + q2 z^-2) / (1 - z^-1)``. The reference reaches the loop through the
    engine's prefilter (first order with the bandwidth of H_z for pabst-pid, eq. 102); a step at a
    sampling instant passes its ZOH discretization at ``T0`` exactly.

Run with ``-s`` to see the figures.
"""

from __future__ import annotations

import functools
import math

import control as ct
import numpy as np
import pytest

import maglev
from maglev.engine import make_model

PRESET = "pabst-pid"
T_SETTLE = 0.5  #: [s] of rest at the equilibrium before the step (see _engine_run)
WINDOW = 0.3  #: [s] compared after the step
SMALL, LARGE = 1e-5, 1e-4  #: step amplitudes [m]: 0.01 mm and 0.1 mm


def _base():
    """The preset's configuration, its model (design objects) and the equilibrium ``x_e``."""
    cfg = maglev.load_config(PRESET)
    return cfg, make_model(cfg), cfg.reference.mean


@functools.lru_cache(maxsize=None)
def _engine_run(amplitude: float, dt: float | None = None):
    """The engine's response to a step of ``amplitude`` of the reference at ``T_SETTLE``, from rest.

    Start: ``initial.x = x_e``, ``initial.i = i_e(x_e)``, ``initial.filters = "steady"`` (prefilter at
    rest at ``r(0) = x_e``, x filter at ``x_e``, anti-aliasing filter at ``i_e``). The engine's
    controller states are 0 at t = 0 whatever ``initial.filters`` says (CascadeModel.initial_state):

    * outer PID: its velocity-form integrator (the held ``u[n-1]``) starts at 0, so without a
      feedforward ``u(0) = 0``, ``i_ref(0) = 0`` (eq. 36): the voltage saturates at ``-v_max``
      and the sphere drops ~0.8 mm before the loop catches it (measured). ``outer.gravity_feedforward``
      adds ``u_ff = -(g - f_e/M)`` outside the integrator, exactly ``u_e`` when the compensator has the
      plant's m and k (the preset): with it the outer loop starts at its equilibrium (checked
      below: ``u(0) = u_e``).
    * inner PID: its integrator (the held ``v[n-1]``) also starts at 0, not at ``v_e = R i_e``, and
      nothing feeds it forward: the first samples apply ``v ~ 0`` and the current dips; the sphere
      moves ~0.85 um and comes back. The slowest closed-loop pole of the sampled loop is at
      ``|z| ~ 0.989`` (~22 1/s), so after ``T_SETTLE`` = 0.5 s that start-up transient is down to
      ~3e-11 m, 3e-6 of the small step (checked below before the step, so it cannot bias the figure).

    The step time is put half an integration step before ``T_SETTLE``: the engine accumulates
    ``t += dt`` and compares ``t >= step_time``, so the step is taken at the integration step
    ``T_SETTLE/dt`` exactly (a sampling instant) whatever the rounding of the accumulated time.
    """
    cfg, model, x_e = _base()
    dt = cfg.integration.dt if dt is None else dt
    overrides = {
        "reference.kind": "step", "reference.amplitude": amplitude, "reference.step_time": T_SETTLE - dt / 2,
        "initial.x": x_e, "initial.c": 0.0, "initial.i": model.plant.i_e(x_e), "initial.filters": "steady",
        "outer.gravity_feedforward": True, "integration.dt": dt,
    }
    T0 = 1.0 / cfg.sampling.f0
    return maglev.simulate(PRESET, duration=T_SETTLE + WINDOW + 2 * T0, overrides=overrides)


def _prefilter(model):
    """The engine's reference prefilter as an analog transfer function (None: no prefilter)."""
    kind = model.prefilter_kind
    if kind == "none":
        return None
    if kind == "first_order":
        return ct.tf([1.0], [model.prefilter_tau, 1.0])
    if kind == "hz":  # eq. 102, the reciprocal of the PID's zeros
        ti, td = model.outer.ti, model.outer.td
        return ct.tf([1.0], [ti * td, ti, 1.0])
    raise AssertionError(f"prefilter kind {kind!r} unknown to this test")


def small_signal_loop(cfg, model, x_e: float):
    """Closed sampled-data loop at ``T0``, linearized at ``x_e``: input ``xref`` (deviation of the
    sampled reference), outputs ``x, v, u, iref`` (deviations at the sampling instants).

    Returns ``(loop, T0, eq)`` with the equilibrium values ``eq = {i_e, v_e, u_e}``.
    """
    p = model.plant
    T0 = 1.0 / cfg.sampling.f0
    i_e = p.i_e(x_e)
    L_e = p.L1 + 2 * p.k / x_e  # eq. 56
    # plant, eqs. 57-59 linearized at (x_e, 0, i_e, v_e = R i_e)
    a_x = 2 * p.k * i_e ** 2 / (p.m * x_e ** 3)  # d(dc/dt)/dx: the force falls off as 1/x^2
    a_i = -2 * p.k * i_e / (p.m * x_e ** 2)  # d(dc/dt)/di
    drag_slope = 0.0 if cfg.plant.drag == "none" else 3 * math.pi * p.eta * p.D  # f_d'(0), eq. 25
    a_c = -drag_slope / p.m
    b_c = 2 * p.k * i_e / (x_e ** 2 * L_e)  # d(di/dt)/dc: the motional EMF of eq. 59
    tau_f, tau_x = model.inner_gains["tau_f"], model.tau_x
    aa = 1.0 if cfg.inner.anti_aliasing else 0.0  # without the filter, the sampler reads i itself
    xf_on = 1.0 if cfg.outer.x_filter else 0.0
    # states (dx, dc, di, dx_f, di_f); a switched-off filter is replaced by a direct read below
    A = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [a_x, a_c, a_i, 0.0, 0.0],
        [0.0, b_c, -p.R / L_e, 0.0, 0.0],
        [1.0 / tau_x, 0.0, 0.0, -1.0 / tau_x, 0.0],
        [0.0, 0.0, 1.0 / tau_f, 0.0, -1.0 / tau_f],
    ])
    B = np.array([[0.0], [0.0], [1.0 / L_e], [0.0], [0.0]])
    C = np.array([
        [1.0, 0.0, 0.0, 0.0, 0.0],  # x
        [1.0 - xf_on, 0.0, 0.0, xf_on, 0.0],  # x as sampled (through the x filter)
        [0.0, 0.0, 1.0 - aa, 0.0, aa],  # i as sampled (through the anti-aliasing filter)
    ])
    Gd = ct.c2d(ct.ss(A, B, C, np.zeros((3, 1))), T0, method="zoh")
    G = ct.ss(Gd.A, Gd.B, Gd.C, Gd.D, T0, inputs=["v"], outputs=["x", "xs", "is"], name="plant")

    # eq. 36 at (x_e, u_e) with the compensator's model (M, K)
    M = cfg.compensator.mass if cfg.compensator.mass is not None else p.m
    K = cfg.compensator.k if cfg.compensator.k is not None else p.k
    u_e = -K * i_e ** 2 / (M * x_e ** 2)
    di_dx = math.sqrt(-M * u_e / K)  # = i_e / x_e
    di_du = -x_e * M / (2 * K * math.sqrt(-M * u_e / K))  # = -M x_e^2 / (2 K i_e)

    def pid(d, name, inp, out):
        num, den = list(d.num), list(d.den)
        assert d.T0 == pytest.approx(T0)
        return ct.tf2ss(ct.tf(num, den, T0), inputs=[inp], outputs=[out], name=name)

    assert model.inner_pid.form == 2 and tuple(model.inner_pid.den) == (1.0, -1.0, 0.0), "Discretization 2 expected"
    outer = pid(model.outer_pid, "outer_pid", "ex", "u")
    inner = pid(model.inner_pid, "inner_pid", "ei", "v")
    lin = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[di_dx, di_du]], T0,
                inputs=["xs", "u"], outputs=["iref"], name="eq36")
    ex = ct.summing_junction(["xref", "-xs"], "ex", dt=T0, name="ex")
    ei = ct.summing_junction(["iref", "-is"], "ei", dt=T0, name="ei")
    loop = ct.interconnect([G, outer, lin, inner, ex, ei], inputs=["xref"], outputs=["x", "v", "u", "iref"])
    return loop, T0, {"i_e": i_e, "v_e": p.R * i_e, "u_e": u_e}


def compare(amplitude: float, dt: float | None = None) -> dict:
    """Engine against the linear model for a step of ``amplitude``; the relative differences."""
    res = _engine_run(amplitude, dt)
    cfg = res.config
    model = make_model(cfg)
    x_e = cfg.reference.mean
    loop, T0, eq = small_signal_loop(cfg, model, x_e)
    s = res.signals
    t = s["t"]
    t_out = 1.0 / cfg.output.sample_rate
    h = cfg.integration.dt
    assert not res.metrics["diverged"] and not res.events, res.events

    # the engine starts where the linear model does: at the equilibrium, the outer integrator
    # holding u_e (gravity feedforward), the inner one at 0 (see _engine_run)
    assert s["u"][0] == pytest.approx(eq["u_e"], rel=1e-9)
    assert s["i_ref"][0] == pytest.approx(eq["i_e"], rel=1e-9)
    pre = (t > T_SETTLE - 0.05) & (t < T_SETTLE - h / 2)
    assert np.abs(s["x"][pre] - x_e).max() < 1e-4 * amplitude, "start-up transient not settled before the step"
    assert np.abs(s["u"][pre] - eq["u_e"]).max() < 1e-6 * abs(eq["u_e"])
    assert np.abs(s["v"][pre] - eq["v_e"]).max() < 1e-6 * eq["v_e"]

    # the sampling instants n T0 after the step: rows of the recorded signals (the state at the start
    # of the integration step, the controls computed in it)
    n = int(round(WINDOW / T0)) + 1
    tl = np.arange(n) * T0
    rows = np.rint((T_SETTLE + tl) / t_out).astype(int)
    assert np.abs(t[rows] - (T_SETTLE + tl)).max() < h / 10
    assert abs(round(T0 / h) * h - T0) < 1e-9 * T0 and abs(round(t_out / h) * h - t_out) < 1e-9 * t_out

    pf = _prefilter(model)
    r = amplitude * np.ones(n)
    if pf is not None:
        pfz = ct.c2d(ct.ss(pf), T0, method="zoh")  # exact for a step at a sampling instant
        xref_lin = ct.forced_response(pfz, T=tl, U=r).outputs
    else:
        xref_lin = r
    lin = ct.forced_response(loop, T=tl, U=xref_lin)
    dx_lin, dv_lin = lin.outputs[0], lin.outputs[1]
    dx_eng = s["x"][rows] - x_e
    dv_eng = s["v"][rows] - eq["v_e"]
    out = {
        "xref": float(np.abs(s["x_ref"][rows] - x_e - xref_lin).max() / amplitude),
        "x": float(np.abs(dx_eng - dx_lin).max() / np.abs(dx_lin).max()),
        "v": float(np.abs(dv_eng - dv_lin).max() / np.abs(dv_lin).max()),
        "peak": float(np.abs(dx_lin).max() / amplitude),
    }
    print(f"\nstep {amplitude * 1e3:g} mm, dt = {h * 1e6:g} us: max|dx_engine - dx_linear| / max|dx_linear| = "
          f"{out['x'] * 100:.3f} %  (v: {out['v'] * 100:.2f} %, x_ref: {out['xref']:.1e}, "
          f"peak {out['peak']:.4f} x step)")
    return out


def test_engine_matches_small_signal_model_at_0_01_mm():
    """At 0.01 mm the engine's x(t) - x_e follows the linear sampled-data model within 1 %
    (measured 0.09 %); the reference arrives through the same prefilter (x_ref agrees to 1e-6 of the
    step) and the coil voltage agrees too (its residual, ~2.5 %, is O(dt): the inner loop's fast
    transient is where Euler and the held filter inputs show most)."""
    d = compare(SMALL)
    assert d["xref"] < 1e-6
    assert d["x"] < 0.01
    assert d["v"] < 0.05


def test_residual_grows_with_the_amplitude():
    """The residual is the nonlinearity: relative to the response it grows ~linearly with the step
    (the neglected terms are second order), so 0.1 mm gives a 3x-30x larger figure than 0.01 mm
    (measured 0.6 % against 0.09 %; not 10x, because part of the small-step figure is the O(dt)
    discretization, which does not scale). A modelling error would give the same relative figure at
    both amplitudes."""
    small, large = compare(SMALL)["x"], compare(LARGE)["x"]
    print(f"ratio 0.1 mm / 0.01 mm: {large / small:.1f}")
    assert 3 * small < large < 30 * small
    assert large < 0.05


def test_small_amplitude_residual_shrinks_with_dt():
    """At 0.01 mm the part of the residual that is not the nonlinearity is the engine's discretization
    (Euler, O(dt); filters fed by the state held over dt): halving dt brings the engine closer to the
    linear model (ZOH exact at T0), which does not depend on dt (measured 0.087 % -> 0.065 %)."""
    cfg, _, _ = _base()
    coarse = compare(SMALL)["x"]
    fine = compare(SMALL, cfg.integration.dt / 2)["x"]
    assert fine < coarse
