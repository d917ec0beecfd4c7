"""Hysteresis compensation, the practitioner's answer: an inverse Prandtl–Ishlinskii operator in the drive path.

The compensator is identified as a real one is: the stack is swept slowly over its range (a quasi-static
triangle, so that the amplifier's pole and limits do not shape the loop; creep is in it, as on a bench), the
stroke is read (here the stack model's effective voltage), and a PI operator with fixed thresholds is fitted
by non-negative least squares on the play operators' outputs.  Its analytic inverse
(:func:`~mslms.piezo.hysteresis.pi_inverse`) then sits between the controller and the amplifier: the
controller asks for a stroke (in volts of a linear stack) and the inverse gives the voltage that makes it.

:func:`identify` reports the fitted loop (its width, the fit's residual) and the compensation's residual: the
largest error of stack(inverse(v)) against v over another sweep, as a fraction of the full stroke.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import nnls

from .hysteresis import major_loop_width, pi_apply, pi_inverse, pi_thresholds
from .stack import N_REC, StackModel, StackSettings, stack_tick

SWEEP_HZ = 1.0  # the quasi-static sweep's rate: 1 s a cycle, far below the amplifier's pole and limits
SWEEP_CYCLES = 3  # the fit reads the last two (the first leaves the virgin state)


@dataclass(frozen=True)
class Compensator:
    """An identified PI model of the stacks and its inverse.

    Attributes
    ----------
    thresholds, weights : ndarray, shape (n,)
        The fitted PI operator (V).
    inverse_thresholds, inverse_weights : ndarray, shape (n,)
        Its inverse: the compensator in the drive path.
    fitted_width : float
        The fitted operator's major-loop width (fraction of the stroke).
    measured_width : float
        The sweep's measured loop width.
    fit_residual : float
        The fit's rms residual over the sweep, a fraction of the full stroke (2 Vmax).
    residual : float
        The compensation's largest error over a second sweep (stack after inverse against the asked
        stroke), a fraction of the full stroke; the uncompensated stack's is ``uncompensated``.
    uncompensated : float
    """

    thresholds: np.ndarray
    weights: np.ndarray
    inverse_thresholds: np.ndarray
    inverse_weights: np.ndarray
    fitted_width: float
    measured_width: float
    fit_residual: float
    residual: float
    uncompensated: float
    sweep_v: np.ndarray  # the fit's sweep (the cycles it read), V
    sweep_y: np.ndarray  # the stacks' effective voltage along it, V
    sweep_fit: np.ndarray  # the fitted operator's along it, V

    def report(self) -> dict:
        """JSON-ready figures."""
        return {
            "operators": int(self.thresholds.size),
            "measured_width": round(self.measured_width, 5),
            "fitted_width": round(self.fitted_width, 5),
            "fit_residual": round(self.fit_residual, 6),
            "compensated_residual": round(self.residual, 6),
            "uncompensated_residual": round(self.uncompensated, 6),
        }


def _sweep(settings: StackSettings, v_max: float, dt: float, v: np.ndarray) -> np.ndarray:
    """The effective voltage of one stack of these settings (no amplifier pole, no limits) along ``v``."""
    quiet = replace(settings, current_limit_a=0.0, slew_limit_v_per_us=0.0)  # a slow sweep meets no limit
    st = StackModel(quiet, 1, np.array([[-v_max, v_max]]), np.array([0.0]), dt)
    y, out, rec, cmd = np.empty(v.size), np.zeros(1), np.zeros((1, N_REC)), np.zeros(1)
    for k, x in enumerate(v):
        cmd[0] = x
        stack_tick(st.par, st.state, st.plays, st.thresholds, st.weights, cmd, out, rec, True)
        y[k] = out[0]
    return y


def _triangle(v_max: float, dt: float, cycles: int, amplitude: float = 1.0) -> np.ndarray:
    t = np.arange(round(cycles / SWEEP_HZ / dt)) * dt
    phase = (t * SWEEP_HZ) % 1.0
    tri = np.where(phase < 0.25, 4 * phase, np.where(phase < 0.75, 2 - 4 * phase, 4 * phase - 4))
    return amplitude * v_max * tri


def identify(settings: StackSettings, v_max: float, operators: int = 16, dt: float = 5e-5) -> Compensator:
    """Fit a PI operator to a quasi-static sweep of the stacks and build its inverse.

    Parameters
    ----------
    settings : StackSettings
        The stacks as they are (their hysteresis and creep; the amplifier plays no part in a slow sweep).
    v_max : float
        The drive range, V (+-).
    operators : int
        Play operators of the fitted model (thresholds v_max i / operators).
    dt : float
        The sweep's sampling step, s.
    """
    v = _triangle(v_max, dt, SWEEP_CYCLES)
    y = _sweep(settings, v_max, dt, v)
    keep = slice(round(1 / SWEEP_HZ / dt), None)  # from the second cycle on
    r = pi_thresholds(v_max, operators)
    phi = np.empty((v.size, operators))
    for i in range(operators):
        e = np.zeros(operators)
        e[i] = 1.0
        phi[:, i] = pi_apply(r, e, v)  # each play operator's output alone
    w, _ = nnls(phi[keep], y[keep])
    if not w[0] > 0:
        w[0] = 1e-6  # a loop with no linear part has no inverse: the smallest one
    fit = phi @ w
    rp, wp = pi_inverse(r, w)
    # a second sweep, at 80 % of the range with reversals inside the loop: stack(inverse(v)) against v
    check = np.concatenate([_triangle(v_max, dt, 2, 0.8), _triangle(v_max, dt, 2, 0.4)])
    y_comp = _sweep(settings, v_max, dt, pi_apply(rp, wp, check))
    y_raw = _sweep(settings, v_max, dt, check)
    span = 2.0 * v_max
    return Compensator(
        thresholds=r,
        weights=w,
        inverse_thresholds=rp,
        inverse_weights=wp,
        fitted_width=major_loop_width(v[keep], fit[keep], v_max),
        measured_width=major_loop_width(v[keep], y[keep], v_max),
        fit_residual=float(np.sqrt(np.mean((fit[keep] - y[keep]) ** 2)) / span),
        residual=float(np.max(np.abs(y_comp[keep] - check[keep])) / span),
        uncompensated=float(np.max(np.abs(y_raw[keep] - check[keep])) / span),
        sweep_v=v[keep][::10].copy(),
        sweep_y=y[keep][::10].copy(),
        sweep_fit=fit[keep][::10].copy(),
    )
