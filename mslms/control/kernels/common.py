"""The compiler settings of the kernel package and the small arithmetic helpers several concerns share."""

from __future__ import annotations

from numba import njit

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


# No reference counting inside the kernels: they never allocate, and NRT's atomic incref/decref on every
# array handed to an inlined per-sample function would cost more than the arithmetic (measured 4-40x).
_jit = njit(cache=True, _nrt=False, nogil=True)  # nogil: the viewer draws while the sim thread runs
# Small helpers are inlined in numba's IR; the per-sample bodies (_output, _adapt and what they call) are
# compiled once as functions of their own, which every entry point calls (LLVM still inlines across them
# where it pays): inlined at the IR level, each caller typed and compiled its own copy, _adapt_live twice
# inside _adapt, and a fresh clone spent 4-5 minutes per entry point compiling (measured 538 s for the block
# and streaming forms; 77 s now).  Call them with int64 scalars, never a literal (``np.int64(0)``, not
# ``0``): a literal argument compiles a specialisation of its own (tests/test_compile_once.py).
_inline = njit(cache=True, _nrt=False, nogil=True, inline="always")


@_inline
def _dot4(sp, l, m, rbuf, q, n):
    """sum_i sp[l, m, i] rbuf[q, i] with four interleaved partial sums: four independent add chains (a
    fixed order, so every caller gets the same bits) instead of one serial chain, ~3x faster for long paths."""
    a0 = a1 = a2 = a3 = 0.0
    n4 = n - n % 4
    for i in range(0, n4, 4):
        a0 += sp[l, m, i] * rbuf[q, i]
        a1 += sp[l, m, i + 1] * rbuf[q, i + 1]
        a2 += sp[l, m, i + 2] * rbuf[q, i + 2]
        a3 += sp[l, m, i + 3] * rbuf[q, i + 3]
    for i in range(n4, n):
        a0 += sp[l, m, i] * rbuf[q, i]
    return (a0 + a1) + (a2 + a3)


@_inline
def _four(i0, count):
    """A group of up to four indices from ``i0`` (of ``count``): its size k and the other three, a missing
    member repeating ``i0`` (computed, not written, by the side-by-side sums that use it)."""
    k = min(4, count - i0)
    return k, i0 + 1 if k > 1 else i0, i0 + 2 if k > 2 else i0, i0 + 3 if k > 3 else i0


@_inline
def _record(wflat, w_out, nrec):
    for i in range(wflat.shape[0]):
        w_out[nrec, i] = wflat[i]
