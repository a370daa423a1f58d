"""The Pabst (2018) plant: a steel sphere under an electromagnet (eqs. 57-59, Table 1).

Spec sheet
----------
State ``(x, c, i)``

=====  ==========================================================  =======  ======================
name   meaning                                                     unit     range
=====  ==========================================================  =======  ======================
x      distance from the coil face plane to the sphere's centre,   m        D/2 <= x <= x_max
       positive downwards (gravity pulls x up)
c      velocity dx/dt, positive downwards                          m/s
i      coil current                                                A
=====  ==========================================================  =======  ======================

Input ``v``: coil voltage [V], saturated to ``[-v_max, v_max]`` by the controller's output stage.

Equations (Pabst 2018)::

    L(x)  = L1 + 2 k / x                                           (56)
    dx/dt = c                                                      (57)
    dc/dt = g - (k/m) (i/x)^2 - f_d(c)/m - f_e/m                   (58)
    di/dt = (v - R i + 2 k i c / x^2) / L(x)                       (59)

with the magnetic force ``f_mag = -k (i/x)^2`` (24), the buoyancy ``f_e = rho g pi D^3 / 6`` and the
drag of a smooth sphere ``f_d = 1/2 rho C_d(Re) A c |c|`` with Morrison's ``C_d(Re)`` (26-29),
``Re = rho |c| D / eta``. Written as ``3 pi eta D c + 1/2 rho A c |c| (C_d1 + C_d2 + C_d3)`` the
Stokes part ``24/Re`` stays finite at ``c = 0`` (eq. 25); eq. 28 is evaluated as
``0.411 r^0.06 / (1 + r^8)``, the same number without overflow at small ``r``.

Limits (section 2.2): the sphere cannot enter the coil: at ``x = D/2`` contact is perfectly
inelastic and the sphere stays on the face while the net force pushes it there. Past ``x_max`` the
sphere has left the working range and lies on the floor (also inelastic). The engine reports both
as events.

The physics functions below are compiled with numba and called by the engine's hot loop; with
``NUMBA_DISABLE_JIT=1`` they run as plain Python (the benchmark's baseline).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from maglev.config import PabstPlantConfig

DRAG_NONE, DRAG_STOKES, DRAG_MORRISON = 0, 1, 2
DRAG_CODES = {"none": DRAG_NONE, "stokes": DRAG_STOKES, "morrison": DRAG_MORRISON}

_TABLE_1 = PabstPlantConfig()  # Pabst (2018), Table 1: the configuration's defaults


@dataclass(frozen=True)
class PabstParams:
    """Table 1 of Pabst (2018), SI units (the defaults of ``plant`` in maglev/config.py, its one home, with
    each field's unit, meaning and range). Derived values are properties."""

    R: float = _TABLE_1.R  #: coil resistance [ohm]
    L1: float = _TABLE_1.L1  #: inductance with the sphere removed [H]
    k: float = _TABLE_1.k  #: magnetic force constant k = L0 x0 / 2 [N m^2 / A^2]
    m: float = _TABLE_1.mass  #: sphere mass [kg]
    D: float = _TABLE_1.D  #: sphere diameter [m]
    g: float = _TABLE_1.g  #: gravitational acceleration [m/s^2]
    rho: float = _TABLE_1.rho  #: air density [kg/m^3]
    eta: float = _TABLE_1.eta  #: air dynamic viscosity [N s/m^2]
    buoyancy: bool = _TABLE_1.buoyancy  #: include f_e
    x_max: float = _TABLE_1.x_max  #: lower travel limit [m]

    @classmethod
    def from_config(cls, plant) -> "PabstParams":
        return cls(R=plant.R, L1=plant.L1, k=plant.k, m=plant.mass, D=plant.D, g=plant.g, rho=plant.rho,
                   eta=plant.eta, buoyancy=plant.buoyancy, x_max=plant.x_max)

    @property
    def area(self) -> float:
        """Frontal area A = pi D^2 / 4 [m^2]."""
        return math.pi * self.D ** 2 / 4

    @property
    def volume(self) -> float:
        """Sphere volume pi D^3 / 6 [m^3]."""
        return math.pi * self.D ** 3 / 6

    @property
    def f_e(self) -> float:
        """Buoyancy force rho g pi D^3 / 6 [N] (0 when buoyancy is off)."""
        return self.rho * self.g * self.volume if self.buoyancy else 0.0

    @property
    def x_min(self) -> float:
        """Closest approach: the sphere touches the coil face at x = D/2 [m]."""
        return self.D / 2

    @property
    def weight(self) -> float:
        """Weight of the sphere m g [N]."""
        return self.m * self.g

    @property
    def hover_acceleration(self) -> float:
        """u at equilibrium, -(g - f_e/m) [m/s^2]: the magnetic acceleration that balances gravity and
        buoyancy (eq. 58 at rest; the u of eq. 36 that holds the sphere)."""
        return -(self.g - self.f_e / self.m)

    def open_loop_pole(self, x_e: float) -> float:
        """lambda = sqrt(2 (g - f_e/m) / x_e) [1/s]: the unstable pole of the mechanics linearized at x_e with
        the current held at i_e (eq. 58, d(k i^2/(m x^2))/dx at equilibrium; Figure 11's divergence)."""
        return math.sqrt(-2.0 * self.hover_acceleration / x_e)

    @property
    def stokes_pole(self) -> float:
        """3 pi eta D / m [1/s]: the drag pole of the linearized mechanics (eq. 94)."""
        return 3 * math.pi * self.eta * self.D / self.m

    def L(self, x: float) -> float:
        """Inductance L(x) = L1 + 2k/x [H] (eq. 56)."""
        return self.L1 + 2 * self.k / x

    def dL_dx(self, x: float) -> float:
        """Slope of the inductance dL/dx = -2k/x^2 [H/m] (eq. 56 differentiated)."""
        return -2 * self.k / x ** 2

    def magnetic_force(self, i: float, x: float) -> float:
        """Magnitude of the magnetic force k (i/x)^2 [N] (eqs. 16, 24); it pulls the sphere up."""
        return self.k * (i / x) ** 2

    def coenergy(self, i: float, x: float) -> float:
        """Magnetic co-energy W' = L(x) i^2 / 2 [J] (eq. 15)."""
        return 0.5 * self.L(x) * i ** 2

    def reynolds(self, c: float) -> float:
        """Reynolds number Re = rho |c| D / eta of the sphere at speed c [m/s] (eq. 21)."""
        return self.rho * abs(c) * self.D / self.eta

    def speed_at_reynolds(self, re: float) -> float:
        """The speed [m/s] at which Re reaches ``re`` (2: the end of the Stokes regime, Morrison 2013)."""
        return re * self.eta / (self.rho * self.D)

    def stokes_drag(self, c: float) -> float:
        """Stokes' drag 3 pi eta c D [N] (eq. 25), the same sign as c."""
        return 3 * math.pi * self.eta * c * self.D

    def x_e_for_voltage(self, v: float) -> float:
        """The largest equilibrium position whose voltage R i_e(x_e) fits in v [V] [m] (eq. 60: i_e grows
        in proportion to x_e)."""
        return v / (self.R * self.i_e(1.0))

    def x_e_for_current(self, i: float) -> float:
        """The equilibrium position whose current i_e(x_e) is i [A] [m] (eq. 60 inverted)."""
        return i / self.i_e(1.0)

    def i_e(self, x_e: float) -> float:
        """Equilibrium current i_e = x_e sqrt((m g - f_e) / k) [A] (eq. 60)."""
        return x_e * math.sqrt((self.m * self.g - self.f_e) / self.k)

    def v_e(self, x_e: float) -> float:
        """Equilibrium voltage v_e = R i_e [V]."""
        return self.R * self.i_e(x_e)


# ------------------------------------------------------------------------------------------
# Compiled physics (shared by every engine kernel that uses this plant)
# ------------------------------------------------------------------------------------------
# Morrison's drag as a table of phi(Re) = C_d(Re) Re / 24, so that f_d = 3 pi eta D c phi(Re):
# phi = 1 is Stokes' law (eq. 25). The hot loop evaluates a log, two exps and a division per step
# otherwise (46 ns of latency on its own); a 4-point interpolation in each octave of Re costs half
# and agrees with eqs. 26-29 to 1e-7 relative (checked by tests and the benchmark).
DRAG_OCT_LO, DRAG_OCT_HI, DRAG_CELLS = -20, 30, 256
DRAG_ROW = DRAG_CELLS + 3
DRAG_TABLE_SIZE = (DRAG_OCT_HI - DRAG_OCT_LO) * DRAG_ROW


def phi_direct(re):
    """phi(Re) = C_d Re / 24 from eqs. 26-29 (numpy), with eq. 28 written without overflow."""
    re = np.asarray(re, float)
    r2 = re / 263000.0
    rest = 2.6 * (re / 5.0) / (1 + (re / 5.0) ** 1.52) + 0.411 * r2 ** 0.06 / (1 + r2 ** 8) + 0.25 * (re / 1e6) / (1 + re / 1e6)
    return 1.0 + re * rest / 24.0


def drag_table():
    """Nodes of phi over Re in [2^-21, 2^30): per octave, DRAG_CELLS cells of the mantissa plus guards."""
    tab = np.empty((DRAG_OCT_HI - DRAG_OCT_LO, DRAG_ROW))
    j = np.arange(-1, DRAG_CELLS + 2)
    for row, e in enumerate(range(DRAG_OCT_LO, DRAG_OCT_HI)):
        tab[row] = phi_direct((0.5 + j / (2.0 * DRAG_CELLS)) * 2.0 ** e)
    return tab.ravel()


@njit(cache=True, nogil=True, inline="always")
def phi(re, tab, off):
    """phi(Re) from the table stored at ``tab[off:]`` (exact formula outside its range)."""
    m, e = math.frexp(re)
    if e <= DRAG_OCT_LO:
        return 1.0  # Re < 1e-6: Stokes to 1e-8
    if e >= DRAG_OCT_HI:
        r2 = re / 263000.0
        rest = (2.6 * (re / 5.0) / (1.0 + (re / 5.0) ** 1.52) + 0.411 * r2 ** 0.06 / (1.0 + r2 ** 8)
                + 0.25 * (re * 1e-6) / (1.0 + re * 1e-6))
        return 1.0 + re * rest / 24.0
    u = (m - 0.5) * (2.0 * DRAG_CELLS)
    j = int(u)
    f = u - j
    b = off + (e - DRAG_OCT_LO) * DRAG_ROW + j
    y0, y1, y2, y3 = tab[b], tab[b + 1], tab[b + 2], tab[b + 3]
    return y1 + 0.5 * f * (y2 - y0 + f * (2.0 * y0 - 5.0 * y1 + 4.0 * y2 - y3 + f * (3.0 * (y1 - y2) + y3 - y0)))


@njit(cache=True, nogil=True, inline="always")
def drag_force(c, k_stokes, k_re, model, tab, off):
    """Drag force on the sphere [N], same sign as c (it acts against the motion).

    ``k_stokes = 3 pi eta D``, ``k_re = rho D / eta`` (so ``Re = k_re |c|``); the Morrison table at
    ``tab[off:]`` (see :func:`drag_table`).
    """
    if c == 0.0 or model == DRAG_NONE:
        return 0.0
    ac = abs(c)
    f = k_stokes * ac
    if model == DRAG_MORRISON:
        f *= phi(k_re * ac, tab, off)
    return f if c > 0.0 else -f


def drag_coefficient(re: float) -> float:
    """Morrison's C_d(Re) of a smooth sphere, eqs. 26-29 exactly as printed (Re > 0)."""
    return (24.0 / re + 2.6 * (re / 5.0) / (1 + (re / 5.0) ** 1.52)
            + 0.411 * (re / 263000.0) ** -7.94 / (1 + (re / 263000.0) ** -8.00)
            + 0.25 * (re / 1e6) / (1 + re / 1e6))


def drag_force_direct(c: float, p: PabstParams) -> float:
    """Eqs. 26-29 exactly as printed, f_d = 1/2 rho C_d A c^2 sign(c); an independent check (c != 0)."""
    cd = drag_coefficient(p.reynolds(c))
    return math.copysign(0.5 * p.rho * cd * p.area * c * c, c)


@njit(cache=True, nogil=True, inline="always")
def derivatives(x, c, i, v, f_ext, R, L1, k, inv_m, g, f_e, k_stokes, k_re, drag_model, tab, off):
    """Right-hand side of eqs. 57-59 and the two disturbance signals.

    ``inv_m = 1/m``. Returns ``(dx, dc, di, f_d, e_a)`` with the drag force ``f_d`` [N] and the
    motional EMF ``e_a = 2 k i c / x^2`` [V] (the back-EMF term of eq. 59).
    """
    f_d = drag_force(c, k_stokes, k_re, drag_model, tab, off)
    inv_x = 1.0 / x
    r = i * inv_x
    e_a = 2.0 * k * r * c * inv_x
    dc = g - (k * r * r + f_d + f_e - f_ext) * inv_m
    di = (v - R * i + e_a) / (L1 + 2.0 * k * inv_x)
    return c, dc, di, f_d, e_a
