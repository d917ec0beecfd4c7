"""Online control-path identification with auxiliary noise: its settings and the model-quality measures.

Every controller that uses a path model (the filtered-x variants, the sliding-mode direction, MPSMC's model)
can identify that model while it controls.  Each actuator adds its own white Gaussian noise v_m, independent
of the others and of the reference; an adaptive FIR Ŝ (L, M, Ls) driven by the noise history is adapted on
the modelling error, and the filtered-x controllers filter their reference through it at once.  The
compiled per-sample code is :func:`mslms.control.kernels.online_id._online_model`; this module holds what Python
needs around it.

Schemes
-------
``"eriksson"``
    Eriksson & Allie (1989): constant noise level, fixed step, modelling error f = e - Ŝ v.  The primary
    disturbance and the control signal's contribution stay in f as interference: the model is noisy and
    slow unless the noise is loud.
``"cleaned"`` (the default when on)
    The modelling error is cleaned first: a short cancelling filter h on the reference history (the idea of
    Zhang, Lan & Ser's third filter) removes from e everything correlated with the reference, i.e. the
    referenced disturbance *and* the control signal's contribution, f = e - Ŝ v - h r.  The noise power is
    scheduled (in the spirit of Akhtar, Abe & Kawamata 2006): the fast mean squares of f and of the control
    error e - Ŝ v are compared with their floors (the lowest recent level, rising slowly); while both sit
    at their floors the noise is set so that the model's estimate of its own contribution at the sensors is
    ``noise_floor_db`` below the modelling-error floor, and when either rises more than ``trigger_db``
    above its floor (the plant changed, or the model is wrong) the noise goes up in proportion, to the full
    ``noise_v`` at most.  Identification and control then take turns: the controller stands still while
    the modelling error is above its dead band, the large modelling step (up to ``mu``) waits until the
    controller has stood still for ``holdoff_samples`` (the slow cancelling filter settling on the steady
    tones: a tone left in the modelling error would be learnt into the model at its own frequency), an
    identification ends when the modelling error is back at its floor or after ``identify_samples``, and the
    model is then held for as long while the controller converges on it.  The large step is ``mu`` times the
    excess of the modelling error over its floor as a fraction of it (what sat at the floor is interference,
    what rose above it is the model's error); the refining step at rest is ``mu_min`` times the noise's share
    of the modelling error.

In both schemes the controller adapts on e - Ŝ v: the model's estimate of the noise is taken out of the
error it descends.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.validation import check_float, check_int
from .kernels.codes import OnlineScheme

SCHEMES = tuple(m.name.lower() for m in OnlineScheme)  # the scene's names of the schemes, in code order


@dataclass(frozen=True, kw_only=True)
class OnlinePath:
    """Settings of online control-path identification.

    Parameters
    ----------
    scheme : {"off", "eriksson", "cleaned"}
    noise_v : float
        Full auxiliary-noise level per actuator, V rms (Eriksson: the constant level).
    mu : float
        Normalised modelling step at the full noise level (Eriksson: the step), in (0, 2).
    mu_min : float
        Normalised modelling step at the lowest noise level (``cleaned``).
    cancel_mu : float
        Normalised step of the cancelling filter (``cleaned``), in (0, 2).
    cancel_taps : int
        Taps per reference channel of the cancelling filter (2 for quadrature references).
    taps : int
        Length Ls of the online FIR model; 0 keeps the length of the initial (offline) model, otherwise it
        is truncated or zero-padded to ``taps``.
    power_samples : int
        Time constant (samples) of the fast mean squares the schedule compares.
    floor_rise_samples : int
        The floors follow a falling level at once and a rising one by a factor e per this many samples.
    noise_floor_db : float
        Converged: the model's estimate of the noise at the sensors, dB relative to the modelling-error floor.
    trigger_db : float
        Dead band: the levels may rise this far above their floors before the noise goes up.
    kappa : float
        Noise power target per unit of excess level ratio beyond the dead band.
    min_noise_db : float
        The lowest noise power, dB relative to the full level.
    gain_samples : int
        Smoothing (samples) of the noise power as it follows its target.
    holdoff_samples : int
        The modelling step rises only once the modelling error has stayed above its dead band this long (the
        cancelling filter's settling time: a burst of the returning tones must not be learnt as the path).
    model_floor_db : float
        The modelling error counts as at its floor up to this share (dB) of the model's noise estimate above
        it: what a model of this length and step cannot remove (the path's tail beyond ``taps``, misadjustment).
    identify_samples : int
        Budget of one identification (samples at the large step): when it is spent and the errors still sit
        above their floors, that is taken as the changed plant's new normal and the floors restart there.
    refit : bool
        ``cleaned`` only: at the end of each identification, solve for the model by least squares over the
        samples the identification recorded (at most ``identify_samples``; noise, error and references,
        the referenced tones as unknowns of their own) and take that solution as the model.  It removes the
        two limits of the normalised step: the cancelling filter's notch at the lines and the convergence
        time of ``M taps`` coefficients per sensor.  Costs a record of ``identify_samples`` rows and normal
        equations of ``(M taps + R)^2`` floats (34 MB for 4 x 512 taps), and one solve per identification.
    refit_weights : bool
        With ``refit``: then also solve the feedforward weights of a filtered-x controller on the same record
        (one least-squares step through the refit model towards cancelling the tones the record holds),
        instead of leaving the controller to converge from where it stood.
    normalise_step : bool
        With ``refit``: at each refit, scale each reference's feedforward step by the initial model's squared
        gain at the reference's frequency over the refit model's (:mod:`mslms.control.step_scaling`), so that
        the step keeps its margin to the stability bound as the plant's gain at the lines moves.
    refit_work : int
        With ``refit``: the solve's work per control tick, in multiply-adds.  A real controller solves beside
        its sample loop and swaps the model in when it is ready; so does the kernel, spreading the solve over
        the ticks after the identification (a record of 4 x 512 taps and 4653 samples is about 1.6e9
        multiply-adds, products over the record's columns counted twice: 0.31 s at 10 kHz with 5e5 a tick,
        ~0.3 ms of this project's machine a tick).  The controller stands still meanwhile.  The swap tick
        follows from the work alone, never from the wall clock, and the solution is the same bits at any
        budget.  0: all of it in the tick the identification ends (the loop stalls for the solve).
    seed : int
        Seed of the noise (counter based: the same seed, the same noise, chunked or not).
    """

    scheme: str = "off"
    noise_v: float = 1.0
    mu: float = 0.05
    mu_min: float = 0.005
    cancel_mu: float = 0.003
    cancel_taps: int = 2
    taps: int = 0
    power_samples: int = 1024
    floor_rise_samples: int = 5000
    noise_floor_db: float = -3.0
    trigger_db: float = 3.0
    kappa: float = 100.0
    min_noise_db: float = -60.0
    gain_samples: int = 256
    holdoff_samples: int = 6000
    model_floor_db: float = -13.0
    identify_samples: int = 10000
    refit: bool = False
    refit_weights: bool = False
    normalise_step: bool = False
    refit_work: int = 0
    seed: int = 0

    def __post_init__(self):
        if self.scheme not in SCHEMES:
            raise ValueError(f"online_path must be one of {', '.join(map(repr, SCHEMES))}, got {self.scheme!r}")
        check_float("online.noise_v", self.noise_v, 0.0, low_open=True)
        check_float("online.mu", self.mu, 0.0, 2.0, low_open=True, high_open=True)
        check_float("online.mu_min", self.mu_min, 0.0, self.mu)
        check_float("online.cancel_mu", self.cancel_mu, 0.0, 2.0, low_open=True, high_open=True)
        check_int("online.cancel_taps", self.cancel_taps, low=1)
        check_int("online.taps", self.taps, low=0)
        check_int("online.power_samples", self.power_samples, low=1)
        check_int("online.floor_rise_samples", self.floor_rise_samples, low=1)
        check_float("online.noise_floor_db", self.noise_floor_db, -100.0, 40.0)
        check_float("online.trigger_db", self.trigger_db, 0.0, 40.0, low_open=True)
        check_float("online.kappa", self.kappa, 0.0)
        check_float("online.min_noise_db", self.min_noise_db, -200.0, 0.0)
        check_int("online.gain_samples", self.gain_samples, low=1)
        check_int("online.holdoff_samples", self.holdoff_samples, low=0)
        check_float("online.model_floor_db", self.model_floor_db, -100.0, 0.0)
        check_int("online.identify_samples", self.identify_samples, low=1)
        check_int("online.seed", self.seed, low=0)
        if not isinstance(self.refit, bool):
            raise ValueError(f"online.refit must be true or false, got {self.refit!r}")
        check_int("online.refit_work", self.refit_work, low=0)
        if not isinstance(self.refit_weights, bool):
            raise ValueError(f"online.refit_weights must be true or false, got {self.refit_weights!r}")
        if self.refit_weights and not self.refit:
            raise ValueError(f"online.refit_weights must be false without refit = true, got {self.refit_weights!r}")
        if not isinstance(self.normalise_step, bool):
            raise ValueError(f"online.normalise_step must be true or false, got {self.normalise_step!r}")
        if self.normalise_step and not self.refit:
            raise ValueError(
                f"online.normalise_step must be false without refit = true (it acts at each refit), "
                f"got {self.normalise_step!r}"
            )
        if self.refit and self.scheme == "eriksson":
            raise ValueError(
                f"online.refit must be false with online_path 'eriksson' (it refits 'cleaned'), got {self.refit!r}"
            )

    @property
    def on(self) -> bool:
        return self.scheme != "off"

    @property
    def min_gain2(self) -> float:
        """The lowest noise power relative to the full level (1 for Eriksson: constant)."""
        return 1.0 if self.scheme == "eriksson" else 10.0 ** (self.min_noise_db / 10.0)

    def settings(self) -> dict[str, float]:
        """The kernel's settings by name (``kernels.layout.ONLINE_SETTINGS``) from these parameters."""
        return dict(
            SIGMA=self.noise_v,
            MUMAX=self.mu,
            MUMIN=self.mu_min,
            HMU=self.cancel_mu,
            PC=1.0 / self.power_samples,
            RISE=math.exp(1.0 / self.floor_rise_samples),
            BETA=10.0 ** (self.noise_floor_db / 10.0),
            G2MIN=self.min_gain2,
            KAPPA=self.kappa,
            DEAD=10.0 ** (self.trigger_db / 10.0) - 1.0,
            GC=1.0 / self.gain_samples,
            HOLDN=float(self.holdoff_samples),
            EPS=10.0 ** (self.model_floor_db / 10.0),
            IDN=float(self.identify_samples),
            RWORK=float(self.refit_work),
        )


def _responses(model_fir, true_fir, freqs_hz, fs_hz):
    a, b = np.asarray(model_fir, float), np.asarray(true_fir, float)
    n = max(a.shape[2], b.shape[2])
    a = np.pad(a, ((0, 0), (0, 0), (0, n - a.shape[2])))
    b = np.pad(b, ((0, 0), (0, 0), (0, n - b.shape[2])))
    f = np.atleast_1d(np.asarray(freqs_hz, float))
    z = np.exp(-2j * np.pi * np.outer(f / fs_hz, np.arange(n)))
    return np.einsum("fn,lmn->flm", z, a), np.einsum("fn,lmn->flm", z, b)


def matrix_error_db(model_fir: np.ndarray, true_fir: np.ndarray, freqs_hz, fs_hz: float) -> np.ndarray:
    """The model's error as a matrix at ``freqs_hz``: 10 log10 ||S - Ŝ||²_F / ||S||²_F, dB, shape (n_freq,).

    What a multichannel filtered-x controller sees: a weak cross path's large relative error weighs little.
    """
    sa, sb = _responses(model_fir, true_fir, freqs_hz, fs_hz)
    num = np.sum(np.abs(sb - sa) ** 2, axis=(1, 2))
    den = np.maximum(np.sum(np.abs(sb) ** 2, axis=(1, 2)), 1e-300)
    return 10.0 * np.log10(num / den + 1e-30)


def modelling_error_db(model_fir: np.ndarray, true_fir: np.ndarray, freqs_hz, fs_hz: float) -> np.ndarray:
    """The model's error against the true path at ``freqs_hz``, per path: 10 log10 |S - Ŝ|² / |S|², dB.

    Parameters
    ----------
    model_fir, true_fir : ndarray, shape (L, M, n) and (L, M, n')
        Impulse responses (the shorter is zero-padded).
    freqs_hz : sequence of float
        Frequencies (Hz) to compare at, e.g. the referenced mesh lines.
    fs_hz : float
        The sample rate of both, Hz.

    Returns
    -------
    ndarray, shape (n_freq, L, M)
        NaN for a path whose true response is exactly zero there (a dead stack's column): a relative error
        of a path the plant does not have is not defined.
    """
    sa, sb = _responses(model_fir, true_fir, freqs_hz, fs_hz)
    den = np.abs(sb) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        out = 10.0 * np.log10(np.abs(sb - sa) ** 2 / np.maximum(den, 1e-300) + 1e-30)
    return np.where(den > 0.0, out, np.nan)


def resized_fir(fir: np.ndarray, taps: int) -> np.ndarray:
    """``fir`` (L, M, n) truncated or zero-padded to ``taps`` (0: unchanged)."""
    if taps == 0 or taps == fir.shape[2]:
        return fir
    if taps < fir.shape[2]:
        return np.ascontiguousarray(fir[:, :, :taps])
    return np.pad(fir, ((0, 0), (0, 0), (0, taps - fir.shape[2])))
