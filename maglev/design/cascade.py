"""Design of the Pabst (2018) cascade from its specifications (section 3.2).

Inner current loop (section 3.2.1)
    Plant ``G(s) = G_vi(s) H_f(s)`` at ``x_e`` with the anti-aliasing filter ``H_f = 1/(tau_f s + 1)``
    (eq. 75). A second-order target ``s^2 + 2 zeta w_n s + w_n^2`` (eq. 76) meets the settling time
    ``t_a = 4 / (zeta w_n)`` and the bandwidth ``w_b`` (3.0 dB of attenuation, the thesis's
    definition); ``tau_f = 1 / w_b``. The PID (eq. 39)
    places a third pole at ``-5 zeta w_n`` (eq. 77); matching eq. 78 gives ``K_p, T_i, T_d``.

Outer position loop (section 3.2.2), on the linearized plant ``1/s^2``
    PD (eqs. 95-98): ``K_d = 2 zeta w_n``, ``K_p = w_n^2`` from settling time and overshoot.
    PID ``K (s + a)^2 / s`` (eqs. 99-101): all three poles equally dominant, ``s = -sigma`` and
    ``-sigma +- j w_d``, ``sigma = 4 / t_a``; matching eq. 99 with eq. 101 gives ``K = 3 sigma`` and
    ``3 a^2 - 6 sigma a + 2 sigma^2 = 0``, ``a = sigma (1 + 1/sqrt(3))`` (the larger root).
    Prefilters: PD, first order with ``tau = T_d``; PID, ``H_z(s) = 1/(T_i T_d s^2 + T_i s + 1)``
    (eq. 102) or a first-order low-pass with the bandwidth of ``H_z``. The x filter before sampling
    has ``tau = 1 / w_b`` of the closed outer loop.

Discrete PID forms (section 2.4), ``T_0 = 1/f_0``:
    1. eq. 41, position form, trapezoidal integral (the running sum that eq. 41 leaves out as printed)
    2. eqs. 42-45, velocity form ``u[n] = u[n-1] + q0 e[n] + q1 e[n-1] + q2 e[n-2]``
    3. eqs. 47-53, ZOH transform of the PID with lagged derivative ``T_d s / (1 + T_1 s)``,
       ``(q0 + q1 z^-1 + q2 z^-2) / (1 + p1 z^-1 + p2 z^-2)``, ``gamma = -exp(-T_0/T_1)``
       (eq. 53 prints ``T_i`` in the exponent; the derivation of eq. 47 gives ``T_1``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.optimize import brentq

from maglev.design.loop import zoh
from maglev.design.report import pt_number
from maglev.linear import cutoff_frequency
from maglev.plant import PabstParams


class DesignError(ValueError):
    """A specification that no design of this form can meet; the message says what to relax."""


# ------------------------------------------------------------------------------------------
# second-order specifications
# ------------------------------------------------------------------------------------------
def bandwidth_second_order(zeta: float, wn: float, drop_db: float = 3.0) -> float:
    """Bandwidth [rad/s] of ``w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)``: where |T| is ``drop_db`` below 1.

    The thesis takes the cut-off at an attenuation of 3.0 dB (section 3.2.1); with ``drop_db =
    10 log10(2) = 3.0103`` this is the textbook ``w_n sqrt(1 - 2 zeta^2 + sqrt(4 zeta^4 - 4 zeta^2 + 2))``.
    """
    q = 10 ** (drop_db / 10)  # |T|^-2 at the cut-off
    b = 2 - 4 * zeta * zeta
    r = (b + math.sqrt(b * b - 4 * (1 - q))) / 2
    return wn * math.sqrt(r)


def zeta_from_overshoot(overshoot: float) -> float:
    """Damping ratio of a second-order step response with the given overshoot (fraction)."""
    ln = math.log(overshoot)
    return -ln / math.sqrt(math.pi ** 2 + ln ** 2)


def second_order_from_settling_and_bandwidth(settling_time: float, bandwidth_hz: float) -> tuple[float, float]:
    """``(zeta, w_n)`` with ``4/(zeta w_n) = t_a`` and a 3.0 dB bandwidth of ``2 pi f_b``."""
    sigma = 4.0 / settling_time
    wb = 2 * math.pi * bandwidth_hz

    def f(z):
        return bandwidth_second_order(z, sigma / z) - wb

    lo, hi = 1e-4, 1.0 - 1e-12
    if f(lo) * f(hi) > 0:
        raise DesignError(
            f"no damping ratio in (0, 1) gives settling time {settling_time:g} s with bandwidth {bandwidth_hz:g} Hz;"
            f" at zeta = 1 the bandwidth is {bandwidth_second_order(1.0, sigma) / (2 * math.pi):.4g} Hz:"
            " relax one of the two (a shorter settling time or a lower bandwidth)")
    z = brentq(f, lo, hi, xtol=1e-15)
    return z, sigma / z


# ------------------------------------------------------------------------------------------
# inner loop
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InnerDesign:
    zeta: float
    wn: float
    tau_f: float  #: anti-aliasing time constant [s]
    kp: float  #: [V/A]
    ti: float  #: [s]
    td: float  #: [s]
    x_e: float  #: design equilibrium [m]
    L_e: float  #: L(x_e) [H]

    @property
    def target_poles(self) -> np.ndarray:
        """Roots of eq. 77: ``-zeta w_n +- j w_n sqrt(1 - zeta^2)`` and ``-5 zeta w_n``."""
        return np.roots([1, 7 * self.zeta * self.wn, (1 + 10 * self.zeta ** 2) * self.wn ** 2, 5 * self.zeta * self.wn ** 3])


def inner_gains(p: PabstParams, zeta: float, wn: float, tau_f: float, x_e: float) -> tuple[float, float, float]:
    """``K_p, T_i, T_d`` that make eq. 78 equal eq. 77."""
    L = p.L(x_e)
    kp = (1 + 10 * zeta ** 2) * wn ** 2 * tau_f * L - p.R
    if kp <= 0:
        raise DesignError(f"the specification gives K_p = {kp:.4g} <= 0: ask for a faster inner loop")
    ti = kp / (5 * zeta * wn ** 3 * tau_f * L)
    td = (7 * zeta * wn * tau_f * L - L - tau_f * p.R) / kp
    if td < 0:
        raise DesignError(f"the specification gives T_d = {td:.4g} s < 0: the filter is too slow for these poles")
    return kp, ti, td


def design_inner(p: PabstParams, settling_time: float = 10e-3, bandwidth_hz: float = 100.0,
                 x_e: float | None = None, tau_f: float | None = None) -> InnerDesign:
    """Inner PID from settling time and bandwidth (section 3.2.1); ``x_e`` defaults to D/2."""
    x_e = p.x_min if x_e is None else x_e
    zeta, wn = second_order_from_settling_and_bandwidth(settling_time, bandwidth_hz)
    tau = 1.0 / (2 * math.pi * bandwidth_hz) if tau_f is None else tau_f
    kp, ti, td = inner_gains(p, zeta, wn, tau, x_e)
    return InnerDesign(zeta=zeta, wn=wn, tau_f=tau, kp=kp, ti=ti, td=td, x_e=x_e, L_e=p.L(x_e))


def inner_closed_loop_poles(p: PabstParams, kp: float, ti: float, td: float, tau_f: float, x_e: float) -> np.ndarray:
    """Roots of eq. 78 for given gains (the analog closed loop)."""
    L = p.L(x_e)
    return np.roots([1, (L + tau_f * p.R + kp * td) / (tau_f * L), (p.R + kp) / (tau_f * L), kp / (tau_f * ti * L)])


# ------------------------------------------------------------------------------------------
# discrete PID coefficients
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DiscretePID:
    """Coefficients of one discretization; ``(num, den)`` in powers of z^-1 (den[0] = 1)."""

    form: int
    T0: float
    num: tuple[float, float, float]
    den: tuple[float, float, float]
    integral: bool  #: has integral action (an integrator pole at z = 1)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: form 1: (K_p, T_0/T_i, T_d/T_0)

    def tf(self):
        """C(z) as a python-control discrete transfer function (in powers of z)."""
        return ct.tf(list(self.num), list(self.den), self.T0)


def pid_discrete(kp: float, ti: float | None, td: float, T0: float, form: int, t1_ratio: float = 0.1,
                 literal_eq41: bool = False, literal_eq53: bool = False) -> DiscretePID:
    """Discrete PID of the thesis's forms 1-3 (``ti = None``: no integral action, a PD)."""
    inv_ti = 0.0 if ti is None else 1.0 / ti
    if form in (1, 2):
        # eq. 41 differenced (eqs. 43-45); form 1 keeps the position form in the kernel
        q0 = kp * (1 + T0 * inv_ti / 2 + td / T0)
        q1 = -kp * (1 + 2 * td / T0 - T0 * inv_ti / 2)
        q2 = kp * td / T0
        if form == 1 and literal_eq41:
            # as printed: u[n] = Kp [e[n] + T0/Ti (e[n-1] + e[n]) / 2 + Td/T0 (e[n] - e[n-1])], no sum
            a = kp * (1 + T0 * inv_ti / 2 + td / T0)
            b = kp * (T0 * inv_ti / 2 - td / T0)
            return DiscretePID(1, T0, (a, b, 0.0), (1.0, 0.0, 0.0), False, (kp, T0 * inv_ti, td / T0))
        integral = ti is not None
        return DiscretePID(form, T0, (q0, q1, q2), (1.0, -1.0, 0.0), integral, (kp, T0 * inv_ti, td / T0))
    if form == 3:
        t1 = t1_ratio * td
        if t1 <= 0:
            raise DesignError("discretization 3 needs T_d > 0 (the lagged derivative T_d s / (1 + T_1 s))")
        gamma = -math.exp(-T0 / (ti if literal_eq53 else t1)) if (ti is not None or not literal_eq53) else 0.0
        q0 = kp * (1 + td / t1)
        q1 = -kp * (1 - gamma + 2 * td / t1 - T0 * inv_ti)
        q2 = kp * (td / t1 + gamma * (T0 * inv_ti - 1))
        p1 = gamma - 1
        p2 = -gamma
        return DiscretePID(3, T0, (q0, q1, q2), (1.0, p1, p2), ti is not None)
    raise DesignError(f"unknown discretization {form}; allowed: 1, 2, 3")


