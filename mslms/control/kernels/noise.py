"""The auxiliary noise of online identification: counter-based Gaussian samples (no state but the seed)."""

from __future__ import annotations

import numpy as np

from .common import _inline, _jit

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


_U30, _U27, _U31, _U11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_GOLD, _MIX1, _MIX2 = np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)


@_inline
def _mix64(x):
    """splitmix64's finaliser: a bijective scramble of a 64-bit counter (uint64 arithmetic wraps)."""
    x = (x ^ (x >> _U30)) * _MIX1
    x = (x ^ (x >> _U27)) * _MIX2
    return x ^ (x >> _U31)


@_inline
def _unit(x):
    """A uniform sample in (0, 1) from the top 53 bits of a scrambled counter."""
    return (float(_mix64(x) >> _U11) + 0.5) * 1.1102230246251565e-16


@_inline
def _gauss(seed, k, m):
    """A standard normal sample for sample ``k``, channel ``m`` of stream ``seed`` (Box-Muller on two counters).

    Counter based: a function of (seed, k, m) alone, so a chunked run, a reset and a replay draw the very
    same noise, and nothing but the seed is state.
    """
    base = np.uint64(seed) * _GOLD + np.uint64(k) * np.uint64(0x100000001B3) + np.uint64(m) * np.uint64(0x51ED27)
    u1 = _unit(base)
    u2 = _unit(base ^ _GOLD)
    return np.sqrt(-2.0 * np.log(u1)) * np.cos(6.283185307179586 * u2)


@_jit
def auxiliary_noise(seed, k, m):
    """:func:`_gauss` for Python: the unit auxiliary noise sample of actuator ``m`` at controller sample ``k``."""
    return _gauss(seed, k, m)
