"""LQR designs (python-control ``lqr``) a student can compare with each source's own design.

``u = -K x`` minimizing ``J = ∫ (x' Q x + u' R u) dt``; ``K = R^-1 B' S`` with ``S`` the solution of
the algebraic Riccati equation ``A'S + SA - S B R^-1 B' S + Q = 0``. Three models:

* :func:`specht_model` - the printed Specht (2025) model, state ``[Δp, Δi, Δṗ]``, input Δu [V];
* :func:`elias_model` - eq. 11 of Elias et al. (2016) linearized at ``x1 = 0`` for one mass,
  state ``[y - y0, ẏ]``, input ``u = i^2 - i0^2`` [A^2];
* :func:`double_integrator` - the outer loop of the Pabst (2018) cascade: after the feedback
  linearization (eq. 36) the position obeys ``ẍ = u``, ``G(s) = 1/s^2``, state ``[x, ẋ]``, input
  the commanded acceleration [m/s^2].
"""

from __future__ import annotations

import control as ct
import numpy as np

from maglev.design import loop
from maglev.elias import EliasParams, eq11
from maglev.specht import SpechtParams, linear_model


def lqr_design(A, B, Q, R) -> dict:
    """LQR gain and loop figures.

    Parameters
    ----------
    A, B : array_like
        Model (n x n, n x 1).
    Q : array_like
        State weight (n x n, positive semidefinite) or its diagonal.
    R : float or array_like
        Input weight (> 0).

    Returns
    -------
    dict
        ``K`` (1 x n), ``S`` (Riccati solution), ``poles`` (eigenvalues of ``A - BK``, slowest first),
        ``margins`` at the plant input (gain margin, phase margin [deg]): LQR guarantees a phase
        margin of at least 60 deg and an infinite upward gain margin.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 1:
        Q = np.diag(Q)
    R = np.atleast_2d(np.asarray(R, dtype=float))
    K, S, _E = ct.lqr(A, B, Q, R)
    K = np.atleast_2d(np.asarray(K, dtype=float))
    poles = loop.closed_loop_poles(ct.ss(A - B @ K, B, np.eye(A.shape[0]), 0))
    bd = loop.bode_data(loop.input_loop(A, B, K))
    return {"K": K, "S": np.asarray(S), "poles": poles,
            "margins": {"gain_margin": bd["gain_margin"], "phase_margin_deg": bd["phase_margin_deg"]}}


def specht_model(plant_cfg=None):
    """``(A, B, C)`` of Specht (2025) from a :class:`~maglev.config.SpechtPlantConfig` (default: printed)."""
    p = SpechtParams() if plant_cfg is None else SpechtParams.from_config(plant_cfg)
    return linear_model(p)


def elias_model(plant_cfg=None, mass: float | None = None):
    """``(A, B, C)`` of eq. 11 at ``x1 = 0`` (``C = [1 0]``) for ``mass`` [kg] (default: the plant's)."""
    p = EliasParams() if plant_cfg is None else EliasParams.from_config(plant_cfg)
    A, B, _E = eq11(0.0, p.m if mass is None else mass, p)
    return A, B, np.array([[1.0, 0.0]])


def double_integrator():
    """``(A, B, C)`` of ``1/s^2``: the feedback-linearized Pabst plant seen by the outer loop."""
    return np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])


def reference_gain(A, B, C, K) -> float:
    """``N = [C (BK - A)^-1 B]^-1``: the gain on ``r`` in ``u = -Kx + N r`` for zero step error."""
    return float(1.0 / (C @ np.linalg.solve(B @ K - A, B))[0, 0])
