"""The Specht (2025) plant: the printed linear model and a nonlinear ball-under-magnet behind it.

Spec sheet
----------
The source's text names the state ``(Δp, Δṗ, Δi)`` but its matrices are ordered ``[p, i, ṗ]``
(row 1 of ``A`` is ``dΔp/dt = Δṗ`` = the third state; row 2 is ``dΔi/dt = -7.5 Δi + 2.5 Δu``). This
module uses the matrices' order, :data:`STATE_ORDER` = ``("p", "i", "p_dot")``, everywhere (gains
``K = [k1 k2 k3]`` multiply ``[Δp, Δi, Δṗ]``)::

        [ 0     0     1 ]        [ 0   ]
    A = [ 0   -R/L    0 ]    B = [ 1/L ]    C = [1 0 0]
        [ a_x  -a_i   0 ]        [ 0   ]

with the printed ``R/L = 7.5 1/s``, ``1/L = 2.5 1/H``, ``a_x = 244.75 1/s^2``, ``a_i = 13.9929
m/(A s^2)``. The input ``Δu`` is the coil-voltage deviation [V] from the equilibrium voltage.

Nonlinear plant (this module's reading of the model; the source gives only the linearization)::

    dp/dt    = ṗ
    di/dt    = (v - R i) / L                                  (constant inductance)
    d ṗ/dt   = g - (k/m) (i/p)^2 + f_ext/m                     (force -k i^2 / p^2, upwards)

``p`` is the distance of the ball below the magnet face, positive downwards, so gravity increases
``ṗ``. At the equilibrium ``(p0, i0)`` with ``g = (k/m0) i0^2/p0^2`` the linearization is

    d(dṗ/dt)/dp = 2 (k/m0) i0^2 / p0^3 = 2 g / p0  = a_x
    d(dṗ/dt)/di = -2 (k/m0) i0 / p0^2  = -2 g / i0 = -a_i

hence the derived parameters (g = 9.81 m/s^2):

=======  ============================  ====================  =========
symbol   from the printed entries      value                 unit
=======  ============================  ====================  =========
L        1 / B[1]                      0.4                   H
R        (R/L) L                       3.0                   ohm
p0       2 g / a_x                     0.080163              m
i0       2 g / a_i                     1.40214               A
v0       R i0                          4.2064                V
k        m0 g p0^2 / i0^2              1.6032e-3 (m0=0.05)   N m^2/A^2
=======  ============================  ====================  =========

The linear entries do not depend on the mass; ``k`` does: :attr:`SpechtParams.model_mass` is the
mass at which the printed model holds, and the true ``mass`` may differ (then the equilibrium
current changes and the reference gain no longer gives zero error). Because the inductance is
constant and the force depends only on ``(p, i)``, the Jacobian of the nonlinear plant at
``(p0, i0)`` is exactly ``(A, B)`` (tested).

Limits: the ball stops on the magnet face at ``p = x_min`` (inelastic, stays while pulled there)
and lies on the floor past ``x_max``; the coil voltage ``v = v0 + Δu`` saturates at ``±v_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

STATE_ORDER = ("p", "i", "p_dot")  #: order of the printed A, B (not the text's (Δp, Δṗ, Δi))
STATE_UNITS = ("m", "A", "m/s")


@dataclass(frozen=True)
class SpechtParams:
    """Printed linear entries (SI units) and the nonlinear parameters derived from them."""

    a_x: float = 244.75  #: A[2,0] = 2 g / p0 [1/s^2]
    a_i: float = 13.9929  #: -A[2,1] = 2 g / i0 [m/(A s^2)]
    r_over_l: float = 7.5  #: -A[1,1] = R/L [1/s]
    inv_l: float = 2.5  #: B[1] = 1/L [1/H]
    g: float = 9.81  #: gravitational acceleration [m/s^2]
    mass: float = 0.05  #: true ball mass [kg]
    model_mass: float = 0.05  #: mass at which the printed model holds [kg]
    x_min: float = 0.0  #: magnet face [m]
    x_max: float = 0.2  #: floor [m]

    @classmethod
    def from_config(cls, plant, mass_factor: float = 1.0) -> "SpechtParams":
        return cls(a_x=plant.a_x, a_i=plant.a_i, r_over_l=plant.r_over_l, inv_l=plant.inv_l, g=plant.g,
                   mass=plant.mass * mass_factor, model_mass=plant.model_mass, x_min=plant.x_min, x_max=plant.x_max)

    @property
    def L(self) -> float:
        """Coil inductance L = 1 / B[1] [H]."""
        return 1.0 / self.inv_l

    @property
    def R(self) -> float:
        """Coil resistance R = (R/L) L [ohm]."""
        return self.r_over_l / self.inv_l

    @property
    def p0(self) -> float:
        """Operating position p0 = 2 g / a_x [m] (below the magnet face)."""
        return 2.0 * self.g / self.a_x

    @property
    def i0(self) -> float:
        """Operating current i0 = 2 g / a_i [A]."""
        return 2.0 * self.g / self.a_i

    @property
    def v0(self) -> float:
        """Equilibrium voltage v0 = R i0 [V]."""
        return self.R * self.i0

    @property
    def k(self) -> float:
        """Magnet constant k = m0 g p0^2 / i0^2 [N m^2/A^2] (force -k i^2/p^2)."""
        return self.model_mass * self.g * self.p0 ** 2 / self.i0 ** 2

    def i_eq(self, p: float | None = None) -> float:
        """Current that holds the true mass at position p (default p0): i = p sqrt(m g / k) [A]."""
        p = self.p0 if p is None else p
        return p * math.sqrt(self.mass * self.g / self.k)


def linear_model(p: SpechtParams = SpechtParams()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The printed ``(A, B, C)`` in :data:`STATE_ORDER` ``[Δp, Δi, Δṗ]``; input Δu [V], output Δp [m]."""
    A = np.array([[0.0, 0.0, 1.0],
                  [0.0, -p.r_over_l, 0.0],
                  [p.a_x, -p.a_i, 0.0]])
    B = np.array([[0.0], [p.inv_l], [0.0]])
    C = np.array([[1.0, 0.0, 0.0]])
    return A, B, C