def discrete_inner_poles(p: PabstParams, pid: DiscretePID, tau_f: float, x_e: float, anti_aliasing: bool = True,
                         delay: bool = False) -> np.ndarray:
    """z-plane closed-loop poles of the sampled inner loop: C(z) with ZOH(G_vi H_f) at T_0.

    ``delay``: one sample of computation delay, a factor z^-1 in the loop (the v computed at n T0
    acts from (n+1) T0).
    """
    G = ct.tf([1.0], [p.L(x_e), p.R])
    if anti_aliasing:
        G = G * ct.tf([1.0], [tau_f, 1.0])
    Gz = ct.c2d(ct.ss(G), pid.T0, method="zoh")
    loop = ct.ss(pid.tf()) * Gz
    if delay:
        loop = loop * ct.ss(ct.tf([1.0], [1.0, 0.0], pid.T0))
    cl = ct.feedback(loop, 1)
    return np.asarray(ct.poles(cl))


# ------------------------------------------------------------------------------------------
# outer loop
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OuterDesign:
    kind: str  #: "pd" or "pid"
    kp: float  #: eq. 39 form [1/s^2]
    ti: float | None  #: [s] (None for PD)
    td: float  #: [s]
    poles: tuple[complex, ...]
    zeta: float = float("nan")  #: PD only
    wn: float = float("nan")  #: PD only
    K: float = float("nan")  #: PID only, eq. 100
    a: float = float("nan")  #: PID only [rad/s]
    sigma: float = float("nan")
    wd: float = float("nan")

    def controller_polys(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of C(s), eq. 95 or eq. 100."""
        if self.ti is None:
            return np.array([self.kp * self.td, self.kp]), np.array([1.0])
        return np.array([self.kp * self.ti * self.td, self.kp * self.ti, self.kp]), np.array([self.ti, 0.0])

    def closed_loop_polys(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of X/X_ref = C / (s^2 + C) on the plant 1/s^2."""
        num, den = self.controller_polys()
        return num, np.polyadd(np.polymul(den, [1.0, 0.0, 0.0]), num)

    def controller(self):
        """C(s) as a python-control transfer function."""
        return ct.tf(*self.controller_polys())

    def closed_loop(self):
        """X/X_ref as a python-control transfer function."""
        return ct.tf(*self.closed_loop_polys())

    @property
    def bandwidth(self) -> float:
        """Bandwidth of the closed loop at 3.0 dB of attenuation [rad/s]."""
        return cutoff_frequency(self.closed_loop_polys(), "lowpass")


def design_outer_pd(settling_time: float = 0.05, overshoot: float = 0.03) -> OuterDesign:
    """PD on 1/s^2 (eqs. 96-98)."""
    zeta = zeta_from_overshoot(overshoot)
    wn = 4.0 / (zeta * settling_time)
    kp = wn ** 2
    kd = 2 * zeta * wn
    poles = tuple(np.roots([1, kd, kp]))
    return OuterDesign("pd", kp=kp, ti=None, td=kd / kp, poles=poles, zeta=zeta, wn=wn)


def design_outer_pid(settling_time: float = 0.1) -> OuterDesign:
    """PID ``K (s+a)^2/s`` on 1/s^2 with poles ``-sigma, -sigma +- j w_d`` (eqs. 99-101)."""
    sigma = 4.0 / settling_time
    K = 3 * sigma
    a = sigma * (1 + 1 / math.sqrt(3))
    wd2 = 2 * a * K - 3 * sigma ** 2
    wd = math.sqrt(wd2)
    kp, ti, td = 2 * a * K, 2 / a, 1 / (2 * a)
    poles = tuple(np.roots([1, K, 2 * a * K, a * a * K]))
    return OuterDesign("pid", kp=kp, ti=ti, td=td, poles=poles, K=K, a=a, sigma=sigma, wd=wd)


def outer_from_gains(kind: str, kp: float, ti: float | None, td: float) -> OuterDesign:
    """An OuterDesign from explicit eq.-39 gains (a student's slider values)."""
    if kind == "pd":
        poles = tuple(np.roots([1, kp * td, kp]))
        return OuterDesign("pd", kp=kp, ti=None, td=td, poles=poles)
    poles = tuple(np.roots([1, kp * td, kp, kp / ti]))
    return OuterDesign("pid", kp=kp, ti=ti, td=td, poles=poles)


# ------------------------------------------------------------------------------------------
# prefilters
# ------------------------------------------------------------------------------------------
def compensator_model(compensator, p: PabstParams) -> tuple[float, float]:
    """(m, k) the feedback linearization (eq. 36) assumes: the compensator's own values
    (``[compensator]`` mass, k: a wrong model on purpose), else the plant's."""
    return (compensator.mass if compensator.mass is not None else p.m,
            compensator.k if compensator.k is not None else p.k)


def compensator_current(x: float, u: float, m: float, k: float) -> float:
    """Feedback linearization, eq. 36: the current i_ref = x sqrt(-m u / k) [A] that gives the
    acceleration u [m/s^2] (u <= 0: the magnet only pulls) at x [m] for the model (m, k).
    The engine's kernel computes the same expression inline, with x clipped at 0."""
    return x * math.sqrt(-m * u / k)


def hz_prefilter(ti: float, td: float) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of H_z(s) = 1/(T_i T_d s^2 + T_i s + 1), the reciprocal of the PID's zeros (eq. 102)."""
    return np.array([1.0]), np.array([ti * td, ti, 1.0])


def hz_first_order_tau(ti: float, td: float) -> float:
    """Time constant of the first-order low-pass with the bandwidth of H_z [s]."""
    return 1.0 / cutoff_frequency(hz_prefilter(ti, td), "lowpass")


def prefilter_discrete(kind: str, h: float, tau: float | None = None, ti: float | None = None,
                       td: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Exact (ZOH) discretization at the integration step ``h`` as a 2-state system.

    Returns ``(Ad, Bd, Cd, active)``: ``z' = Ad z + Bd r``, ``y = Cd z``; ``active = False`` passes ``r``.
    """
    Ad, Bd, Cd = np.zeros((2, 2)), np.zeros(2), np.zeros(2)
    if kind == "none":
        return Ad, Bd, Cd, False
    if kind == "first_order":
        e = math.exp(-h / tau)
        Ad[0, 0], Bd[0], Cd[0] = e, 1 - e, 1.0
        return Ad, Bd, Cd, True
    if kind == "hz":
        a2, a1 = ti * td, ti  # z = (y, dy/dt): a2 y'' + a1 y' + y = r
        A = np.array([[0.0, 1.0], [-1.0 / a2, -a1 / a2]])
        Ad, Bd = zoh(A, np.array([0.0, 1.0 / a2]), h)
        return Ad, Bd, np.array([1.0, 0.0]), True
    raise DesignError(f"unknown prefilter '{kind}'")


# ------------------------------------------------------------------------------------------
# the whole cascade: what the kernel runs, and its report
# ------------------------------------------------------------------------------------------
@dataclass
class CascadeDesign:
    """What :func:`cascade_design` decided: the inner and outer designs (None where none), the gains in use,
    their discrete forms, the x filter's and the reference prefilter's time constants, and the problems."""

    problems: list = field(default_factory=list)
    problems_pt: list = field(default_factory=list)  #: the same lines in Portuguese

    def problem(self, en: str, pt: str) -> None:
        self.problems.append(en)
        self.problems_pt.append(pt)
    inner: "InnerDesign | None" = None
    inner_gains: dict = field(default_factory=dict)
    inner_pid: "DiscretePID | None" = None
    outer: "OuterDesign | None" = None
    outer_pid: "DiscretePID | None" = None
    tau_x: float = 1e-3
    prefilter_kind: str = "none"
    prefilter_tau: float | None = None


def cascade_design(cfg, p: PabstParams) -> "CascadeDesign":
    """The controllers of the cascade from a configuration: the thesis's design from its specification
    (section 3.2), or the gains the user typed; each problem found is a line of ``problems``."""
    ic, oc = cfg.inner, cfg.outer
    T0 = cfg.sampling.T0
    d = CascadeDesign()
    try:
        d.inner = design_inner(p, ic.settling_time, ic.bandwidth_hz, ic.design_x, ic.tau_f)
    except DesignError as exc:
        d.inner = None
        d.problem(f"inner: {exc}", f"malha interna: {exc}")
    di = d.inner
    kp = ic.kp if ic.kp is not None else (di.kp if di else 0.0)
    ti = ic.ti if ic.ti is not None else (di.ti if di else 1.0)
    td = ic.td if ic.td is not None else (di.td if di else 0.0)
    tau_f = ic.tau_f if ic.tau_f is not None else (di.tau_f if di else 1.0 / (2 * math.pi * ic.bandwidth_hz))
    d.inner_gains = {"kp": kp, "ti": ti, "td": td, "tau_f": tau_f}
    try:
        d.inner_pid = pid_discrete(kp, ti, td, T0, ic.discretization, ic.t1_ratio, ic.literal_eq41, ic.literal_eq53)
    except DesignError as exc:
        d.problem(f"inner: {exc}", f"malha interna: {exc}")
        d.inner_pid = pid_discrete(kp, ti, td, T0, 2)

    d.outer = None
    if oc.kind != "none":
        spec = design_outer_pid(oc.settling_time) if oc.kind == "pid" else design_outer_pd(oc.settling_time, oc.overshoot)
        if oc.kp is None and oc.ti is None and oc.td is None:
            d.outer = spec
        else:
            d.outer = outer_from_gains(oc.kind, oc.kp if oc.kp is not None else spec.kp,
                                             (oc.ti if oc.ti is not None else spec.ti) if oc.kind == "pid" else None,
                                             oc.td if oc.td is not None else spec.td)
        d.outer_pid = pid_discrete(d.outer.kp, d.outer.ti, d.outer.td, T0, 2)
        try:
            bw = d.outer.bandwidth
        except ValueError:
            bw = float("nan")
            d.problem("outer: the closed outer loop has no 3 dB point (it is unstable): set tau_x by hand",
                      "malha externa: a malha externa fechada não tem ponto de 3 dB (é instável): dê tau_x à mão")
        d.tau_x = oc.tau_x if oc.tau_x is not None else (1.0 / bw if math.isfinite(bw) and bw > 0 else 1e-3)
    else:
        d.outer_pid = None
        d.tau_x = oc.tau_x if oc.tau_x is not None else 1e-3

    # reference prefilter
    rc = cfg.reference
    kind = rc.prefilter
    if kind == "auto":
        kind = "none" if d.outer is None else "first_order"
    d.prefilter_kind = kind
    d.prefilter_tau = None
    if kind == "first_order":
        if rc.prefilter_tau is not None:
            d.prefilter_tau = rc.prefilter_tau
        elif d.outer is not None and d.outer.kind == "pid":
            d.prefilter_tau = hz_first_order_tau(d.outer.ti, d.outer.td)
        elif d.outer is not None:
            d.prefilter_tau = d.outer.td  # PD: tau = T_d (section 3.2.2)
        else:
            d.prefilter_tau = 1e-3
    if kind == "first_order" and not d.prefilter_tau > 0:
        d.problem("reference.prefilter: the first-order prefilter needs tau > 0 (T_d = 0?); using none",
                  "reference.prefilter: o pré-filtro de primeira ordem precisa de tau > 0 (T_d = 0?); sem pré-filtro")
        d.prefilter_kind = kind = "none"
    if kind == "hz" and (d.outer is None or d.outer.kind != "pid"):
        d.problem("reference.prefilter: 'hz' needs the outer PID (it is the reciprocal of its zeros); using none",
                  "reference.prefilter: 'hz' precisa do PID externo (é o inverso dos zeros dele); sem pré-filtro")
        d.prefilter_kind = kind = "none"
    return d
