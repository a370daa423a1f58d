"""Design in the z domain: the current loop's plant sampled with the hold, a PI placed in z, the poles
the discretizations put where Pabst (2018, section 2.4) says, the sampling zeros, and the rule of thumb
that reads a damping off a phase margin.

The thesis designs every controller in s and discretizes it (eqs. 41-53); section 3.2.1 says a second-order
controller cannot be placed in z on ``G(s) = G_vi(s) H_f(s)``: Isermann's condition ``n_m = 1 - n_d`` (order
``n_m``, dead time ``n_d`` samples) holds for a first-order plant without dead time. ``G_vi`` alone is such a
plant, and a PI in z is placed on it here (:func:`pi_pole_placement`), with and without one sample of
computation delay (:func:`pi_closed_loop_poles`, :func:`pi_law`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np


def first_order_zoh(R: float, L: float, T0: float) -> tuple[float, float]:
    """``G_vi(s) = 1/(L s + R)`` sampled with a zero-order hold: ``G_vi(z) = b / (z - a)``.

    .. math:: a = e^{-R T_0 / L}, \\qquad b = \\frac{1 - a}{R}

    Parameters
    ----------
    R : float
        Coil resistance [ohm].
    L : float
        Inductance at the design point, ``L(x_e)`` of eq. 56 [H].
    T0 : float
        Sampling period [s].

    Returns
    -------
    (a, b) : tuple of float
        The pole ``a`` [1] and the gain ``b`` [A/V] of the sampled plant (``i[n+1] = a i[n] + b v[n]``).
    """
    a = math.exp(-R * T0 / L)
    return a, (1.0 - a) / R


def pi_pole_placement(a: float, b: float, z1: float, z2: float) -> tuple[float, float]:
    """The PI in z ``C(z) = (q_0 + q_1 z^{-1}) / (1 - z^{-1})`` that places the closed loop of ``b/(z - a)``.

    The characteristic polynomial of the loop is

    .. math:: (z - 1)(z - a) + b (q_0 z + q_1) = (z - z_1)(z - z_2)

    hence :math:`q_0 = (1 + a - z_1 - z_2)/b` and :math:`q_1 = (z_1 z_2 - a)/b` [V/A]. ``z1 = z2 = 0`` is the
    deadbeat design (every pole at the origin: the sampled step settles in two samples); ``z1 = a, z2 = 0``
    cancels the plant's pole with the PI's zero (``q_0 = 1/b``: the step in one sample, the pole ``a``
    left in the loop for a disturbance at the plant's input).

    Parameters
    ----------
    a, b : float
        The sampled plant (:func:`first_order_zoh`): pole [1], gain [A/V].
    z1, z2 : float
        The closed-loop poles in z (real) [1].

    Returns
    -------
    (q0, q1) : tuple of float
        Coefficients [V/A] of ``v[n] = v[n-1] + q_0 e[n] + q_1 e[n-1]``.
    """
    return (1.0 + a - z1 - z2) / b, (z1 * z2 - a) / b


def pi_closed_loop_poles(a: float, b: float, q0: float, q1: float, delay: int = 0) -> np.ndarray:
    """Closed-loop poles of the PI ``(q_0 + q_1 z^{-1})/(1 - z^{-1})`` on ``b / (z - a)``, with ``delay``
    samples of computation delay (``z^{-d}``: the voltage computed at ``n T_0`` acts from ``(n + d) T_0``).

    .. math:: z^d (z - 1)(z - a) + b (q_0 z + q_1) = 0

    Returns the roots [1], largest ``|z|`` first.
    """
    char = np.polymul(np.polymul([1.0] + [0.0] * int(delay), [1.0, -1.0]), [1.0, -a])
    char = np.polyadd(char, [b * q0, b * q1])
    r = np.roots(char)
    return r[np.argsort(-np.abs(r))]


def pi_law(poles: str = "deadbeat", predictor: bool = False) -> str:
    """The text of a control law (docs/control-law.md) of the PI placed in z on ``G_vi(z)`` at ``x_e = D/2``.

    ``poles``: ``"deadbeat"`` (both at 0) or ``"cancel"`` (``a`` and 0). The law computes ``a``, ``b`` from the
    plant it is given (``L(D/2) = L_1 + 2k/(D/2)``, eq. 56; :func:`first_order_zoh`), saturates its voltage
    at ``+-v_max`` and keeps the saturated voltage in its recursion (anti-windup, as Discretization 2 does).
    ``predictor``: the law predicts the current one sample ahead, ``i_p = a i[n] + b v[n-1]`` (the voltage
    computed at the previous sample is the one acting until the next), and closes the PI on ``i_p``: with one
    sample of computation delay the loop then has the poles of the loop without it, and one more at 0.
    """
    z = {"deadbeat": ("0", "0"), "cancel": ("a", "0")}[poles]
    lines = [f"# PI placed in z on G_vi(z) = b/(z - a): poles {z[0]}, {z[1]}" + (", on the predicted current" if predictor else ""),
             "state e1 = 0", "state v1 = 0",
             "Lx = L1 + 2 * k / (D / 2)", "a = exp(-R * T0 / Lx)", "b = (1 - a) / R",
             f"q0 = (1 + a - {z[0]} - {z[1]}) / b", f"q1 = ({z[0]} * {z[1]} - a) / b"]
    lines += ["e = r - (a * i + b * v1)"] if predictor else ["e = r - i"]
    lines += ["v = clip(v1 + q0 * e + q1 * e1, -v_max, v_max)", "v1 = v", "e1 = e"]
    return "\n".join(lines) + "\n"


def derivative_pole(Td: float, T1: float, T0: float, method: str = "tustin") -> float:
    """The pole in z of the derivative ``T_d s / (1 + T_1 s)`` (eq. 46's lagged derivative; ``T1 = 0``: eq. 40's
    pure ``T_d s``) discretized by python-control's ``c2d`` with ``method`` (``"tustin"`` or ``"zoh"``) [1].

    A pure derivative is improper and ``c2d`` takes none: its pole is the zero of the discretized
    ``1 / (T_d s)``, the same substitution inverted (Tustin: :math:`s = \\frac{2}{T_0}\\frac{z-1}{z+1}`, so the
    pole is :math:`z = -1`, Isermann's, whatever ``T_d`` and ``T_0``). With the lag, Tustin puts it at
    :math:`(1 - T_0/(2T_1)) / (1 + T_0/(2T_1))` and the hold at :math:`e^{-T_0/T_1}` (eq. 47's ``gamma``).
    """
    if T1 == 0.0:
        if method == "zoh":  # the hold of a pure derivative is an impulse: no finite pole to give
            raise ValueError("derivative_pole: a pure derivative has no zero-order-hold equivalent")
        inv = ct.c2d(ct.tf([1.0], [Td, 0.0]), T0, method=method)
        return float(np.real(ct.zeros(inv)[0]))
    d = ct.c2d(ct.tf([Td, 0.0], [T1, 1.0]), T0, method=method)
    return float(np.real(ct.poles(d)[0]))


def sampling_zeros(G, T0: float) -> np.ndarray:
    """Zeros [1] of the continuous ``G`` sampled with a zero-order hold at ``T0`` [s] (python-control ``c2d``),
    largest ``|z|`` first. A plant of relative degree ``r`` gains ``r - 1`` of them; as ``T0 -> 0`` they tend
    to the zeros of the Euler-Frobenius polynomial (``-1`` for ``r = 2``; ``-3.73`` and ``-0.27`` for ``r = 3``)."""
    z = np.asarray(ct.zeros(ct.c2d(G, T0, method="zoh")), dtype=complex)
    return z[np.argsort(-np.abs(z))]


def zeta_from_phase_margin(pm_deg: float) -> float:
    """The rule of thumb ``zeta ~ PM / 100`` (PM in degrees): the damping a second-order loop ``w_n^2 / (s (s + 2
    zeta w_n))`` has for its phase margin, good to a few per cent up to about 60 deg [1]. A loop that is not of
    that form (an unstable plant, the PID's zeros, a filter in the loop) need not follow it."""
    return float(pm_deg) / 100.0