def jacobian(p: SpechtParams, x=None, v=None, eps: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobian of the nonlinear plant in :data:`STATE_ORDER` at ``x`` (default the
    equilibrium ``[p0, i_eq, 0]``, ``v = R i_eq``). Used to check the linearization."""
    if x is None:
        x = np.array([p.p0, p.i_eq(), 0.0])
    if v is None:
        v = p.R * x[1]

    def f(xx, vv):
        dx, dc, di = derivatives(xx[0], xx[2], xx[1], vv, 0.0, p.R, p.L, p.k, p.mass, p.g)
        return np.array([dx, di, dc])

    n = 3
    A = np.zeros((n, n))
    for j in range(n):
        h = eps * max(1.0, abs(x[j]))
        e = np.zeros(n)
        e[j] = h
        A[:, j] = (f(x + e, v) - f(x - e, v)) / (2 * h)
    hv = eps * max(1.0, abs(v))
    B = ((f(x, v + hv) - f(x, v - hv)) / (2 * hv)).reshape(n, 1)
    return A, B


@njit(cache=True, nogil=True, inline="always")
def derivatives(x, c, i, v, f_ext, R, L, k, m, g):
    """Right-hand side of the nonlinear plant.

    Parameters are SI: position ``x`` [m] below the magnet face, velocity ``c`` [m/s] (down),
    current ``i`` [A], coil voltage ``v`` [V], external force ``f_ext`` [N] (down).

    Returns ``(dx, dc, di)``: ``c``, ``g - (k/m)(i/x)^2 + f_ext/m`` and ``(v - R i)/L``.
    """
    r = i / x
    return c, g - (k / m) * r * r + f_ext / m, (v - R * i) / L
