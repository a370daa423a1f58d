"""Test signals for identification experiments (``[excitation]`` of a configuration), compiled for the cascade.

The signal ``d[n]`` is computed at each controller sample ``n`` (from the first sample at or after ``start``;
0 before) and held until the next one, as a digital output would be:

- ``prbs``: ``d[n] = +-a`` from the last bit of an ``n_r``-bit Fibonacci shift register with the taps of a
  maximum-length sequence (period ``2^n_r - 1`` bits; Xilinx XAPP052's table), shifted every
  ``prbs_bit_samples`` samples, so a bit lasts ``N_b T_0`` s and the spectrum is flat to ~``0.44 f_0 / N_b``;
- ``multisine``: ``d = (a / N) sum_k sin(2 pi f_k tau + phi_k)``, ``N`` frequencies log-spaced in
  ``[f_min, f_max]``, Schroeder phases ``phi_k = -pi k (k - 1) / N``; ``|d| <= a`` always;
- ``chirp``: ``d = a sin(2 pi (f_min tau' + (f_max - f_min) tau'^2 / (2 T_s)))``, ``tau' = tau mod T_s``
  (a linear sweep of ``T_s = sweep_time`` s, repeated);
- ``step``: ``d = a``.

with ``tau = (n - n_s) T_0`` the nominal time since the first active sample ``n_s = ceil(start f_0)`` (so a
run's signal is a function of the sample count alone, whatever its jitter or its chunks). The parameters are a block of :data:`BLOCK` numbers of ``P`` at a kernel's
offset ``b`` (:func:`pack`); the register, the sample count and the held value are three slots of ``S``.
With ``kind = off`` the block is zeros and the kernel never calls :func:`next_value`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_CODES = {"off": 0, "prbs": 1, "multisine": 2, "chirp": 3, "step": 4}
TARGET_CODES = {"v": 0, "i_ref": 1, "reference": 2}
MAX_SINES = 32
(E_KIND, E_TARGET, E_AMP, E_START, E_BITS, E_TAPS, E_MASK, E_FMIN, E_FMAX, E_SWEEP, E_NSINES, E_HELD, E_HELD_X,
 E_T0, E_SINES) = range(15)
#: [kind, target, a, n_s, N_b, taps, mask, f_min, f_max, T_s, N, held, x_h, T_0, (w_k, phi_k) * 32]
BLOCK = E_SINES + 2 * MAX_SINES

#: taps (1-based bit positions) of a maximum-length sequence for each register length (XAPP052)
PRBS_TAPS = {2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5),
             10: (10, 7), 11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1), 14: (14, 5, 3, 1), 15: (15, 14),
             16: (16, 15, 13, 4), 17: (17, 14), 18: (18, 11), 19: (19, 6, 2, 1), 20: (20, 17)}


def taps_mask(order: int) -> int:
    """The register bits XORed into the new bit: bit ``p - 1`` set for each tap ``p`` of :data:`PRBS_TAPS`."""
    return sum(1 << (p - 1) for p in PRBS_TAPS[order])


def initial_register(seed: int, order: int) -> int:
    """The register's initial state for a seed: never 0 (the all-zero state is a fixed point)."""
    return int(seed) % ((1 << order) - 1) + 1


@njit(cache=True, nogil=True, inline="always")
def prbs_shift(reg, taps, mask):
    """One shift of the Fibonacci register: the parity of ``reg & taps`` enters at bit 0."""
    v = reg & taps
    bit = 0
    while v:
        bit ^= v & 1
        v >>= 1
    return ((reg << 1) | bit) & mask


@njit(cache=True, nogil=True)
def next_value(P, b, S, i_reg, i_n, j):
    """The excitation at the controller's sample number ``j`` (0 at t = 0); advances the register ``S[i_reg]``
    and the count of active samples ``S[i_n]``."""
    if j < P[b + E_START]:
        return 0.0
    kind = int(P[b + E_KIND])
    a = P[b + E_AMP]
    n = S[i_n]
    S[i_n] = n + 1.0
    if kind == 1:
        if n % P[b + E_BITS] == 0.0:
            S[i_reg] = float(prbs_shift(int(S[i_reg]), int(P[b + E_TAPS]), int(P[b + E_MASK])))
        return a if (int(S[i_reg]) & 1) == 1 else -a
    tau = n * P[b + E_T0]
    if kind == 2:
        nk = int(P[b + E_NSINES])
        d = 0.0
        for k in range(nk):
            d += math.sin(P[b + E_SINES + 2 * k] * tau + P[b + E_SINES + 2 * k + 1])
        return a * d / nk
    if kind == 3:
        ts = P[b + E_SWEEP]
        tp = tau - ts * math.floor(tau / ts)
        f0, f1 = P[b + E_FMIN], P[b + E_FMAX]
        return a * math.sin(2.0 * math.pi * (f0 * tp + 0.5 * (f1 - f0) * tp * tp / ts))
    if kind == 4:
        return a
    return 0.0


