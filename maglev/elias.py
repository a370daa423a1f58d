"""The Elias et al. (2016) levitator: plant of eq. 7, TS fuzzy model of eq. 11, PDC law.

Spec sheet
----------
State ``(y, ẏ)``: ``y`` [m] distance of the ball below the magnet (positive downwards, gravity
increases ``y``), ``ẏ`` [m/s]. Plant (eq. 7)::

    m ÿ = -k ẏ + m g - λ μ i^2 / (2 (1 + μ y)^2) + w(t)

with viscous friction ``k`` [N s/m], ``λ`` [H], ``μ`` [1/m], and the base force ``w(t)`` [N]. The
control variable is ``u = i^2 - i0^2`` [A^2] (eq. 10) with

    i0^2 = 2 (m g + w(t)) (1 + μ y0)^2 / (λ μ)                       (9)

so the coil receives ``i^2 = u + i0^2``; ``i^2 >= 0`` is a physical constraint (a coil cannot make a
negative square), and the current is limited to ``i_max``: the engine clamps ``i^2`` to
``[0, i_max^2]`` and counts the clamped samples.

In the shifted state ``x = (y - y0, ẏ)`` eq. 7 becomes eq. 11, exactly::

    ẋ1 = x2
    ẋ2 = z1(x1) x1 - (k/m) x2 - (λ μ / (2 m)) z2(x1) u + (1/m) z3(x1) w

    z1 = μ g (μ x1 + 2 μ y0 + 2) / D^2,   z2 = 1 / D^2,   z3 = μ x1 (μ x1 + 2 μ y0 + 2) / D^2,
    D  = 1 + μ (x1 + y0)

(``z1 x1`` and ``z3 w`` are the gravity and base-force terms left over after the offset ``i0^2``;
``z3 w`` vanishes at ``x1 = 0`` because eq. 9 puts ``w`` into ``i0^2``: the paper's controller knows
``w``. With ``offset_w = False`` the controller does not, and ``w/m`` acts in full.)

TS model by sector nonlinearity (Tanaka & Wang 2001, ch. 2): over the position range
``y in [y_lo, y_hi]`` each premise ``z_q`` lies between its extremes, ``z_q = F_q z_q_max + (1 - F_q) z_q_min``
with ``F_q = (z_q - z_q_min)/(z_q_max - z_q_min)``. The 2^3 = 8 rules combine the extremes; rule
``r = 4 a + 2 b + e`` (0-based) takes ``z1`` at its max if ``a = 0``, ``z2`` at its min if ``b = 0``
and ``z3`` at its max if ``e = 0`` (the paper's numbering of section 4), with membership
``h_r = F1^(1-a) (1-F1)^a  F2^b (1-F2)^(1-b)  F3^(1-e) (1-F3)^e``. The mass enters every local model
through ``1/m``; the robust design uses the two vertices ``m_1 = mass_min``, ``m_2 = mass_max``
(``A_{r k}``, ``B_{r k}``, ``E_{r k}``). The paper does not state the position range; ``y in
[0, 0.15] m`` (from the magnet face to 15 cm) is the range whose extremes are the printed numbers
40.7680, 27.6024, 0.2722 (x 1/m), 0.46, 0.3098 and -0.1664 (checked in the paper check).

PDC law: ``u = -sum_r h_r(x1) K_r x``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

N_RULES = 8

#: Table 1 of the paper, [K_r] for Theorems 2.1 and 2.2 (used only when fuzzy.gains = "printed")
PRINTED_GAINS = {
    "2.1": np.array([[-229.8339, -78.1616], [-84.1839, -27.9563], [-140.9902, -47.9387], [-52.1303, -17.2785],
                     [-228.7529, -78.1142], [-83.5757, -28.0350], [-139.8030, -47.7659], [-51.3940, -17.2697]]),
    "2.2": np.array([[-22.7757, -8.6922], [-19.9426, -7.5255], [-14.9038, -5.7257], [-19.9702, -7.9485],
                     [-21.1117, -8.3610], [-8.6128, -2.8843], [-15.0021, -6.0991], [-15.6053, -6.3940]]),
}


@dataclass(frozen=True)
class EliasParams:
    """Eq. 7 parameters (section 4), SI units."""

    m: float = 0.035  #: true ball mass [kg]
    g: float = 9.8  #: [m/s^2]
    friction: float = 0.001  #: viscous friction k [N s/m]
    lam: float = 0.46  #: λ [H]
    mu: float = 2.0  #: μ [1/m]
    y0: float = 0.04  #: operating point [m]
    y_min: float = 0.0  #: magnet face (contact) [m]
    y_max: float = 0.2  #: floor [m]

    @classmethod
    def from_config(cls, plant, mass_factor: float = 1.0) -> "EliasParams":
        return cls(m=plant.mass * mass_factor, g=plant.g, friction=plant.friction, lam=plant.lam, mu=plant.mu,
                   y0=plant.y0, y_min=plant.y_min, y_max=plant.y_max)

    def i0_sq(self, m: float | None = None, w: float = 0.0) -> float:
        """``i0^2 = 2 (m g + w) (1 + μ y0)^2 / (λ μ)`` [A^2] (eq. 9)."""
        m = self.m if m is None else m
        return 2.0 * (m * self.g + w) * (1.0 + self.mu * self.y0) ** 2 / (self.lam * self.mu)


def premises(x1, p: EliasParams):
    """Premise variables ``(z1, z2, z3)`` of eq. 11 at ``x1 = y - y0`` [m] (units 1/s^2, 1, 1)."""
    D = 1.0 + p.mu * (x1 + p.y0)
    s = p.mu * x1 + 2.0 * p.mu * p.y0 + 2.0
    return p.mu * p.g * s / D ** 2, 1.0 / D ** 2, p.mu * x1 * s / D ** 2


def eq11(x1, m, p: EliasParams):
    """Matrices of eq. 11 at ``x1`` for mass ``m``: ``A(x1)``, ``B(x1)``, ``E(x1)`` (2x2, 2x1, 2x1)."""
    z1, z2, z3 = premises(x1, p)
    A = np.array([[0.0, 1.0], [z1, -p.friction / m]])
    B = np.array([[0.0], [-p.lam * p.mu / (2.0 * m) * z2]])
    E = np.array([[0.0], [z3 / m]])
    return A, B, E


@dataclass
class TSModel:
    """The TS model of eq. 11: bounds of the premises and the local models at the mass vertices."""

    params: EliasParams
    masses: tuple[float, ...]  #: mass vertices m_k [kg]
    x1_lo: float  #: sector range of x1 [m]
    x1_hi: float
    zmin: np.ndarray  #: (3,) minima of z1, z2, z3
    zmax: np.ndarray  #: (3,) maxima
    A: np.ndarray  #: (n_vertices, 8, 2, 2)
    B: np.ndarray  #: (n_vertices, 8, 2, 1)
    E: np.ndarray  #: (n_vertices, 8, 2, 1)

    def rule_premises(self, r: int) -> tuple[float, float, float]:
        """Premise values (z1, z2, z3) of rule ``r`` (0-based)."""
        a, b, e = (r >> 2) & 1, (r >> 1) & 1, r & 1
        return (self.zmin[0] if a else self.zmax[0], self.zmax[1] if b else self.zmin[1],
                self.zmin[2] if e else self.zmax[2])

    def memberships(self, x1: float) -> np.ndarray:
        """``h_r(x1)``, r = 0..7 (sum 1, each >= 0; x1 outside the range is clipped to it)."""
        h = np.empty(N_RULES)
        memberships_into(x1, self.params.mu, self.params.y0, self.params.g, self.zmin, self.zmax, h)
        return h

    def local(self, r: int, m: float):
        """Local model ``(A_r, B_r, E_r)`` of rule ``r`` at any mass ``m`` [kg]."""
        p = self.params
        z1, z2, z3 = self.rule_premises(r)
        return (np.array([[0.0, 1.0], [z1, -p.friction / m]]), np.array([[0.0], [-p.lam * p.mu / (2 * m) * z2]]),
                np.array([[0.0], [z3 / m]]))


def ts_model(p: EliasParams, masses=(0.0226, 0.05), y_lo: float = 0.0, y_hi: float = 0.15, n_grid: int = 2001) -> TSModel:
    """Sector-nonlinearity TS model of eq. 11 over ``y in [y_lo, y_hi]`` [m] at the mass vertices ``masses``.

    The extremes of each premise are taken over a dense grid of the range (plus its ends), so the
    construction does not rely on the monotonicity of ``z1``, ``z2``, ``z3``.
    """
    if not y_hi > y_lo:
        raise ValueError(f"sector range: need y_hi > y_lo (got [{y_lo}, {y_hi}])")
    x1 = np.linspace(y_lo - p.y0, y_hi - p.y0, n_grid)
    z = np.array(premises(x1, p))
    zmin, zmax = z.min(axis=1), z.max(axis=1)
    model = TSModel(params=p, masses=tuple(masses), x1_lo=x1[0], x1_hi=x1[-1], zmin=zmin, zmax=zmax,
                    A=np.zeros((len(masses), N_RULES, 2, 2)), B=np.zeros((len(masses), N_RULES, 2, 1)),
                    E=np.zeros((len(masses), N_RULES, 2, 1)))
    for k, m in enumerate(masses):
        for r in range(N_RULES):
            model.A[k, r], model.B[k, r], model.E[k, r] = model.local(r, m)
    return model


# ------------------------------------------------------------------------------------------
# Compiled pieces used by the engine kernel
# ------------------------------------------------------------------------------------------
@njit(cache=True, nogil=True, inline="always")
def derivatives(y, c, i_sq, w, m, g, friction, lam, mu):
    """Right-hand side of eq. 8: ``(ẏ, ÿ)`` for the coil's ``i^2`` [A^2] and base force ``w`` [N]."""
    D = 1.0 + mu * y
    return c, g - (friction / m) * c - lam * mu * i_sq / (2.0 * m * D * D) + w / m


