"""Run a controller over arrays at signal level: reference, disturbance and a true control path.

    e_k = d_k + (S * y)_k      (S: the true path, FIR (L, M, n); identity when not given)

The loop is the compiled :func:`mslms.control.kernels.run_block` calling the controller's own streaming
kernels, so it gives the numbers a per-sample loop over ``output`` / ``adapt`` gives (a SISO pure
feedforward runs a specialised copy of that code, the same bits; ``tests/test_kernel_specialisation.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.validation import check_array, check_int
from .base import Controller, Divergence
from .kernels import path_step
from .paths import ControlPath


class PathSimulator:
    """A true control path with its drive history, so chunked runs continue where they stopped."""

    def __init__(self, path: ControlPath):
        if not isinstance(path, ControlPath):
            raise ValueError(f"path must be a ControlPath, got {type(path).__name__}")
        self.path = path
        self.history = np.zeros((path.n_act, path.n_taps))

    def step(self, y, d) -> np.ndarray:
        """Push drive ``y`` (M,) and return the error ``d + S * y`` (L,)."""
        e = np.empty(self.path.n_err)
        path_step(self.path.fir, self.history, np.asarray(y, float), np.asarray(d, float), e)
        return e

    def reset(self) -> None:
        self.history[:] = 0.0


@dataclass(frozen=True)
class SignalResult:
    """What :func:`run_signal` returns.

    Attributes
    ----------
    y : ndarray, shape (n, M)
        Drive given at each sample.
    e : ndarray, shape (n, L)
        Error measured at each sample.
    weights : ndarray, shape (n_rec, M, R, taps)
        Weights after the samples whose global index is a multiple of ``record_every``.
    weight_index : ndarray, shape (n_rec,)
        Global sample index of each weight row.
    divergence : Divergence or None
    """

    y: np.ndarray
    e: np.ndarray
    weights: np.ndarray
    weight_index: np.ndarray
    divergence: Divergence | None

    @property
    def diverged(self) -> bool:
        return self.divergence is not None


def run_signal(
    controller: Controller,
    reference,
    disturbance,
    path: ControlPath | PathSimulator | None = None,
    record_every: int = 1,
) -> SignalResult:
    """Run ``controller`` over a block.

    Parameters
    ----------
    controller : Controller
        Continues from its current state (call ``reset()`` first for a fresh run).
    reference : ndarray, shape (n,) or (n, R)
    disturbance : ndarray, shape (n,) or (n, L)
        The error with no control, d.
    path : ControlPath or PathSimulator, optional
        The true control path; a :class:`PathSimulator` keeps its history between calls (chunked runs).
        Default: identity (e = d + y, needs M == L).
    record_every : int
        Weight-history decimation (1 = every sample).
    """
    c = controller
    r = check_array("reference", reference)
    d = check_array("disturbance", disturbance)
    r = r[:, None] if r.ndim == 1 else r
    d = d[:, None] if d.ndim == 1 else d
    if r.ndim != 2 or r.shape[1] != c.n_refs:
        raise ValueError(f"reference must have shape (n, R={c.n_refs}), got {np.shape(reference)}")
    if d.ndim != 2 or d.shape[1] != c.n_err or d.shape[0] != r.shape[0]:
        raise ValueError(f"disturbance must have shape (n={r.shape[0]}, L={c.n_err}), got {np.shape(disturbance)}")
    record_every = check_int("record_every", record_every)
    if path is None:
        if c.n_act != c.n_err:
            raise ValueError(f"no path given: identity needs n_act == n_err, got {c.n_act}, {c.n_err}")
        path = ControlPath.identity(c.n_act)
    sim = path if isinstance(path, PathSimulator) else PathSimulator(path)
    if (sim.path.n_err, sim.path.n_act) != (c.n_err, c.n_act):
        raise ValueError(
            f"path has shape (L={sim.path.n_err}, M={sim.path.n_act}), controller has (L={c.n_err}, M={c.n_act})"
        )
    n = r.shape[0]
    k0 = c.n_samples
    first = (-k0) % record_every
    n_rec = 0 if first >= n else (n - 1 - first) // record_every + 1
    y = np.zeros((n, c.n_act))
    e = np.zeros((n, c.n_err))
    w = np.zeros((n_rec, c.n_act * c.n_refs * c.taps))
    got = c.kernel.run_block(r, d, sim.path.fir, sim.history, y, e, w, record_every, k0)
    assert got == n_rec
    idx = k0 + first + record_every * np.arange(n_rec)
    return SignalResult(
        y=y, e=e, weights=w.reshape(n_rec, c.n_act, c.n_refs, c.taps), weight_index=idx, divergence=c.divergence
    )