def multisine_frequencies(ex) -> np.ndarray:
    """The multisine's frequencies [Hz]: ``n_sines`` log-spaced in ``[f_min, f_max]`` (f_min alone when 1)."""
    if ex.n_sines == 1:
        return np.array([ex.f_min])
    return np.geomspace(ex.f_min, ex.f_max, ex.n_sines)


def start_sample(start: float, f0: float) -> float:
    """``n_s = ceil(start f0)``: the first sample at or after ``start`` [s] (to 1e-9 of a sample)."""
    return float(math.ceil(start * f0 - 1e-9))


def pack(P, b: int, ex, f0: float) -> None:
    """Write the block of an :class:`~maglev.config.ExcitationConfig` at ``P[b:b + BLOCK]`` (zeros when off);
    ``f0`` is the controller's sampling frequency [Hz]."""
    P[b:b + BLOCK] = 0.0
    if ex.is_off():
        return
    P[b + E_KIND], P[b + E_TARGET] = KIND_CODES[ex.kind], TARGET_CODES[ex.target]
    P[b + E_AMP], P[b + E_START], P[b + E_BITS] = ex.amplitude, start_sample(ex.start, f0), ex.prbs_bit_samples
    P[b + E_T0] = 1.0 / f0
    P[b + E_TAPS], P[b + E_MASK] = taps_mask(ex.prbs_order), (1 << ex.prbs_order) - 1
    P[b + E_FMIN], P[b + E_FMAX], P[b + E_SWEEP] = ex.f_min, ex.f_max, ex.sweep_time
    P[b + E_HELD], P[b + E_HELD_X] = (1.0 if ex.held else 0.0), ex.held_x
    if ex.kind == "multisine":
        f = multisine_frequencies(ex)
        P[b + E_NSINES] = len(f)
        k = np.arange(1, len(f) + 1)
        P[b + E_SINES:b + E_SINES + 2 * len(f):2] = 2 * np.pi * f
        P[b + E_SINES + 1:b + E_SINES + 2 * len(f):2] = -np.pi * k * (k - 1) / len(f)


def saturation_share(cfg) -> float | None:
    """The excitation's amplitude as a fraction of what saturates [1]: of ``limits.v_max`` on v (and with the
    sphere held), of the saturation current ``v_max / R`` on i_ref; None on the reference (a position) or off.
    A study of active magnetic bearings found ~0.10-0.12 of the saturation current a good balance of
    coherence and signal-to-noise ratio (issue 31)."""
    ex = cfg.excitation
    if ex.kind == "off":
        return None
    if ex.target == "v":
        return abs(ex.amplitude) / cfg.limits.v_max
    if ex.target == "i_ref":
        return abs(ex.amplitude) / (cfg.limits.v_max / cfg.plant.R)
    return None


def signal(cfg, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """``(t_n, d[n])``: the excitation of ``cfg`` at the sample instants ``n / f0`` in ``[0, duration)``, the
    kernel's own function (:func:`next_value`), so equal to a run's, bit for bit (without jitter, whose
    instants move but whose samples are the same)."""
    ex = cfg.excitation
    P = np.zeros(BLOCK)
    pack(P, 0, ex, cfg.sampling.f0)
    t = np.arange(int(math.floor(duration * cfg.sampling.f0 + 1e-9))) / cfg.sampling.f0
    d = np.zeros_like(t)
    if ex.kind == "off":
        return t, d
    S = np.array([float(initial_register(ex.seed, ex.prbs_order)), 0.0])
    for j in range(len(t)):
        d[j] = next_value(P, 0, S, 0, 1, float(j))
    return t, d
