"""A tiny deterministic noise generator for the compiled kernels.

The state is the 48-bit integer of ``drand48`` kept exactly in a float64 slot of the state vector,
so a run's noise depends only on its seed and survives chunking (numba's own generator is global
per thread and would mix the noise of two students' sessions).
"""

import math

from numba import njit

_A = 0x5DEECE66D
_C = 0xB
_MASK = (1 << 48) - 1


def seed_state(seed: int) -> float:
    """Initial generator state for a seed, as stored in ``S[RNG]``."""
    return float(((int(seed) << 16) | 0x330E) & _MASK)


@njit(cache=True, nogil=True, inline="always")
def uniform(S, idx):
    """A uniform number in (0, 1); advances the state held in ``S[idx]``."""
    s = (int(S[idx]) * _A + _C) & _MASK
    S[idx] = float(s)
    return (s + 0.5) / 281474976710656.0


@njit(cache=True, nogil=True, inline="always")
def normal(S, idx):
    """A standard normal number (Box-Muller)."""
    u1 = uniform(S, idx)
    u2 = uniform(S, idx)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)