@njit(cache=True, nogil=True)
def memberships_into(x1, mu, y0, g, zmin, zmax, h):
    """Write the eight memberships ``h_r(x1)`` into ``h`` (see the module docstring)."""
    D = 1.0 + mu * (x1 + y0)
    s = mu * x1 + 2.0 * mu * y0 + 2.0
    z1 = mu * g * s / (D * D)
    z2 = 1.0 / (D * D)
    z3 = mu * x1 * s / (D * D)
    F1 = _frac(z1, zmin[0], zmax[0])
    F2 = _frac(z2, zmin[1], zmax[1])
    F3 = _frac(z3, zmin[2], zmax[2])
    for r in range(8):
        a = (r >> 2) & 1
        b = (r >> 1) & 1
        e = r & 1
        ha = 1.0 - F1 if a else F1
        hb = F2 if b else 1.0 - F2
        he = 1.0 - F3 if e else F3
        h[r] = ha * hb * he


@njit(cache=True, nogil=True, inline="always")
def _frac(z, lo, hi):
    if hi <= lo:
        return 1.0
    f = (z - lo) / (hi - lo)
    return 0.0 if f < 0.0 else (1.0 if f > 1.0 else f)


@njit(cache=True, nogil=True)
def pdc(x1, x2, K, mu, y0, g, zmin, zmax, h):
    """PDC law ``u = -sum_r h_r(x1) K_r x`` [A^2]; ``K`` is (8, 2), ``h`` a work vector of 8."""
    memberships_into(x1, mu, y0, g, zmin, zmax, h)
    u = 0.0
    for r in range(8):
        u -= h[r] * (K[r, 0] * x1 + K[r, 1] * x2)
    return u
