"""Small-signal models of the Pabst plant (eqs. 61-74 and 91-94).

Electrical subsystem linearized at an equilibrium ``(x_e, c_e = 0, i_e)`` (eq. 70)::

    d(di)/dt = dv / L(x_e) - R di / L(x_e) + 2 sqrt(m g k) / (x_e L(x_e)) c

and in the Laplace domain (eq. 71)::

    dI(s) = G_vi(s) dV(s) + G_xi(s) X(s),
    G_vi(s) = 1 / (s L(x_e) + R),     G_xi(s) = 2 sqrt(m g k) s / (x_e (s L(x_e) + R))

The thesis writes ``sqrt(m g k)``; with buoyancy the equilibrium current is ``x_e sqrt((m g - f_e)/k)``
(eq. 60) and the exact coefficient is ``2 sqrt((m g - f_e) k)``. ``buoyancy_in_gxi`` chooses; the
difference is 8e-5 relative for Table 1.

Mechanics with Stokes drag (eq. 94): ``dX/dU = 1 / (s (s + 3 pi eta D / m))``.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from scipy.optimize import brentq

from maglev.plant import PabstParams


def G_vi(p: PabstParams, x_e: float):
    """Voltage-to-current transfer function 1 / (s L(x_e) + R) [A/V] (eq. 71)."""
    return ct.tf([1.0], [p.L(x_e), p.R])


def gxi_gain(p: PabstParams, x_e: float, buoyancy_in_gxi: bool = False) -> float:
    """High-frequency gain of G_xi, 2 sqrt(m g k) / (x_e L(x_e)) [A/m]."""
    weight = p.m * p.g - (p.f_e if buoyancy_in_gxi else 0.0)
    return 2.0 * math.sqrt(weight * p.k) / (x_e * p.L(x_e))


def G_xi(p: PabstParams, x_e: float, buoyancy_in_gxi: bool = False):
    """Position-to-current (motional EMF) transfer function [A/m] (eq. 71)."""
    weight = p.m * p.g - (p.f_e if buoyancy_in_gxi else 0.0)
    return ct.tf([2.0 * math.sqrt(weight * p.k), 0.0], [x_e * p.L(x_e), x_e * p.R])


def monic_first_order(sys) -> tuple[float, float]:
    """For ``b s^n / (a1 s + a0)`` return ``(b/a1, a0/a1)``: the form K/(s+p) or K s/(s+p) of eq. 74."""
    num = np.atleast_1d(np.squeeze(sys.num[0][0]))
    den = np.atleast_1d(np.squeeze(sys.den[0][0]))
    return float(num[0] / den[0]), float(den[1] / den[0])


def gain_db(sys, w):
    """|G(jw)| in dB (w scalar or array) of a python-control system or a ``(num, den)`` pair in s."""
    w = np.asarray(w, float)
    if isinstance(sys, tuple):
        num, den = sys
        val = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    else:
        val = np.asarray(ct.frequency_response(sys, np.atleast_1d(w)).complex).reshape(w.shape)
    with np.errstate(divide="ignore"):
        db = 20 * np.log10(np.abs(val))
    return float(db) if db.ndim == 0 else db


def cutoff_frequency(sys, kind: str = "lowpass", drop_db: float = 3.0) -> float:
    """Frequency [rad/s] where |G| is ``drop_db`` below its pass-band gain (the first such point).

    ``lowpass``: relative to the gain at w -> 0 (the DC gain); ``highpass``: relative to w -> inf.
    The thesis takes the 3.0 dB point as the cut-off (section 3.2.1).
    """
    target = passband_gain_db(sys, kind) - drop_db
    grid = np.linspace(-6, 8, 281)  # log10 of w
    with np.errstate(invalid="ignore"):  # inf - inf for a loop without a finite pass band: no cut-off
        vals = gain_db(sys, 10 ** grid) - target
    order = range(len(grid) - 1) if kind == "lowpass" else range(len(grid) - 2, -1, -1)
    for j in order:
        fa, fb = vals[j], vals[j + 1]
        if fa == 0:
            return float(10 ** grid[j])
        if (fa > 0) != (fb > 0):
            return float(10 ** brentq(lambda lw: gain_db(sys, 10 ** lw) - target, grid[j], grid[j + 1], xtol=1e-13))
    raise ValueError("no cut-off found")


def passband_gain_db(sys, kind: str = "lowpass") -> float:
    return gain_db(sys, 1e-9 if kind == "lowpass" else 1e9)


def sensitivity(p: PabstParams, x_e: float, s: complex, dV: complex, X: complex) -> complex:
    """Sensitivity of dI(s) to x_e, S = (x_e / dI) d(dI)/dx_e (eqs. 72-73).

    ``S = (2 k s dV - 2 sqrt(m g k) s (s L1 + R) X) / ((s L(x_e) + R)(x_e dV + 2 sqrt(m g k) s X))``
    """
    q = math.sqrt(p.m * p.g * p.k)
    num = 2 * p.k * s * dV - 2 * q * s * (s * p.L1 + p.R) * X
    den = (s * p.L(x_e) + p.R) * (x_e * dV + 2 * q * s * X)
    return num / den


def sensitivity_numeric(p: PabstParams, x_e: float, s: complex, dV: complex, X: complex, h: float = 1e-7) -> complex:
    """The same sensitivity by a central difference of eq. 71 (a check of eq. 73)."""
    def dI(xe):
        L = p.L1 + 2 * p.k / xe
        return dV / (s * L + p.R) + 2 * math.sqrt(p.m * p.g * p.k) * s * X / (xe * (s * L + p.R))
    d = (dI(x_e * (1 + h)) - dI(x_e * (1 - h))) / (2 * x_e * h)
    return x_e / dI(x_e) * d


def mechanics_stokes(p: PabstParams):
    """dX/dU = 1 / (s (s + 3 pi eta D / m)) (eq. 94)."""
    return ct.tf([1.0], [1.0, p.stokes_pole, 0.0])


def bode_data(sys, w: np.ndarray | None = None) -> dict:
    """Magnitude [dB] and phase [deg] over w [rad/s] (default 0.01 .. 1e5 rad/s, 300 points)."""
    if w is None:
        w = np.logspace(-2, 5, 300)
    resp = ct.frequency_response(sys, w)
    mag = np.atleast_1d(np.squeeze(resp.magnitude))
    phase = np.atleast_1d(np.squeeze(resp.phase))
    return {"w": w, "f_hz": w / (2 * np.pi), "mag_db": 20 * np.log10(mag), "phase_deg": np.degrees(np.unwrap(phase))}
