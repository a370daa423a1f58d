"""Compiled pieces every kernel shares: the reference profiles, the external forces, events, the
limits of travel and the divergence stop.

Forces live in a block of six parameters at a kernel's own offset ``base`` of ``P``:
``[vibration amplitude, vibration angular frequency, vibration start, pulse force, pulse start,
pulse end]`` (see :func:`pack_forces`).
"""

from __future__ import annotations

import math

from numba import njit

from maglev.engine import layout as L

REF_CODES = {"constant": 0, "step": 1, "square": 2, "triangle": 3, "sine": 4, "staircase": 5}
REF_STAIRCASE = 5  #: the cascade evaluates it with :func:`staircase` (its stair count is a parameter of its own)
FORCE_BLOCK = 6
REF_RESYNC = 64  #: steps between exact evaluations of the rotated reference sine (a power of two)


@njit(cache=True, nogil=True, inline="always")
def reference(t, kind, mean, amp, freq, t_step):
    """Reference profile r(t): constant, step (``mean`` to ``mean + amp`` at ``t_step``), square,
    triangle or sine of frequency ``freq`` about ``mean``."""
    if kind == 0:
        return mean
    if kind == 1:
        return mean + amp if t >= t_step else mean
    ph = 2.0 * math.pi * freq * t
    if kind == 2:
        return mean + amp if math.sin(ph) >= 0.0 else mean - amp
    if kind == 3:
        return mean + amp * (2.0 / math.pi) * math.asin(math.sin(ph))
    return mean + amp * math.sin(ph)


@njit(cache=True, nogil=True, inline="always")
def staircase(t, mean, amp, freq, t_step, stairs):
    """Staircase reference: ``mean`` before ``t_step``, then ``mean + j amp`` on the j-th stair, a stair every
    ``1/freq`` s (j = 1, 2, ..., ``stairs``; the last one held): the equilibria of a static law, one a stair."""
    if t < t_step:
        return mean
    j = math.floor((t - t_step) * freq) + 1.0
    return mean + amp * min(j, stairs)


def pack_rotation(P, base: int, frequency: float, h: float) -> None:
    """Write ``[cos(w h), sin(w h)]``, ``w = 2 pi frequency``, at ``P[base:base + 2]`` (one step of the
    reference's phase; see :func:`reference_step`)."""
    wh = 2.0 * math.pi * frequency * h
    P[base], P[base + 1] = math.cos(wh), math.sin(wh)


@njit(cache=True, nogil=True, inline="always")
def reference_step(t, step, kind, mean, amp, freq, t_step, cw, sw, S):
    """:func:`reference` at the step ``step`` (time ``t``), for a kernel that calls it once per step.

    The periodic kinds need ``sin(w t)`` every step, the dearest part of a step (measured ~12 of
    ~80 ns). It is rotated instead: ``S[REF_SIN], S[REF_COS]`` hold sin and cos of ``w t`` for the
    next step, advanced by the rotation ``(cw, sw) = (cos w h, sin w h)`` (:func:`pack_rotation`).
    Every ``REF_RESYNC`` steps, and whenever ``w`` changed (a live frequency change), the pair is
    computed exactly, so the rounding of the rotation never exceeds ~``REF_RESYNC`` ulps (about
    1e-14 of the amplitude), and a run gives the same samples however it is cut into chunks.
    """
    if kind < 2:
        return reference(t, kind, mean, amp, freq, t_step)
    w = 2.0 * math.pi * freq
    if (int(step) & (REF_RESYNC - 1)) == 0 or S[L.REF_W] != w:
        ph = w * t
        s, c = math.sin(ph), math.cos(ph)
        S[L.REF_W] = w
    else:
        s, c = S[L.REF_SIN], S[L.REF_COS]
    S[L.REF_SIN] = s * cw + c * sw
    S[L.REF_COS] = c * cw - s * sw
    if kind == 2:
        return mean + amp if s >= 0.0 else mean - amp
    if kind == 3:
        return mean + amp * (2.0 / math.pi) * math.asin(min(1.0, max(-1.0, s)))
    return mean + amp * s


def pack_forces(P, base: int, disturbance) -> None:
    """Write the force block of a :class:`~maglev.config.DisturbanceConfig` at ``P[base:base + 6]``."""
    d = disturbance
    P[base:base + FORCE_BLOCK] = (d.vibration_amplitude, 2 * math.pi * d.vibration_frequency, d.vibration_start,
                                  d.pulse_force, d.pulse_start, d.pulse_start + d.pulse_duration)


@njit(cache=True, nogil=True, inline="always")
def forces_set(P, base):
    """True if the force block at ``P[base:]`` holds a vibration or a pulse (else the external force is 0).

    Kernels decide it once per chunk (``P`` is constant within one) and skip :func:`external_force`
    otherwise: evaluated every step it cost ~10 of 41 ns a step of the cascade.
    """
    return P[base] != 0.0 or P[base + 3] != 0.0


@njit(cache=True, nogil=True, inline="always")
def external_force(t, P, base):
    """Base vibration ``A sin(w (t - t_v))`` for ``t >= t_v`` plus the force pulse [N], positive downwards."""
    f = 0.0
    if P[base] != 0.0 and t >= P[base + 2]:
        f += P[base] * math.sin(P[base + 1] * (t - P[base + 2]))
    if P[base + 3] != 0.0 and P[base + 4] <= t < P[base + 5]:
        f += P[base + 3]
    return f


@njit(cache=True, nogil=True)
def event(events, S, kind, t, value):
    """Append ``[kind, t, value]`` to the chunk's event buffer (counted even when it is full)."""
    n = int(S[L.N_EVENTS])
    if n < events.shape[0]:
        events[n, 0] = kind
        events[n, 1] = t
        events[n, 2] = value
    S[L.N_EVENTS] = n + 1


@njit(cache=True, nogil=True, inline="always")
def free_flight(x, xmin, xmax, S):
    """Between the stops and resting on neither: :func:`travel_limits` would change nothing.

    Kernels test it before calling :func:`travel_limits`: with its body (and its event calls) in
    every step's path a step cost 1.5x more (65 against 41 ns; the same test inside it did not help).
    """
    return xmin < x < xmax and S[L.CONTACT] == 0.0


@njit(cache=True, nogil=True, inline="always")
def travel_limits(x, c, xmin, xmax, S, events, t):
    """Inelastic stops at the magnet face ``xmin`` and the floor ``xmax``; reports contact, fell, release.

    Returns the position and velocity after the stops.
    """
    contact = S[L.CONTACT]
    if x <= xmin:
        x = xmin
        if c < 0.0:
            c = 0.0
        if contact != 1.0:
            S[L.CONTACT] = 1.0
            S[L.N_CONTACT] += 1.0
            event(events, S, L.EV_CONTACT, t, x)
    elif x >= xmax:
        x = xmax
        if c > 0.0:
            c = 0.0
        if contact != 2.0:
            S[L.CONTACT] = 2.0
            S[L.N_FELL] += 1.0
            event(events, S, L.EV_FELL, t, x)
    elif contact != 0.0:
        S[L.CONTACT] = 0.0
        event(events, S, L.EV_RELEASE, t, x)
    return x, c


@njit(cache=True, nogil=True)
def stop_diverged(S, events, t, value):
    """Mark the run diverged at ``t``: the kernel stops before a non-finite state is stored."""
    S[L.STATUS] = L.STATUS_DIVERGED
    S[L.T_DIVERGED] = t
    event(events, S, L.EV_DIVERGED, t, value if math.isfinite(value) else 0.0)
