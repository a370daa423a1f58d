"""Identification of the Pabst (2018) plant from runs: the static force law, R and L, ARX and a grey-box fit.

The experiments (``[excitation]`` and ``reference.kind = "staircase"`` of a configuration, see
:mod:`maglev.engine.excitation`) give the data; the functions here take arrays (SI units), so a run of the
engine, a CSV the lab exports (:func:`read_csv`) or a student's own measurements serve alike.

=====================  ============================  ===============================================
function               experiment                    what it finds
=====================  ============================  ===============================================
:func:`static_fit`     staircase of equilibria       k, delta from i0 = sqrt(m g / k) (x0 + delta)
:func:`electrical_fit` sphere held, voltage step     R, L(x_h) from L di/dt = v - R i
:func:`arx_fit`        closed loop, PRBS             A(q) y = B(q) u + e, one-step prediction
:func:`greybox_fit`    closed loop, PRBS             k, delta, L1 by simulation error (our engine)
:func:`validate`       a fresh run, another setpoint NRMSE, residual tests, the unstable pole
=====================  ============================  ===============================================

Intervals are ``(1 - alpha)`` confidence intervals from the least-squares covariance
``s^2 (J^T J)^-1`` (``s^2`` the residual variance) and Student's t with ``N - p`` degrees of freedom, carried
to derived quantities by the delta method (first-order propagation).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy import optimize, stats

from maglev.plant import PabstParams

#: the plant parameters a grey-box fit may estimate, by their configuration name (``delta`` is the data's)
GREYBOX_PARAMETERS = ("k", "L1", "R", "delta")


class SysidError(ValueError):
    """Data that cannot be fitted (too short, no excitation, a bad file): ``str(err)`` is one line."""


def _interval(value: float, se: float, dof: int, alpha: float) -> tuple[float, float]:
    tq = stats.t.ppf(1 - alpha / 2, max(dof, 1))
    return (float(value - tq * se), float(value + tq * se))


def _ls_covariance(jac: np.ndarray, resid: np.ndarray) -> tuple[np.ndarray, int]:
    """``s^2 (J^T J)^+`` and the degrees of freedom ``N - p`` of a least-squares fit."""
    n, p = jac.shape
    dof = max(n - p, 1)
    s2 = float(resid @ resid) / dof
    return s2 * np.linalg.pinv(jac.T @ jac), dof


# --------------------------------------------------------------------------------------------
# the static force law
# --------------------------------------------------------------------------------------------
@dataclass
class StaticFit:
    """Result of :func:`static_fit`: the force constant ``k`` [N m^2/A^2] and the offset ``delta`` [m]."""

    k: float
    delta: float
    slope: float  #: a = sqrt((m g - f_e) / k) [A/m]
    intercept: float  #: b = a delta [A]
    r2: float  #: coefficient of determination of the line
    k_ci: tuple[float, float]
    delta_ci: tuple[float, float]
    slope_ci: tuple[float, float]
    intercept_ci: tuple[float, float]
    n: int  #: equilibria used
    residuals: np.ndarray = field(repr=False)


def static_fit(x0: Sequence[float], i0: Sequence[float], m: float, g: float = 9.81, f_e: float = 0.0,
               alpha: float = 0.05) -> StaticFit:
    r"""The force constant and the position offset from equilibria ``(x0, i0)`` (a staircase).

    At rest the magnetic force balances weight and buoyancy (eq. 58 with ``c = 0``)::

        k (i0 / (x0 + delta))^2 = m g - f_e   =>   i0 = a x0 + b,   a = sqrt((m g - f_e) / k),   b = a delta

    so ``i0`` is linear in ``x0``: the slope and intercept of an ordinary least-squares line give

    .. math:: k = (m g - f_e) / a^2, \qquad \delta = b / a

    ``delta`` is where the data's position is measured from, relative to the force law's origin (0 in the
    engine's own records, whose ``x`` is the force law's distance; a sensor's zero elsewhere).

    Parameters
    ----------
    x0 : array_like
        Equilibrium positions [m] (at least 3, not all equal).
    i0 : array_like
        Equilibrium currents [A].
    m : float
        Sphere mass [kg] (the spec sheet's or a weighing's).
    g : float, optional
        Gravitational acceleration [m/s^2].
    f_e : float, optional
        Buoyancy force [N] (``rho g pi D^3 / 6``; 1.7e-6 N for Table 1, 1.6e-4 of the weight).
    alpha : float, optional
        The intervals are ``1 - alpha`` confidence intervals (default 95 %).

    Returns
    -------
    StaticFit
        ``k`` and ``delta`` with intervals (delta method from the line's covariance), the line and ``R^2``.
    """
    x0 = np.asarray(x0, float)
    i0 = np.asarray(i0, float)
    if x0.shape != i0.shape or x0.ndim != 1 or len(x0) < 3:
        raise SysidError(f"static fit: needs at least 3 equilibria (x0, i0) of the same length (got {len(x0)})")
    if np.ptp(x0) <= 0 or not (np.all(np.isfinite(x0)) and np.all(np.isfinite(i0))):
        raise SysidError("static fit: the equilibria must be finite and at more than one position")
    w = m * g - f_e
    A = np.column_stack([x0, np.ones_like(x0)])
    coef, *_ = np.linalg.lstsq(A, i0, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    if a <= 0:
        raise SysidError(f"static fit: the current does not grow with the gap (slope {a:.4g} A/m): not equilibria")
    resid = i0 - A @ coef
    cov, dof = _ls_covariance(A, resid)
    ss_tot = float(np.sum((i0 - i0.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else 1.0
    k = w / a ** 2
    delta = b / a
    g_k = np.array([-2 * w / a ** 3, 0.0])
    g_d = np.array([-b / a ** 2, 1 / a])
    se = np.sqrt(np.diag(cov))
    return StaticFit(k=k, delta=delta, slope=a, intercept=b, r2=r2,
                     k_ci=_interval(k, math.sqrt(g_k @ cov @ g_k), dof, alpha),
                     delta_ci=_interval(delta, math.sqrt(g_d @ cov @ g_d), dof, alpha),
                     slope_ci=_interval(a, se[0], dof, alpha), intercept_ci=_interval(b, se[1], dof, alpha),
                     n=len(x0), residuals=resid)


def staircase_equilibria(t, x, i, x_ref, settle: float = 0.5, min_samples: int = 10,
                         still: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Equilibria ``(x0, i0)`` of a staircase run: the mean of ``x`` and ``i`` over the last ``1 - settle`` of
    each stair, where the loop has settled.

    A stair is a run of samples over which the reference is still: its change from one sample to the next is
    below ``still`` times its largest change in the record (a raw staircase jumps once per stair; through the
    lab's first-order prefilter it moves for a few time constants after each jump, then is still; a CSV's
    10 significant digits stay far below the threshold).

    Parameters
    ----------
    t, x, i, x_ref : array_like
        Time [s], position [m], current [A] and the position reference [m] of the run.
    settle : float, optional
        Fraction of each stair left out at its start (the transient).
    min_samples : int, optional
        A stair with fewer samples is skipped.
    still : float, optional
        Threshold of a still reference, relative to its largest step-to-step change.
    """
    t, x, i, r = (np.asarray(a, float) for a in (t, x, i, x_ref))
    dr = np.abs(np.diff(r))
    top = float(dr.max()) if len(dr) else 0.0
    moving = dr > still * top if top > 0 else np.zeros(len(dr), bool)
    edges = np.flatnonzero(moving) + 1
    bounds = np.concatenate([[0], edges, [len(r)]])
    xs, is_ = [], []
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        a = lo + int(settle * (hi - lo))
        if hi - a >= min_samples:
            xs.append(float(np.mean(x[a:hi])))
            is_.append(float(np.mean(i[a:hi])))
    return np.array(xs), np.array(is_)


# --------------------------------------------------------------------------------------------
# R and L with the sphere held
# --------------------------------------------------------------------------------------------
@dataclass
class ElectricalFit:
    """Result of :func:`electrical_fit`: ``R`` [ohm], ``L`` = L(x_h) [H], ``tau = L / R`` [s]."""

    R: float
    L: float
    tau: float
    i0: float  #: current at the first sample [A] (estimated)
    R_ci: tuple[float, float]
    L_ci: tuple[float, float]
    L1: float | None  #: L1 = L - 2 k / x_h [H] when k and x_h are given (eq. 56), else None
    nrmse: float  #: ||i - i_hat|| / ||i - mean(i)||
    n: int
    i_hat: np.ndarray = field(repr=False)


def first_order_response(v, i0: float, R: float, L: float, T: float) -> np.ndarray:
    """``i[n]`` of ``L di/dt = v - R i`` with ``v`` held over each interval ``T`` [s] (exact discretization)::

        i[n+1] = e^{-T R / L} i[n] + (1 - e^{-T R / L}) v[n] / R
    """
    from scipy.signal import lfilter

    v = np.asarray(v, float)
    a = math.exp(-T * R / L)
    y, _ = lfilter([(1 - a) / R], [1.0, -a], v, zi=[a * i0])  # y[n] = i[n+1] = a i[n] + (1 - a) v[n] / R
    out = np.empty_like(v)
    out[0] = i0
    out[1:] = y[:-1]
    return out


def electrical_fit(t, v, i, x_held: float | None = None, k: float | None = None, alpha: float = 0.05) -> ElectricalFit:
    """R and L from a held-sphere experiment (a voltage step, or any voltage: the fit is of the response).

    With the sphere held (``c = 0``) eq. 59 is first order, ``L(x_h) di/dt = v - R i``; a step of ``V`` gives
    ``i(t) = V/R + (i0 - V/R) exp(-(t - t_s) R / L)``. The fit is output error: the exact discretization of
    :func:`first_order_response` over the recorded ``v`` (held between rows) against the recorded ``i``, by
    ``scipy.optimize.least_squares`` over ``(R, L, i0)``.

    Parameters
    ----------
    t : array_like
        Time [s], evenly spaced.
    v : array_like
        Coil voltage [V] (held between rows: the lab records it at its output rate, a multiple of f0).
    i : array_like
        Measured coil current [A].
    x_held : float, optional
        The gap the sphere is held at [m]; with ``k`` gives ``L1 = L - 2 k / x_held`` (eq. 56).
    k : float, optional
        Force constant [N m^2/A^2] (e.g. from :func:`static_fit`).
    alpha : float, optional
        The intervals are ``1 - alpha`` confidence intervals.
    """
    t, v, i = (np.asarray(a, float) for a in (t, v, i))
    if not (t.shape == v.shape == i.shape) or len(t) < 10:
        raise SysidError(f"electrical fit: needs at least 10 samples of t, v, i of one length (got {len(t)})")
    T = float(np.median(np.diff(t)))
    if not T > 0 or np.ptp(v) <= 0:
        raise SysidError("electrical fit: the voltage never changes (no step in v): nothing to fit")
    # a start from the data: R from the last tenth (near steady state), tau from the 63 % time
    tail = slice(int(0.9 * len(i)), None)
    R0 = float(np.mean(v[tail]) / np.mean(i[tail])) if abs(np.mean(i[tail])) > 0 else 1.0
    R0 = R0 if R0 > 0 and math.isfinite(R0) else 1.0
    frac = np.abs(i - i[0]) >= 0.63 * abs(i[tail].mean() - i[0])
    tau0 = float(t[np.argmax(frac)] - t[0]) if frac.any() else (t[-1] - t[0]) / 3
    tau0 = max(tau0, 3 * T)
    scale = np.array([R0, R0 * tau0, max(abs(i).max(), 1e-6)])

    def resid(z):
        R, L, c0 = z * scale
        return first_order_response(v, c0, R, L, T) - i

    sol = optimize.least_squares(resid, np.array([1.0, 1.0, i[0] / scale[2]]), bounds=([1e-6, 1e-6, -np.inf], np.inf),
                                 x_scale="jac", xtol=1e-12, ftol=1e-12)
    R, L, c0 = sol.x * scale
    J = sol.jac / scale  # d resid / d (R, L, i0)
    cov, dof = _ls_covariance(J, sol.fun)
    se = np.sqrt(np.diag(cov))
    i_hat = i + sol.fun
    L1 = L - 2 * k / x_held if (k is not None and x_held is not None) else None
    return ElectricalFit(R=float(R), L=float(L), tau=float(L / R), i0=float(c0), R_ci=_interval(R, se[0], dof, alpha),
                         L_ci=_interval(L, se[1], dof, alpha), L1=None if L1 is None else float(L1),
                         nrmse=nrmse(i, i_hat), n=len(i), i_hat=i_hat)


# --------------------------------------------------------------------------------------------
# ARX
# --------------------------------------------------------------------------------------------
@dataclass
class ARXFit:
    """Result of :func:`arx_fit`: ``A(q) = 1 + a1 q^-1 + ...``, ``B(q) = q^-nk (b1 + b2 q^-1 + ...)``."""

    a: np.ndarray
    b: np.ndarray
    nk: int
    dt: float
    cov: np.ndarray = field(repr=False)
    y_hat: np.ndarray = field(repr=False)  #: one-step predictions of y (from the first predictable sample)
    y: np.ndarray = field(repr=False)
    nrmse: float  #: one-step prediction ||y - y_hat|| / ||y - mean(y)||

    @property
    def fit_percent(self) -> float:
        """100 (1 - NRMSE), the "fit" of MATLAB's ``compare``."""
        return 100.0 * (1.0 - self.nrmse)

    def tf(self):
        """The model ``B(z) / A(z)`` as a python-control discrete transfer function of sample time ``dt``."""
        import control as ct

        na, nb = len(self.a), len(self.b)
        n = max(na, nb + self.nk - 1)
        den = np.concatenate([[1.0], self.a, np.zeros(n - na)])
        num = np.concatenate([np.zeros(self.nk), self.b, np.zeros(n - nb - self.nk + 1)])[: n + 1]
        return ct.tf(num, den, self.dt)

    def poles(self) -> np.ndarray:
        """Roots of ``A(z)``."""
        return np.roots(np.concatenate([[1.0], self.a]))


def arx_fit(y, u, na: int = 3, nb: int = 3, nk: int = 1, dt: float = 1.0) -> ARXFit:
    """An ARX model by linear least squares, ``A(q) y[n] = B(q) u[n] + e[n]``::

        y[n] = -a1 y[n-1] - ... - a_na y[n-na] + b1 u[n-nk] + ... + b_nb u[n-nk-nb+1] + e[n]

    Warnings
    --------
    On closed-loop data the input is correlated with past noise (the controller feeds the noise back), and
    least squares is consistent only if the noise is exactly the white equation error ``e`` of the model
    (Ljung, *System Identification*, 2nd ed. 1999, ch. 13; Forssell and Ljung, *Automatica* 35, 1999). A sensor noise on ``y`` is output error, not
    equation error: its filtered part enters the regressors and **biases** ``a`` and ``b`` (toward the
    inverse of the controller, where the excitation is weak against the noise). Keep an external excitation
    (PRBS, multisine) well above the noise, judge the model by simulation and validation, not by its
    one-step fit (which is good even for a biased model at a fast sampling rate), or use the grey-box fit.

    Parameters
    ----------
    y, u : array_like
        Output and input on the controller's sampling grid (e.g. x [m] and v [V]; remove the means first
        for data about an operating point).
    na, nb, nk : int, optional
        Orders of A and B and the input delay in samples (``nk >= 0``).
    dt : float, optional
        Sample time [s], kept for :meth:`ARXFit.tf`.
    """
    y = np.asarray(y, float)
    u = np.asarray(u, float)
    if y.shape != u.shape or y.ndim != 1:
        raise SysidError("ARX: y and u must be 1-D arrays of one length")
    if na < 0 or nb < 1 or nk < 0:
        raise SysidError(f"ARX: orders na >= 0, nb >= 1, nk >= 0 (got {na}, {nb}, {nk})")
    n0 = max(na, nb + nk - 1)
    N = len(y) - n0
    if N < 2 * (na + nb) + 1:
        raise SysidError(f"ARX: {len(y)} samples are too few for na = {na}, nb = {nb}")
    cols = [-y[n0 - j:n0 - j + N] for j in range(1, na + 1)] + [u[n0 - nk - j:n0 - nk - j + N] for j in range(nb)]
    Phi = np.column_stack(cols)
    target = y[n0:]
    theta, *_ = np.linalg.lstsq(Phi, target, rcond=None)
    resid = target - Phi @ theta
    cov, _ = _ls_covariance(Phi, resid)
    y_hat = Phi @ theta
    return ARXFit(a=theta[:na], b=theta[na:], nk=nk, dt=dt, cov=cov, y_hat=y_hat, y=target,
                  nrmse=nrmse(target, y_hat))


# --------------------------------------------------------------------------------------------
# measures of fit
# --------------------------------------------------------------------------------------------
def nrmse(y, y_hat) -> float:
    """Normalized root-mean-square error ``||y - y_hat|| / ||y - mean(y)||`` (0 perfect; 1 the mean's error)."""
    y, y_hat = np.asarray(y, float), np.asarray(y_hat, float)
    den = float(np.linalg.norm(y - y.mean()))
    return float(np.linalg.norm(y - y_hat) / den) if den > 0 else float("inf")


@dataclass
class Whiteness:
    """Residual tests: normalized correlations and the fraction of lags outside the ``1 - alpha`` band."""

    lags: np.ndarray
    r_ee: np.ndarray  #: autocorrelation of the residual, lags 0..M (r_ee[0] = 1)
    r_eu: np.ndarray  #: cross-correlation residual/input, lags -M..M
    band: float  #: z_(1-alpha/2) / sqrt(N)
    outside_ee: float  #: fraction of lags 1..M with |r_ee| > band
    outside_eu: float  #: fraction of lags -M..M with |r_eu| > band


def residual_tests(e, u, max_lag: int = 25, alpha: float = 0.01) -> Whiteness:
    """The classical validation of a model's residual ``e`` (residual analysis, Ljung 1999, ch. 16)::

        r_ee(tau) = sum e[n] e[n+tau] / sum e[n]^2,     r_eu(tau) = sum e[n+tau] u[n] / sqrt(sum e^2 sum u^2)

    A model that has captured the dynamics leaves ``r_ee`` inside the band ``+-z / sqrt(N)`` for ``tau != 0``
    (white residual) and ``r_eu`` inside it for every lag (nothing of the input left unexplained).
    """
    e = np.asarray(e, float) - np.mean(e)
    u = np.asarray(u, float) - np.mean(u)
    N = len(e)
    M = int(min(max_lag, N // 4))
    ee = float(e @ e)
    uu = float(u @ u)
    r_ee = np.array([float(e[:N - k] @ e[k:]) / ee if ee > 0 else 0.0 for k in range(M + 1)])
    lags = np.arange(-M, M + 1)
    norm = math.sqrt(ee * uu) if ee > 0 and uu > 0 else 1.0
    r_eu = np.array([(float(e[k:] @ u[:N - k]) if k >= 0 else float(e[:N + k] @ u[-k:])) / norm for k in lags])
    band = float(stats.norm.ppf(1 - alpha / 2) / math.sqrt(N))
    return Whiteness(lags=lags, r_ee=r_ee, r_eu=r_eu, band=band,
                     outside_ee=float(np.mean(np.abs(r_ee[1:]) > band)) if M > 0 else 0.0,
                     outside_eu=float(np.mean(np.abs(r_eu) > band)))


# --------------------------------------------------------------------------------------------
# the grey-box fit: our engine in closed loop with the known controller
# --------------------------------------------------------------------------------------------
def controller_overrides(cfg) -> dict[str, Any]:
    """The cascade's controller of ``cfg`` pinned as numbers: the inner PID's gains and ``tau_f`` and the
    compensator's ``(m, k)``, so that a plant parameter changed afterwards leaves the controller as it was
    (the design otherwise follows ``plant.k``, ``plant.R``, ``plant.L1``). The outer PID, the x filter and the
    prefilter depend on no plant parameter."""
    from maglev.engine import make_model

    model = make_model(cfg)
    g = model.inner_gains
    m, k = model.compensator
    return {"inner.kp": float(g["kp"]), "inner.ti": float(g["ti"]), "inner.td": float(g["td"]),
            "inner.tau_f": float(g["tau_f"]), "compensator.mass": float(m), "compensator.k": float(k)}


def plant_overrides(params: dict[str, float]) -> dict[str, Any]:
    """``{"k": ..., "L1": ..., "R": ...}`` as configuration overrides (``delta`` is the data's, not the plant's)."""
    return {f"plant.{name}": float(v) for name, v in params.items() if name != "delta"}


def simulate_model(cfg, params: dict[str, float], duration: float, quiet: bool = True) -> dict[str, np.ndarray]:
    """The run ``cfg`` (controller, reference, excitation as they are) with the plant parameters ``params``,
    its sensor noise off when ``quiet``; ``x`` is reported as the data would measure it, ``x - delta``."""
    from maglev.config import with_overrides
    from maglev.engine import simulate

    ov = plant_overrides(params)
    if quiet:
        ov.update({"disturbance.noise_x": 0.0, "disturbance.noise_i": 0.0})
    res = simulate(with_overrides(cfg, ov), duration=duration)
    sig = dict(res.signals)
    sig["x"] = sig["x"] - params.get("delta", 0.0)
    sig["diverged"] = np.array([bool(res.metrics["diverged"])])
    return sig


def model_outputs(cfg, params: dict[str, float], t, outputs: Sequence[str] = ("x", "i")) -> dict[str, np.ndarray]:
    """:func:`simulate_model` from t = 0 to ``t[-1]``, each output at the data's times ``t`` (linear interpolation
    between the run's rows, exact where they coincide); NaN past the end of a run that diverged.

    The experiment is reproduced from its start: the data must be a run from t = 0 (``maglev-lab simulate
    --output``), not a window cut from the middle of a live session."""
    t = np.asarray(t, float)
    full = {"k": cfg.plant.k, "L1": cfg.plant.L1, "R": cfg.plant.R, "delta": 0.0, **params}
    dt_run = 1.0 / cfg.output.sample_rate
    sim = simulate_model(cfg, full, float(t[-1]) + 2 * dt_run)
    ts = sim["t"]
    out = {}
    for y in outputs:
        if len(ts) < 2:
            out[y] = np.full(len(t), np.nan)
            continue
        v = np.interp(t, ts, sim[y])
        v[t > ts[-1] + 1e-9] = np.nan
        out[y] = v
    return out


@dataclass
class GreyBoxFit:
    """Result of :func:`greybox_fit`: the parameters, their intervals and the fit on the estimation data."""

    params: dict[str, float]
    ci: dict[str, tuple[float, float]]
    nrmse: dict[str, float]  #: per output (x, i), simulation error on the estimation data
    cost: float
    nfev: int
    message: str
    fixed: dict[str, Any]  #: the plant parameters held at their start values (not fitted)


def greybox_fit(cfg, data: dict[str, np.ndarray], start: dict[str, float] | None = None,
                names: Sequence[str] = ("k", "L1", "delta"), outputs: Sequence[str] = ("x", "i"),
                t_from: float = 0.0, alpha: float = 0.05, max_nfev: int = 60) -> GreyBoxFit:
    """A closed-loop, simulation-error grey-box fit of the nonlinear plant (eqs. 57-59) with our engine.

    The run ``cfg`` is the experiment as it was made: its digital controller (f0, ZOH, +-v_max, the gains it
    had: pin them with :func:`controller_overrides` first), its reference and its excitation. For parameters
    ``theta`` the engine simulates that closed loop, noise-free, and ``scipy.optimize.least_squares`` minimizes

    .. math:: V(\\theta) = \\sum_{y \\in outputs} \\sum_n \\left(\\frac{y[n] - \\hat y[n; \\theta]}{\\sigma_y}\\right)^2

    with ``sigma_y`` the spread of each measured output. The model is driven only by the known reference and
    excitation, never by the measured (noisy, fed-back) signals: the measured output is the noise-free closed
    loop's response plus the loop's response to the noise, uncorrelated with what drives the model, so the
    estimate is consistent when the model contains the plant (to first order in the noise for this nonlinear
    plant), where a one-step predictor of closed-loop data is biased (:func:`arx_fit`). Simulating the whole
    closed loop, the known controller included, keeps the unstable plant's simulation bounded for every trial
    ``theta``: AutomationShield's nonlinear grey-box fit of pre-stabilized data failed there (their issue #90).

    The intervals come from the Jacobian at the optimum as if the residuals were white; in closed loop they
    are not (:func:`validate`'s residual tests show it), so they are narrower than the true uncertainty.

    Parameters
    ----------
    cfg : Config
        The experiment (a cascade configuration).
    data : dict
        Measured ``t`` [s] and the ``outputs`` (``x`` [m], ``i`` [A]) at the run's output rate.
    start : dict, optional
        Initial guesses by name (default: ``cfg``'s plant, ``delta = 0``).
    names : sequence of str, optional
        Parameters to fit, among :data:`GREYBOX_PARAMETERS` (``delta``: the offset of the data's position from
        the force law's origin, ``x_data = x - delta``).
    outputs : sequence of str, optional
        Signals compared.
    t_from : float, optional
        Samples before this time are left out (a start-up transient).
    alpha : float, optional
        The intervals are ``1 - alpha`` confidence intervals (from the Jacobian at the optimum; optimistic).
    max_nfev : int, optional
        Budget of simulations.
    """
    bad = [n for n in names if n not in GREYBOX_PARAMETERS]
    if bad:
        raise SysidError(f"grey-box: unknown parameter {bad[0]!r}; allowed: {', '.join(GREYBOX_PARAMETERS)}")
    if cfg.architecture != "cascade":
        raise SysidError(f"grey-box: the fit simulates the Pabst cascade (got architecture '{cfg.architecture}')")
    t = np.asarray(data["t"], float)
    n = len(t)
    if n < 20:
        raise SysidError(f"grey-box: {n} samples are too few")
    mask = t >= t_from
    meas = {y: np.asarray(data[y], float) for y in outputs}
    sigma = {y: max(float(np.std(meas[y][mask])), 1e-12) for y in outputs}
    nominal = {"k": cfg.plant.k, "L1": cfg.plant.L1, "R": cfg.plant.R, "delta": 0.0}
    start = {**nominal, **(start or {})}
    # scaled parameters: k, L1, R as factors of their start, delta in mm
    unit = {name: (start[name] if name != "delta" else 1e-3) for name in names}
    z0 = np.array([1.0 if name != "delta" else start[name] / 1e-3 for name in names])

    def theta(z):
        return {name: float(zj * unit[name]) for name, zj in zip(names, z)}

    big = 10.0

    def resid(z):
        p = {**start, **theta(z)}
        sim = model_outputs(cfg, {k: p[k] for k in ("k", "L1", "R", "delta")}, t, outputs)
        out = []
        for y in outputs:
            r = (sim[y] - meas[y]) / sigma[y]
            r[~np.isfinite(r)] = big  # the run diverged before the data's end: a large, finite misfit
            out.append(np.clip(r[mask], -1e3, 1e3))
        return np.concatenate(out)

    lo = np.array([0.2 if name != "delta" else -20.0 for name in names])
    hi = np.array([5.0 if name != "delta" else 20.0 for name in names])
    sol = optimize.least_squares(resid, z0, bounds=(lo, hi), diff_step=1e-4, x_scale=1.0, max_nfev=max_nfev,
                                 xtol=1e-8, ftol=1e-10)
    cov, dof = _ls_covariance(sol.jac, sol.fun)
    se = np.sqrt(np.diag(cov))
    est = theta(sol.x)
    ci = {name: _interval(est[name], se[j] * unit[name], dof, alpha) for j, name in enumerate(names)}
    parts = np.split(sol.fun, len(outputs))
    fit_nrmse = {}
    for y, r in zip(outputs, parts):
        ym = meas[y][mask]
        fit_nrmse[y] = float(np.linalg.norm(r * sigma[y]) / max(np.linalg.norm(ym - ym.mean()), 1e-300))
    return GreyBoxFit(params=est, ci=ci, nrmse=fit_nrmse, cost=float(sol.cost), nfev=int(sol.nfev),
                      message=str(sol.message), fixed={k: start[k] for k in GREYBOX_PARAMETERS if k not in names})


# --------------------------------------------------------------------------------------------
# validation and the unstable pole
# --------------------------------------------------------------------------------------------
def linearized_poles(p: PabstParams, x_e: float) -> np.ndarray:
    """Poles [1/s] of eqs. 57-59 linearized at the equilibrium ``x_e`` (state ``x, c, i``, input ``v``)::

        A = [[0, 1, 0],
             [2 w / (m x_e), -b_s / m, -2 sqrt(w k) / (m x_e)],
             [0, 2 sqrt(w k) / (x_e L(x_e)), -R / L(x_e)]],     w = m g - f_e, b_s = 3 pi eta D

    (Stokes drag at rest). One pole is real and positive, near ``sqrt(2 (g - f_e/m) / x_e)`` (the mechanics
    with the current held, :meth:`~maglev.plant.PabstParams.open_loop_pole`); the back-EMF moves it a little.
    """
    w = p.m * p.g - p.f_e
    gi = 2 * math.sqrt(w * p.k) / x_e
    A = np.array([[0.0, 1.0, 0.0],
                  [2 * w / (p.m * x_e), -p.stokes_pole, -gi / p.m],
                  [0.0, gi / p.L(x_e), -p.R / p.L(x_e)]])
    return np.linalg.eigvals(A)


@dataclass
class Validation:
    """Result of :func:`validate`: the fitted model against a fresh run."""

    nrmse: dict[str, float]  #: per output, simulation error
    fit_percent: dict[str, float]  #: 100 (1 - NRMSE)
    whiteness: dict[str, Whiteness]
    x_e: float  #: the operating point (mean measured position, the force law's coordinate) [m]
    pole_identified: float  #: unstable pole of the fitted plant linearized at x_e [1/s]
    pole_theory: float  #: sqrt(2 (g - f_e/m) / x_e) [1/s]
    pole_true: float | None = None  #: of the true plant, when it is known (a simulated experiment)


def validate(cfg, data: dict[str, np.ndarray], params: dict[str, float], outputs: Sequence[str] = ("x", "i"),
             input_name: str = "v", t_from: float = 0.0, f0_grid: bool = True, true_plant: PabstParams | None = None,
             max_lag: int = 25) -> Validation:
    """Validate fitted plant parameters on a fresh run ``cfg``/``data`` (another setpoint, another seed).

    Simulates the run with ``params`` (:func:`simulate_model`), then per output: NRMSE % and the residual tests
    (:func:`residual_tests`; on the controller's sampling grid when ``f0_grid``) against ``data[input_name]``;
    and the unstable pole of the fitted plant at the run's mean position beside the theory's
    ``sqrt(2 (g - f_e/m) / x_e)``.
    """
    t = np.asarray(data["t"], float)
    dt_out = float(np.median(np.diff(t)))
    sim = model_outputs(cfg, params, t, outputs)
    mask = t >= t_from
    step = max(1, int(round(1.0 / (cfg.sampling.f0 * dt_out)))) if f0_grid else 1
    out_nrmse, fitp, white = {}, {}, {}
    for y in outputs:
        m_ = np.asarray(data[y], float)
        sel = mask & np.isfinite(sim[y])
        out_nrmse[y] = nrmse(m_[sel], sim[y][sel])
        fitp[y] = 100 * (1 - out_nrmse[y])
        e = (m_ - sim[y])[sel][::step]
        u = np.asarray(data[input_name], float)[sel][::step]
        white[y] = residual_tests(e, u, max_lag=max_lag)
    full = {**{"k": cfg.plant.k, "L1": cfg.plant.L1, "R": cfg.plant.R, "delta": 0.0}, **params}
    x_e = float(np.mean(np.asarray(data["x"], float)[mask])) + full["delta"]
    base = PabstParams.from_config(cfg.plant)
    fitted = PabstParams(**{**base.__dict__, "k": full["k"], "L1": full["L1"], "R": full["R"]})
    pole = float(np.max(linearized_poles(fitted, x_e).real))
    return Validation(nrmse=out_nrmse, fit_percent=fitp, whiteness=white, x_e=x_e, pole_identified=pole,
                      pole_theory=fitted.open_loop_pole(x_e),
                      pole_true=None if true_plant is None else float(np.max(linearized_poles(true_plant, x_e).real)))


# --------------------------------------------------------------------------------------------
# data: the lab's CSV export, the controller's grid
# --------------------------------------------------------------------------------------------
def read_csv(path_or_text: str | Path) -> dict[str, np.ndarray]:
    """Signals of a CSV the lab writes (``maglev-lab simulate --output run.csv`` or the live lab's export):
    optional byte-order mark and ``# `` comment lines, a header of ``name [unit]``, then one row per sample;
    ``,`` with a decimal point (English) or ``;`` with a decimal comma (pt-BR). Returns ``{name: array}``."""
    if isinstance(path_or_text, Path) or (isinstance(path_or_text, str) and "\n" not in path_or_text):
        try:
            text = Path(path_or_text).read_text(encoding="utf-8-sig")
        except OSError as exc:
            raise SysidError(f"{path_or_text}: cannot be read ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise SysidError(f"{path_or_text}: not UTF-8 text (byte {exc.start})") from None
    else:
        text = str(path_or_text).lstrip("\ufeff")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise SysidError("CSV: no header and data rows (expected 'name [unit]' columns, then numbers)")
    sep = ";" if lines[0].count(";") > lines[0].count(",") else ","
    header = [h.strip().split(" [")[0] for h in next(csv.reader([lines[0]], delimiter=sep))]
    rows = []
    for j, ln in enumerate(lines[1:], start=2):
        cells = next(csv.reader([ln], delimiter=sep))
        if len(cells) != len(header):
            raise SysidError(f"CSV: data row {j} has {len(cells)} fields, the header {len(header)}")
        try:
            rows.append([float(c.replace(",", ".")) if sep == ";" else float(c) for c in cells])
        except ValueError:
            raise SysidError(f"CSV: data row {j} holds a field that is not a number") from None
    arr = np.array(rows, float)
    return {name: arr[:, j] for j, name in enumerate(header)}


def on_controller_grid(signals: dict[str, np.ndarray], f0: float) -> dict[str, np.ndarray]:
    """The rows of a record at the controller's sampling instants ``n / f0`` (the record's rate a multiple)."""
    t = np.asarray(signals["t"], float)
    dt = float(np.median(np.diff(t)))
    step = max(1, int(round(1.0 / (f0 * dt))))
    return {k: np.asarray(v)[::step] for k, v in signals.items() if np.ndim(v) == 1 and len(v) == len(t)}


__all__ = ["ARXFit", "ElectricalFit", "GREYBOX_PARAMETERS", "GreyBoxFit", "StaticFit", "SysidError", "Validation",
           "Whiteness", "arx_fit", "controller_overrides", "electrical_fit", "first_order_response", "greybox_fit",
           "linearized_poles", "nrmse", "on_controller_grid", "plant_overrides", "read_csv", "residual_tests",
           "model_outputs", "simulate_model", "staircase_equilibria", "static_fit", "validate"]
