"""The z-plane designer: the discrete plant of a loop, its root locus, pole placement, the prediction, and the law.

The core the lab's designer panel calls (issue #31, item 5). A student designs one loop of the cascade
(Pabst 2018) in ``z`` at the lab's sampling period ``T0`` (:attr:`maglev.config.SamplingConfig.T0`), on the
spec sheet's plant (the configuration) or on the one they identified (:mod:`maglev.sysid`), then runs the
design in the engine as their own control law (:mod:`maglev.law`).

=======================================  ===================================================
question                                 function
=======================================  ===================================================
the model the design uses                :func:`spec_model`, :func:`identified_model`
the current loop's plant ``v -> i``      :func:`current_plant`
the outer loop's plant ``i_ref -> x``    :func:`outer_plant`
a fixed ``C(z)`` (P, PI, PD, PID)        :func:`controller`
the root locus of ``K C(z) G(z)``        :func:`root_locus`
the gain that puts a pole at ``z_0``     :func:`gain_at`
poles placed by state feedback           :func:`place_poles` (``"place"``, ``"acker"``, deadbeat)
the current loop by state feedback       :func:`current_state_feedback` (with integral action)
the outer loop by state feedback         :func:`observer_controller` (prediction observer)
step, margins, largest ``|z|``           :func:`prediction`
"Aplicar como meu controlador"           :func:`current_law`, :func:`outer_law`, :func:`run_overrides`
=======================================  ===================================================

Conventions: unity negative feedback, ``e = r - y``; a loop gain ``L(z) = K C(z) G(z)``; ``C(z)`` has a
leading coefficient 1 (the gain is ``K`` alone), so the root locus is the roots of
``den_C den_G + K num_C num_G`` as ``K`` goes over the reals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import control as ct
import numpy as np

from maglev import law as law_lang
from maglev.design import loop
from maglev.design.cascade import cascade_design
from maglev.plant import PabstParams


# ------------------------------------------------------------------------------------------
# the model the student designs on
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignModel:
    """The plant as the designer knows it.

    ``params`` is a :class:`maglev.plant.PabstParams` (``R`` [ohm], ``L1`` [H], ``k`` [N m^2/A^2], ``m`` [kg],
    ...); ``delta`` [m] is where the student's position is measured from relative to the force law's origin
    (:func:`maglev.sysid.static_fit`: the gap is ``x + delta``; 0 for the engine's own records);
    ``source`` says where the numbers come from (``"spec"`` or ``"identified"``).
    """

    params: PabstParams
    delta: float = 0.0
    source: str = "spec"

    def gap(self, x: float) -> float:
        """The force law's distance ``x + delta`` [m] at the measured position ``x`` [m]."""
        return x + self.delta

    def i_e(self, x_e: float) -> float:
        """Equilibrium current at the measured position ``x_e``: :math:`i_e = (x_e + \\delta)\\sqrt{(m g - f_e)/k}` [A]."""
        return self.params.i_e(self.gap(x_e))

    def L(self, x_e: float) -> float:
        """Inductance at the measured position ``x_e``: :math:`L = L_1 + 2k/(x_e + \\delta)` [H] (eq. 56)."""
        return self.params.L(self.gap(x_e))


def spec_model(cfg) -> DesignModel:
    """The spec sheet's plant: the configuration's ``plant`` section (Table 1 of Pabst 2018 by default)."""
    return DesignModel(PabstParams.from_config(cfg.plant), 0.0, "spec")


def identified_model(cfg, static=None, electrical=None, greybox=None, *, x_held: float | None = None,
                     **values: float) -> DesignModel:
    """The plant the student identified, the spec sheet's values where nothing was identified.

    Precedence (last wins): the spec sheet (``cfg.plant``), then ``static`` (:class:`maglev.sysid.StaticFit`:
    ``k``, ``delta``), ``electrical`` (:class:`maglev.sysid.ElectricalFit`: ``R``, and ``L1`` from ``L`` at
    ``x_held`` by eq. 56, :math:`L_1 = L(x_h) - 2k/(x_h + \\delta)` with this model's ``k`` and ``delta``, else
    the fit's own ``L1``), ``greybox``
    (:class:`maglev.sysid.GreyBoxFit`: its ``params``), then keywords (``k``, ``delta``, ``R``, ``L1``, ``m``;
    ``L`` [H] with ``x_held`` [m]).
    """
    p = PabstParams.from_config(cfg.plant)
    got: dict[str, float] = {}
    if static is not None:
        got.update(k=float(static.k), delta=float(static.delta))
    if electrical is not None:
        got["R"] = float(electrical.R)
        if x_held is not None:  # L(x_h) with this model's k and delta (the fit's own L1 used the k it was given)
            got["_L"] = float(electrical.L)
        elif getattr(electrical, "L1", None) is not None:
            got["L1"] = float(electrical.L1)
    unknown = set(values) - {"k", "delta", "R", "L1", "m", "L"}
    if unknown:
        raise ValueError(f"identified_model: unknown parameter(s) {', '.join(sorted(unknown))}")
    for later in ((greybox.params if greybox is not None else {}), values):
        if "L1" in later or "L" in later:
            got.pop("_L", None)  # a later L1 wins over the electrical fit's L(x_h)
        got.update({k: float(v) for k, v in later.items()})
    if "L" in got:
        got["_L"] = got.pop("L")
    delta = got.pop("delta", 0.0)
    L_held = got.pop("_L", None)
    p = replace(p, **{k: v for k, v in got.items() if k in ("R", "L1", "k", "m")})
    if L_held is not None:
        if x_held is None:
            raise ValueError("identified_model: L needs x_held, the gap at which it was measured")
        p = replace(p, L1=L_held - 2 * p.k / (x_held + delta))
    return DesignModel(p, delta, "identified")


# ------------------------------------------------------------------------------------------
# the discrete plants
# ------------------------------------------------------------------------------------------
def _minreal(sys):
    """``control.minreal`` without its printout (a velocity-form PD's pole and zero at z = 1 cancel)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ct.minreal(sys, tol=1e-9, verbose=False)


def linearized_plant(p: PabstParams, x_e: float, tau_f: float | None, tau_x: float | None):
    """Eqs. 57-59 linearized at rest at the gap ``x_e`` [m], with the analog filters: input ``v`` [V]; outputs
    ``xs`` (x through the x filter where ``tau_x`` [s]), ``is`` (i through the anti-aliasing filter where ``tau_f``
    [s]) and ``x`` [m]. Continuous ``control.StateSpace``, states ``[Δx, Δc, Δi, (i_f), (x_f)]``.

    The same equations as :func:`maglev.design.as_built.plant_model`, which this module may not import (it sits
    above the engine; tests/test_architecture.py); tests/test_zdesigner.py checks the two loops' poles agree.
    """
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


@dataclass
class Plant:
    """A loop's discrete plant at ``T0``: ``G`` the SISO ``control`` system the controller sees (input the
    controller's output, output the sampled measurement it reads), ``G_x`` the same input to the sphere's
    true position where that differs (the outer loop with the x filter), the operating point, and ``notes``."""

    loop: str  #: "current" or "outer"
    G: object  #: control.StateSpace or TransferFunction, discrete, dt = T0
    T0: float
    x_e: float  #: [m]
    i_e: float  #: [A]
    v_e: float  #: [V]
    model: DesignModel
    G_x: object = None
    notes: list = field(default_factory=list)


def current_plant(model: DesignModel, x_e: float, T0: float) -> Plant:
    """The current loop's plant ``v -> i`` sampled with the zero-order hold at ``T0``.

    With the sphere at rest at ``x_e`` eq. 59 is :math:`L(x_e)\\, di/dt = v - R i` (the motional EMF
    :math:`2 k i c / x^2` is 0 at ``c = 0``), so

    .. math:: G_{vi}(s) = \\frac{1}{L(x_e) s + R}, \\qquad
              G_{vi}(z) = \\frac{b}{z - a}, \\quad a = e^{-R T_0 / L(x_e)}, \\quad b = \\frac{1 - a}{R}

    (:func:`maglev.design.zdomain.first_order_zoh`; ``a`` [1], ``b`` [A/V]). Left out: the anti-aliasing
    filter on the sampled current (``inner.anti_aliasing``: set it false for the loop designed here to be
    the loop that runs), the EMF of a moving sphere, and the voltage limit.

    Parameters
    ----------
    model : DesignModel
        The spec sheet's or the identified plant.
    x_e : float
        The measured position of the design point [m] (``L`` at the gap ``x_e + delta``).
    T0 : float
        Sampling period [s].
    """
    L = model.L(x_e)
    R = model.params.R
    a = math.exp(-R * T0 / L)
    b = (1.0 - a) / R
    i_e = model.i_e(x_e)
    G = ct.tf([b], [1.0, -a], T0)
    return Plant("current", G, T0, x_e, i_e, R * i_e, model,
                 notes=[f"G(z) = {b:.6g} / (z - {a:.6g}); L(x_e) = {L:.6g} H, R = {R:.6g} ohm, T0 = {T0:.6g} s"])


def outer_plant(cfg, model: DesignModel | None = None, x_e: float | None = None, inner=None) -> Plant:
    """The outer loop's plant ``i_ref -> x`` as the engine runs the loop, linearized at ``x_e`` and sampled at ``T0``.

    Which model, and why: the controller designed here gives the current reference ``i_ref`` [A] at each
    sample and reads the sampled position; between the two the engine runs the inner current loop (the
    configured inner PID, discrete, on the sampled current), the coil voltage held over each period, the
    nonlinear mechanics, and the analog filters the configuration has on. Linearized about the equilibrium
    (:math:`c = 0`, :math:`i_e = (x_e + \\delta)\\sqrt{(m g - f_e)/k}`, eq. 60) the continuous part is
    (:func:`linearized_plant`, the equations of :func:`maglev.design.as_built.plant_model`)

    .. math::
        \\dot{\\Delta x} = \\Delta c, \\qquad
        \\dot{\\Delta c} = \\frac{2 k i_e^2}{m x_e^3} \\Delta x - \\frac{2 k i_e}{m x_e^2} \\Delta i
                          - \\frac{3 \\pi \\eta D}{m} \\Delta c, \\qquad
        L(x_e) \\dot{\\Delta i} = \\Delta v - R \\Delta i + \\frac{2 k i_e}{x_e^2} \\Delta c

    plus :math:`\\tau_f \\dot i_f = i - i_f` (``inner.anti_aliasing``) and :math:`\\tau_x \\dot x_f = x - x_f`
    (``outer.x_filter``). It is sampled exactly (ZOH at ``T0``) and closed with the inner controller
    :math:`v = z^{-d} C_i(z)(i_{ref} - i_s)` (``d = 1`` with ``digital.delay``), so ``G(z)`` is the exact
    discrete map from the held ``Δi_ref`` to the sampled ``Δx_s`` (the filtered x the law reads). Not the
    thesis's ``1/s^2``: that model assumes eq. 36 and a perfect current loop, and a design on it is not
    the loop the engine runs (``maglev/design/as_built.py`` shows the margin it costs); and a design on
    ``i_ref`` needs no eq. 36, so the law this designer writes sets ``i_ref`` directly (:func:`outer_law`).
    The gain of ``G`` is negative: more current pulls the sphere up (``x`` smaller).

    Parameters
    ----------
    cfg : maglev.config.Config
        The cascade's configuration (sampling, filters, inner PID, delay).
    model : DesignModel, optional
        The plant the design uses (default the spec sheet's, :func:`spec_model`).
    x_e : float, optional
        Design point [m] (default ``reference.mean``).
    inner : control.TransferFunction, optional
        The inner controller :math:`C_i(z)` (discrete at ``T0``; default the configuration's inner PID,
        :func:`maglev.design.cascade.cascade_design`).
    """
    model = spec_model(cfg) if model is None else model
    x_e = float(cfg.reference.mean) if x_e is None else float(x_e)
    T0 = cfg.sampling.T0
    d = cascade_design(cfg, model.params)
    tau_f = d.inner_gains["tau_f"] if cfg.inner.anti_aliasing else None
    tau_x = d.tau_x if (cfg.outer.x_filter and d.outer is not None) else None
    P = ct.c2d(linearized_plant(model.params, model.gap(x_e), tau_f, tau_x), T0, method="zoh")
    Ci_tf = d.inner_pid.tf() if inner is None else inner
    Ci = ct.tf2ss(_minreal(ct.tf(Ci_tf)), inputs="ei", outputs="vc", name="Ci")
    dly = ct.tf([1.0], [1.0, 0.0], T0) if cfg.digital.delay else ct.tf([1.0], [1.0], T0)
    D = ct.tf2ss(dly, inputs="vc", outputs="v", name="delay")
    e_i = ct.summing_junction(inputs=["iref", "-is"], output="ei", name="e_i", dt=T0)
    both = ct.interconnect([P, Ci, D, e_i], inplist=["iref"], outlist=["xs", "x"], dt=T0)
    A, B, C, Dm = (np.asarray(m, float) for m in (both.A, both.B, both.C, both.D))
    G = ct.ss(A, B, C[:1], Dm[:1], T0)
    G_x = ct.ss(A, B, C[1:], Dm[1:], T0)
    i_e = model.i_e(x_e)
    notes = [f"linearized at x_e = {x_e * 1e3:.4g} mm (i_e = {i_e:.4g} A), sampled at T0 = {T0:.6g} s"]
    if tau_f is not None:
        notes.append(f"anti-aliasing filter tau_f = {tau_f * 1e3:.4g} ms")
    if tau_x is not None:
        notes.append(f"x filter tau_x = {tau_x * 1e3:.4g} ms")
    if cfg.digital.delay:
        notes.append("one sample of computation delay")
    return Plant("outer", G, T0, x_e, i_e, model.params.R * i_e, model, G_x=G_x, notes=notes)


# ------------------------------------------------------------------------------------------
# the controller structure and the root locus
# ------------------------------------------------------------------------------------------
STRUCTURES = {"P": ((), ()), "PI": (("zero",), (1.0,)), "PD": (("zero",), (0.0,)),
              "PID": (("zero", "zero"), (1.0, 0.0))}  #: poles at 1 (integral) and 0 (a proper derivative)


def controller(T0: float, zeros=(), poles=(), kind: str | None = None):
    """The fixed part :math:`C(z) = \\prod (z - z_j) / \\prod (z - p_j)` of a controller ``K C(z)`` (leading coefficient 1).

    ``kind`` gives the structure's poles (:data:`STRUCTURES`): ``"P"`` (none), ``"PI"`` (one zero, a pole
    at ``z = 1``), ``"PD"`` (one zero, a pole at ``z = 0``: :math:`(z - z_c)/z = 1 - z_c z^{-1}`), ``"PID"``
    (two zeros, poles at 1 and 0); ``zeros`` are the student's. Without ``kind``, ``zeros`` and ``poles`` as
    given. Complex zeros or poles come in conjugate pairs.
    """
    zeros = [complex(v) for v in zeros]
    if kind is not None:
        if kind not in STRUCTURES:
            raise ValueError(f"controller: kind is one of {', '.join(STRUCTURES)} (got {kind!r})")
        want, poles = STRUCTURES[kind]
        if len(zeros) != len(want):
            raise ValueError(f"controller: {kind} takes {len(want)} zero(s) (got {len(zeros)})")
    num = np.real_if_close(np.poly(zeros)) if zeros else np.array([1.0])
    den = np.real_if_close(np.poly([complex(v) for v in poles])) if len(poles) else np.array([1.0])
    if np.iscomplexobj(num) or np.iscomplexobj(den):
        raise ValueError("controller: complex zeros and poles must come in conjugate pairs")
    if len(num) > len(den):
        raise ValueError("controller: more zeros than poles (not causal): add a pole at z = 0")
    return ct.tf(np.asarray(num, float), np.asarray(den, float), T0)


def _polys(G, C) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of ``C(z) G(z)`` in powers of z (den monic), from the systems' transfer functions."""
    L = ct.tf(C) * ct.tf(G)
    num = np.atleast_1d(np.squeeze(np.asarray(L.num[0][0], float)))
    den = np.atleast_1d(np.squeeze(np.asarray(L.den[0][0], float)))
    num = np.trim_zeros(num, "f") if np.any(num) else np.array([0.0])
    return num / den[0], den / den[0]


def closed_loop_poles(G, C, K: float) -> np.ndarray:
    """Poles of the loop ``1 + K C(z) G(z) = 0``: the roots of :math:`den(z) + K\\,num(z)`, largest ``|z|`` first."""
    num, den = _polys(G, C)
    p = np.roots(np.polyadd(den, K * num))
    return p[np.argsort(-np.abs(p), kind="stable")]


def root_locus(G, C, gains=None, n: int = 400, k_max: float | None = None) -> dict:
    """The discrete root locus of ``K C(z) G(z)``: the closed-loop poles as the gain ``K`` grows from 0.

    The closed-loop poles are the roots of :math:`den(z) + K\\,num(z) = 0` (``C G = num/den``). ``K`` runs
    over ``gains`` or ``n`` log-spaced values from ``k_max 1e-4`` to ``k_max``, signed as the loop needs
    (negative where the plant's gain is: the outer loop's ``i_ref -> x``); ``k_max`` defaults to five times
    the largest gain of the stable range (or to ``100 / |C G(1)|`` when the loop is never stable). Each
    branch is continued from one gain to the next by nearest neighbours.

    Returns
    -------
    dict
        ``gains`` (n,), ``loci`` (n, order) complex [1]: branch ``j`` at gain ``gains[k]`` is
        ``loci[k, j]``; ``open_loop_poles``, ``open_loop_zeros``; ``stable_range`` ``(K_lo, K_hi)``: the smallest and largest
        gains of the probe whose closed loop has every ``|z| < 1`` (None: none; the range may have gaps);
        ``sign`` (+1 or -1) of the gains drawn.
    """
    num, den = _polys(G, C)
    z1 = 1.0 + 1e-6  # just right of z = 1: the sign of the loop's low-frequency gain (a PI's pole sits at 1)
    sign = -1.0 if np.real(np.polyval(num, z1) / np.polyval(den, z1)) < 0 else 1.0
    w = np.exp(1j * np.linspace(0.01, math.pi, 64))
    scale = 1.0 / float(np.median(np.abs(np.polyval(num, w) / np.polyval(den, w))))
    probe = scale * np.geomspace(1e-6, 1e6, 241)  # 12 decades, 20 points each: 0.18 s with the locus (outer plant, 2 loaded cores; 0.47 s at 100 a decade)
    probe = np.concatenate([-probe, probe])
    ok = [k for k in probe if np.max(np.abs(np.roots(np.polyadd(den, k * num)))) < 1.0]
    if ok:  # the sign whose gains stabilize (an unstable plant's G(1) has the "wrong" sign)
        sign = 1.0 if ok[-1] > 0 else -1.0
        ok = [k for k in ok if k * sign > 0]
    if gains is None:
        if k_max is None:
            k_max = 5.0 * max(abs(k) for k in ok) if ok else 100.0 * scale
        gains = sign * np.geomspace(abs(k_max) * 1e-4, abs(k_max), n)
    gains = np.asarray(gains, float)
    order = len(den) - 1
    loci = np.empty((gains.size, order), complex)
    prev = np.roots(den)
    for k, K in enumerate(gains):
        r = list(np.roots(np.polyadd(den, K * num)))
        row = []
        for p in prev:
            j = int(np.argmin([abs(p - q) for q in r]))
            row.append(r.pop(j))
        loci[k] = row
        prev = loci[k]
    return {"gains": gains, "loci": loci, "open_loop_poles": np.roots(den),
            "open_loop_zeros": np.roots(num) if len(num) > 1 else np.array([], complex),
            "stable_range": (min(ok, key=abs), max(ok, key=abs)) if ok else None, "sign": sign}


def gain_at(G, C, z0: complex) -> dict:
    """The gain that puts a closed-loop pole at ``z0`` (the magnitude condition) and the loop's poles at that gain.

    A point of the locus satisfies :math:`1 + K C(z_0) G(z_0) = 0`, so

    .. math:: K = -\\frac{1}{C(z_0) G(z_0)}, \\qquad |K| = \\frac{1}{|C(z_0) G(z_0)|}

    real only where the angle condition :math:`\\angle C G(z_0) = 180° + 360° l` (``K > 0``) or
    :math:`0° + 360° l` (``K < 0``) holds. Off the locus the real part of ``K`` is returned and
    ``angle_error_deg`` says how far the point is from it (the nearest pole at that gain is ``nearest``).

    Returns
    -------
    dict
        ``K`` [the controller's unit over the plant's inverse], ``on_locus`` (``angle_error_deg < 1e-6``),
        ``angle_error_deg`` [deg], ``poles`` (closed loop at ``K``, largest ``|z|`` first), ``nearest``.
    """
    z0 = complex(z0)
    num, den = _polys(G, C)
    L0 = np.polyval(num, z0) / np.polyval(den, z0)
    if L0 == 0 or not np.isfinite(L0):
        raise ValueError(f"gain_at: z0 = {z0} is an open-loop zero or pole (K would be 0 or infinite)")
    Kc = -1.0 / L0
    K = float(Kc.real)
    err = abs(math.degrees(math.atan2(Kc.imag, Kc.real if K != 0 else 1.0)))
    err = min(err, 180.0 - err) if K != 0 else 90.0
    poles = closed_loop_poles(G, C, K)
    return {"K": K, "on_locus": bool(err < 1e-6), "angle_error_deg": float(err), "poles": poles,
            "nearest": complex(poles[int(np.argmin(np.abs(poles - z0)))])}


# ------------------------------------------------------------------------------------------
# pole placement
# ------------------------------------------------------------------------------------------
def place_poles(A, B, poles, method: str | None = None) -> np.ndarray:
    """State feedback ``u[n] = -K x[n]`` of ``x[n+1] = A x[n] + B u[n]`` with :math:`\\mathrm{eig}(A - B K)` = ``poles``.

    ``method`` ``"place"`` is :func:`control.place` (Tits-Yang, robust; a pole repeated at most ``rank B``
    times), ``"acker"`` :func:`control.acker` (Ackermann's formula
    :math:`K = [0 \\cdots 0\\ 1]\\, \\mathcal{C}^{-1} \\Delta_d(A)`, any multiplicity; ill-conditioned past a few
    states). Default: ``place`` when the poles are distinct, else ``acker``. Deadbeat is ``poles`` all 0
    (:func:`deadbeat`): every state at rest after ``n`` samples. Returns ``K`` (1 x n).
    """
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    poles = np.asarray(poles, complex)
    if method is None:
        distinct = all(np.min(np.abs(np.delete(poles, j) - p), initial=np.inf) > 1e-9 for j, p in enumerate(poles))
        method = "place" if distinct else "acker"
    if method == "place":
        K = ct.place(A, B, poles)
    elif method == "acker":
        K = ct.acker(A, B, poles)
    else:
        raise ValueError(f"place_poles: method is 'place' or 'acker' (got {method!r})")
    return np.atleast_2d(np.real(np.asarray(K, complex)))


def deadbeat(A, B) -> np.ndarray:
    """The deadbeat state feedback: every pole of :math:`A - BK` at ``z = 0`` (Ackermann), ``K`` (1 x n)."""
    n = np.atleast_2d(A).shape[0]
    return place_poles(A, B, np.zeros(n), method="acker")


def current_state_feedback(plant: Plant, poles) -> dict:
    """The current loop by state feedback with integral action, both poles placed in ``z``.

    On :math:`i[n+1] = a i[n] + b v[n]` (:func:`current_plant`) the state ``[Δi, w]`` with the summed error
    :math:`w[n+1] = w[n] + r[n] - i[n]` and :math:`v = v_e - k_1 Δi + k_I w`:

    .. math:: A = \\begin{bmatrix} a & 0 \\\\ -1 & 1 \\end{bmatrix}, \\quad B = \\begin{bmatrix} b \\\\ 0 \\end{bmatrix},
              \\quad K = [k_1\\ \\ -k_I] = \\text{place}(A, B, \\{z_1, z_2\\})

    ``poles = (0, 0)`` is deadbeat: a current step is followed exactly after two samples.

    Returns
    -------
    dict
        ``A``, ``B`` (the augmented model), ``K`` (1 x 2), ``k1`` [V/A], ``kI`` [V/(A sample)], ``closed_loop``
        (``r -> i``, discrete), ``poles``.
    """
    a = -float(plant.G.den[0][0][1])
    b = float(plant.G.num[0][0][-1])
    A = np.array([[a, 0.0], [-1.0, 1.0]])
    B = np.array([[b], [0.0]])
    K = place_poles(A, B, poles)
    Acl = A - B @ K
    cl = ct.ss(Acl, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 0.0, plant.T0)
    return {"A": A, "B": B, "K": K, "k1": float(K[0, 0]), "kI": float(-K[0, 1]), "closed_loop": cl,
            "poles": np.linalg.eigvals(Acl)}


def observer_controller(plant: Plant, K, Lo):
    """The state feedback ``K`` with a prediction observer ``Lo`` as one controller ``C(z)`` on ``e = r - y``.

    For the plant :math:`x[n+1] = A x + B u`, :math:`y = C x` (``plant.G``, ``D = 0``), the observer
    :math:`\\hat x[n+1] = A \\hat x + B u + L_o (y - C \\hat x)` and :math:`u = -K \\hat x`, fed with ``-e``
    in place of ``y`` (the reference enters as an error, as a law of :func:`maglev.law.from_control` reads it):

    .. math:: C(z):\\quad \\hat x[n+1] = (A - B K - L_o C)\\hat x[n] - L_o e[n], \\qquad u[n] = -K \\hat x[n]

    The closed loop's poles are :math:`\\mathrm{eig}(A - BK) \\cup \\mathrm{eig}(A - L_o C)` (separation).
    ``Lo`` from :func:`place_poles` on the dual ``(A^T, C^T)``.
    """
    G = ct.ss(plant.G)
    A, B, C = (np.asarray(m, float) for m in (G.A, G.B, G.C))
    K = np.atleast_2d(np.asarray(K, float))
    Lo = np.asarray(Lo, float).reshape(A.shape[0], 1)
    return ct.ss(A - B @ K - Lo @ C, -Lo, -K, 0.0, plant.T0)


# ------------------------------------------------------------------------------------------
# the prediction beside the design
# ------------------------------------------------------------------------------------------
def prediction(plant: Plant, Cz, t_final: float | None = None) -> dict:
    """What the design predicts: the closed loop's step response, the margins of the discrete loop, the largest ``|z|``.

    ``Cz`` is the whole controller (``K C(z)``, or :func:`observer_controller`'s), discrete at ``T0``; the loop
    is :math:`L(z) = C(z) G(z)` closed by unity negative feedback,
    :math:`T(z) = L / (1 + L)` from ``r`` to the measurement (and to the true ``x`` for the outer loop with
    the x filter, ``plant.G_x``). The step is :func:`control.step_response` of ``T`` at the samples
    ``n T0``; the margins are :func:`maglev.design.loop.margins` of ``L(e^{jωT_0})`` up to the Nyquist
    frequency ``π/T_0`` (gain margin [1] and in dB, phase margin [deg], crossovers [rad/s]).

    Returns
    -------
    dict
        ``poles`` (closed loop, largest ``|z|`` first), ``max_abs_z`` [1], ``stable``, ``t`` [s], ``y`` (the
        unit step's response), ``figures`` (:func:`maglev.design.loop.response_figures`: overshoot, 2 %
        settling time [s], ...), ``margins``, ``closed_loop`` (``control`` system, ``r -> y``).
    """
    G = ct.ss(plant.G)
    Cs = ct.ss(Cz)
    L = Cs * G
    cl = ct.feedback(L, 1)
    out_sys = cl
    if plant.G_x is not None:  # r -> x: the same loop, read at the true position
        Gx = ct.ss(plant.G_x)
        # closed loop states [plant, controller]: build it by hand, y = xs is fed back, x read out
        A, B, C = G.A, G.B, G.C
        Ac, Bc, Cc, Dc = Cs.A, Cs.B, Cs.C, Cs.D
        n, m = A.shape[0], Ac.shape[0]
        Acl = np.block([[A - B @ Dc @ C, B @ Cc], [-Bc @ C, Ac]]) if m else A - B @ Dc @ C
        Bcl = np.vstack([B @ Dc, Bc]) if m else B @ Dc
        Ccl = np.hstack([Gx.C, np.zeros((1, m))]) if m else Gx.C
        out_sys = ct.ss(Acl, Bcl, Ccl, 0.0, plant.T0)
    poles = loop.closed_loop_poles(cl)
    zmax = float(np.max(np.abs(poles))) if poles.size else 0.0
    stable = zmax < 1.0
    if t_final is None:
        t_final = (min(40.0 / max(-math.log(zmax), 1e-6), 2e4) if 0 < zmax < 1 else 200.0) * plant.T0
    T = np.arange(0.0, t_final + plant.T0 / 2, plant.T0)
    resp = ct.step_response(out_sys, T=T)
    y = np.asarray(resp.outputs, float).ravel()
    figs = loop.response_figures(T, y, y_start=0.0, y_final=float(np.real(ct.dcgain(out_sys))) if stable else None)
    m = loop.margins(L)
    gm = m["gain_margin"]
    m["gain_margin_db"] = 20 * math.log10(gm) if math.isfinite(gm) and gm > 0 else gm
    return {"poles": poles, "max_abs_z": zmax, "stable": stable, "t": T, "y": y, "figures": figs, "margins": m,
            "closed_loop": out_sys}


# ------------------------------------------------------------------------------------------
# "Aplicar como meu controlador"
# ------------------------------------------------------------------------------------------
def current_law(plant: Plant, Cz=None, *, state_feedback: dict | None = None) -> str:
    """The current-loop design as a control law (``law.output = "v"``), the current loop alone
    (``outer.kind = "none"``: the reference is the current reference ``r`` [A]).

    A controller ``Cz`` (``K C(z)`` on ``e = r - i``) is written by :func:`maglev.law.from_control`
    (``inner=Cz``). A :func:`current_state_feedback` design is written by hand, three lines::

        v = v_e - k1 (i - i_e) + kI w,    w = w + (r - i)

    ``v_e = R i_e`` and ``i_e`` at the design point, so the loop holds ``i_e`` with ``w = 0`` [V, A].
    """
    if (Cz is None) == (state_feedback is None):
        raise ValueError("current_law: give Cz or state_feedback")
    if Cz is not None:
        return law_lang.from_control(plant.T0, inner=Cz)
    sf = state_feedback
    text = (f"# z-plane designer: current loop by state feedback with integral action, T0 = {plant.T0!r} s\n"
            f"# poles placed at {', '.join(f'{complex(p):.6g}' for p in sf['poles'])}\n"
            "state w = 0\n"
            f"v = {plant.v_e!r} - {sf['k1']!r} * (i - {plant.i_e!r}) + {sf['kI']!r} * w\n"
            "w = w + (r - i)\n")
    law_lang.check(text, "v")
    return text


def outer_law(plant: Plant, Cz, inner=None, cfg=None) -> str:
    """The outer-loop design as a control law (``law.output = "v"``: the whole controller).

    The designed :math:`C(z)` gives :math:`i_{ref} = i_e + C(z)(r - x)` (no eq. 36: the design is on
    ``i_ref -> x``, :func:`outer_plant`), then the inner controller :math:`v = v_e + C_i(z)(i_{ref} - i)`
    (the one the plant model closed the current loop with: ``inner``, else the configuration's inner PID),
    written by :func:`maglev.law.from_control` with ``outer_sets = "i_ref"`` and the operating point as
    ``bias``. The built-in inner PID's anti-windup is not in the law (it matters only in saturation).
    """
    if inner is None:
        if cfg is None:
            raise ValueError("outer_law: give inner (C_i(z)) or cfg (its inner PID)")
        inner = cascade_design(cfg, plant.model.params).inner_pid.tf()
    return law_lang.from_control(plant.T0, outer=_minreal(ct.tf(Cz)), inner=_minreal(inner), outer_sets="i_ref",
                                 bias={"i_ref": plant.i_e, "v": plant.v_e})


def run_overrides(plant: Plant, text: str, step: float, step_time: float = 0.05) -> dict:
    """The overrides that run ``text`` in the engine on a step of ``step`` at ``step_time`` [s] from the design
    point at rest: the law (``law.source``, ``law.output`` from :func:`maglev.law.overrides`), a step reference
    without prefilter, and the plant starting at its equilibrium. The current loop: the current loop alone
    (``outer.kind = "none"``), the sphere held at ``x_e`` (``drive.std = 0``: ``x`` constant, ``c = 0``) and the
    anti-aliasing filter off, the loop :func:`current_plant` models; ``step`` [A]. The outer loop: ``step`` [m]."""
    ov = dict(law_lang.overrides(text))
    ov.update({"reference.kind": "step", "reference.mean": plant.i_e if plant.loop == "current" else plant.x_e,
               "reference.amplitude": step, "reference.step_time": step_time, "reference.prefilter": "none",
               "initial.x": plant.x_e, "initial.i": plant.i_e, "initial.c": 0.0})
    if plant.loop == "current":
        ov.update({"outer.kind": "none", "drive.mode": "random", "drive.mean": plant.x_e, "drive.std": 0.0,
                   "inner.anti_aliasing": False})
    return ov


__all__ = ["DesignModel", "Plant", "STRUCTURES", "closed_loop_poles", "controller", "current_law", "current_plant",
           "current_state_feedback", "deadbeat", "gain_at", "identified_model", "linearized_plant", "observer_controller",
           "outer_law",
           "outer_plant", "place_poles", "prediction", "root_locus", "run_overrides", "spec_model"]
