"""Sliding-mode feedback (SM-LMS 2's feedback part): the drive from the sliding surface and the surface's
update (eq. 37)."""

from __future__ import annotations

from .common import _inline
from .layout import P_ALPHA, P_EPS, P_GAIN

# numba caches by file: this changes with any module of the package (.digest)
KERNELS_DIGEST = "bdd38eed9929f5c6"


@_inline
def _smc_output(st, M, L):
    """yfb_m = -gain sat((gam s)_m / eps): the boundary-layer switching law on the surface ``s`` (L,)."""
    par, yfb = st.par, st.yfb
    gam, s = st.gam, st.s
    gain, eps = par[P_GAIN], par[P_EPS]
    for m in range(M):
        acc = 0.0
        for l in range(L):
            acc += gam[m, l] * s[l]
        x = acc / eps
        if x > 1.0:
            x = 1.0
        elif x < -1.0:
            x = -1.0
        yfb[m] = -gain * x


@_inline
def _smc_surface(st, e, t, L):
    """The sliding surface s_l = alpha e_l(k) + e_l(k-1) (eq. 37) of error row ``e[t]``."""
    s, eprev = st.s, st.eprev
    alpha = st.par[P_ALPHA]
    for l in range(L):
        s[l] = alpha * e[t, l] + eprev[l]  # eq. 37 surface
