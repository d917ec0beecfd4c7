"""Gear-mesh excitation force and a shaft tachometer (streaming, seeded, numpy/scipy only).

Signal model
------------
The shaft turns by ``u`` revolutions (``θ = 2π u`` rad).  The angle is integrated sample by sample from the
speed profile f(t) (shaft Hz, left rectangle rule, so the speed of sample i acts from sample i to i + 1)::

    u[0] = 0,     u[i+1] = u[i] + f[i] / fs

With Z teeth the mesh frequency is f_m = Z f.  The force (N) is::

    F = s · ( Σ_k a_k E(θ) sin(k Z θ + P(θ) + φ_k)  +  noise  +  impacts )

    E(θ) = 1 + Σ_n m_n cos(n θ)        amplitude modulation (load variation, eccentricity), orders n = 1, 2, ...
    P(θ) = Σ_n β_n sin(n θ)            phase modulation (transmission error), orders n = 1, 2, ...

with a_k the ``harmonic_amplitudes_n`` (k = 1..K), φ_k the ``harmonic_phases_rad``, m_n the ``am_depth``,
β_n the ``fm_index_rad`` (the same E and P for every harmonic) and s the live amplitude scale (1 by default).
``set_sidebands(False)`` sets E = 1 and P = 0 (pure mesh harmonics).

* ``noise``: white Gaussian, ``noise_rms_n`` rms per sample (flat from 0 to fs/2).
* ``impacts``: a tooth defect hit once per revolution, each time the shaft passes a whole number of turns
  (θ = 2π r, r = 0, 1, 2, ...; the first at t = 0): a half-sine pulse ``impact_n · sin(π τ / w)`` for
  0 < τ < w = ``impact_width_s`` after the exact (sub-sample, linearly interpolated) crossing time.

Spectrum at constant speed.  Write g(θ) = E(θ) exp(i P(θ)) = Σ_p c_p exp(i p θ); then
F = s Σ_k a_k Im(g(θ) exp(i (k Z θ + φ_k))), i.e. lines at the shaft orders q = k Z + p: the mesh harmonic
(p = 0) and its sidebands f_m·k ± |p| f.  For one AM order n, c_{±n} = m_n / 2; for one FM order n,
c_{p n} = J_p(β_n) (Bessel); for AM and FM at order 1 together, c_p = J_p(β) + m/2 (J_{p-1}(β) + J_{p+1}(β)).
:meth:`GearMeshGenerator.lines` evaluates c_p numerically (FFT of g over one revolution) and sums the
contributions of all harmonics at each order (folding negative orders onto positive ones), so the listed
amplitudes are those a single-bin DFT over whole revolutions measures.

Speed profiles (:class:`SpeedProfile`)
--------------------------------------
* ``constant``: f = ``shaft_hz``; live :meth:`GearMeshGenerator.set_shaft_hz` changes it.
* ``ramp``: linear run-up from ``shaft_hz`` to ``end_shaft_hz`` over ``ramp_duration_s`` starting at
  ``ramp_start_s``; constant before and after.
* ``drift``: f = f0 exp(x), x a first-order Gauss-Markov (Ornstein-Uhlenbeck) process sampled exactly,
  ``x[0] = 0``, ``x[i+1] = a x[i] + σ sqrt(1 - a²) w[i]``, a = exp(-1 / (fs τ)), with σ = ``drift_rel_rms``,
  τ = ``drift_time_s`` and w white unit normal.  The exponential keeps the speed positive; for small σ the
  relative RMS of f about f0 is σ (exactly sqrt(exp(2σ²) - 2 exp(σ²/2) + 1) once stationary).

Streaming and determinism
-------------------------
Every quantity is computed per sample from per-sample state (the angle, the drift state, pending impact
pulses), and each random stream draws exactly one number per sample, so any split of a run into
:meth:`GearMeshGenerator.next` calls gives bit-identical arrays to one call.  The noise stream is seeded from
``GearMeshSpec.seed`` and the drift stream from ``SpeedProfile.seed`` (distinct spawn keys, so equal seeds
do not make the two streams equal).

Defaults describe a helicopter main-gearbox stage: 25 teeth at 40 Hz shaft speed (2400 rpm) put the mesh at
1000 Hz and its second harmonic at 2000 Hz, the ends of the 500-2000 Hz gear-mesh band; 1 kN and 300 N
dynamic mesh force (small beside the kN to tens of kN quasi-static strut loads); 10 % once-per-rev and 5 %
twice-per-rev load modulation and 0.05 rad transmission-error FM (sidebands 20-30 dB below the mesh tone,
as in measured gearbox spectra); 20 N rms broadband noise; no tooth defect (``impact_n = 0``, 0.2 ms contact
pulse when enabled).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.signal import lfilter

from ..core.validation import check_array, check_float, check_int

SPEED_KINDS = ("constant", "ramp", "drift")

_TWO_PI = 2.0 * np.pi


def _check_float_tuple(name: str, value: Any, low: float | None = 0.0, min_len: int = 0) -> tuple[float, ...]:
    """Return ``value`` as a tuple of finite floats >= ``low``, each checked under the name ``name[i]``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a sequence of numbers, got {value!r}")
    out = tuple(check_float(f"{name}[{i}]", v, low) for i, v in enumerate(value))
    if len(out) < min_len:
        raise ValueError(f"{name} must hold at least {min_len} value(s), got {value!r}")
    return out


def _check_seed(name: str, value: Any) -> int:
    return check_int(name, value, low=0)


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


@dataclass(frozen=True, kw_only=True)
class SpeedProfile:
    """Shaft speed over time.

    Attributes
    ----------
    kind : {"constant", "ramp", "drift"}
    shaft_hz : float
        Constant speed, or the start speed of a ramp, or the mean-log speed f0 of a drift (rev/s, > 0).
    end_shaft_hz : float or None
        Ramp end speed (rev/s, > 0); required for ``kind="ramp"``, ignored otherwise.
    ramp_start_s, ramp_duration_s : float
        Ramp start time (s, >= 0) and duration (s, > 0); used by ``kind="ramp"`` only.
    drift_rel_rms : float
        RMS σ of the relative speed drift ln(f / f0) (dimensionless, in [0, 1]); used by ``kind="drift"`` only.
    drift_time_s : float
        Correlation time τ of the drift (s, > 0); used by ``kind="drift"`` only.
    seed : int
        Seed of the drift stream (>= 0).
    """

    kind: str = "constant"
    shaft_hz: float = 40.0
    end_shaft_hz: float | None = None
    ramp_start_s: float = 0.0
    ramp_duration_s: float = 1.0
    drift_rel_rms: float = 0.01
    drift_time_s: float = 2.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in SPEED_KINDS:
            raise ValueError(f"kind must be one of {', '.join(map(repr, SPEED_KINDS))}, got {self.kind!r}")
        set_ = object.__setattr__
        set_(self, "shaft_hz", check_float("shaft_hz", self.shaft_hz, 0.0, low_open=True))
        if self.end_shaft_hz is None:
            if self.kind == "ramp":
                raise ValueError("end_shaft_hz must be a number > 0 for kind='ramp', got None")
        else:
            set_(self, "end_shaft_hz", check_float("end_shaft_hz", self.end_shaft_hz, 0.0, low_open=True))
        set_(self, "ramp_start_s", check_float("ramp_start_s", self.ramp_start_s, 0.0))
        set_(self, "ramp_duration_s", check_float("ramp_duration_s", self.ramp_duration_s, 0.0, low_open=True))
        set_(self, "drift_rel_rms", check_float("drift_rel_rms", self.drift_rel_rms, 0.0, 1.0))
        set_(self, "drift_time_s", check_float("drift_time_s", self.drift_time_s, 0.0, low_open=True))
        set_(self, "seed", _check_seed("seed", self.seed))

    @property
    def max_nominal_hz(self) -> float:
        """Highest deterministic speed of the profile (rev/s): the larger ramp end, else ``shaft_hz``."""
        if self.kind == "ramp":
            return max(self.shaft_hz, float(self.end_shaft_hz))
        return self.shaft_hz


@dataclass(frozen=True, kw_only=True)
class GearMeshSpec:
    """Gear-mesh force parameters (see the module docstring for the signal model).

    Attributes
    ----------
    teeth : int
        Teeth Z on the shaft's gear (>= 1); mesh frequency f_m = Z × shaft speed.
    harmonic_amplitudes_n : tuple of float, shape (K,)
        Force amplitudes a_k at the mesh harmonics k f_m, k = 1..K (N, >= 0; K >= 1).
    harmonic_phases_rad : tuple of float, shape (K,), or None
        Phases φ_k (rad); None means all zero.
    am_depth : tuple of float, shape (N_am,)
        Relative amplitude-modulation depths m_n at shaft orders n = 1..N_am (each in [0, 1], sum <= 1 so the
        envelope stays >= 0).
    fm_index_rad : tuple of float, shape (N_fm,)
        Phase-modulation indices β_n at shaft orders n = 1..N_fm (rad, >= 0).
    noise_rms_n : float
        Broadband white force noise (N rms, >= 0).
    impact_n : float
        Once-per-revolution defect impact amplitude (N, >= 0; 0 = no defect).
    impact_width_s : float
        Width of the half-sine impact pulse (s, > 0; the generator requires >= 2 / fs when impacts are on).
    accessory_hz : tuple of float, shape (J,)
        Tonal forces at fixed frequencies not locked to the shaft (Hz, > 0): an accessory drive at its own
        regulated speed, a stage on a shaft without a tachometer.  No tachometer reference carries them.
    accessory_n : tuple of float, shape (J,)
        Their amplitudes (N, >= 0), one per frequency; phases are drawn from the seed.
    seed : int
        Seed of the noise stream and of the accessory lines' phases (>= 0).
    """

    teeth: int = 25
    harmonic_amplitudes_n: tuple[float, ...] = (1000.0, 300.0)
    harmonic_phases_rad: tuple[float, ...] | None = None
    am_depth: tuple[float, ...] = (0.1, 0.05)
    fm_index_rad: tuple[float, ...] = (0.05,)
    noise_rms_n: float = 20.0
    impact_n: float = 0.0
    impact_width_s: float = 2e-4
    accessory_hz: tuple[float, ...] = ()
    accessory_n: tuple[float, ...] = ()
    seed: int = 0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "teeth", check_int("teeth", self.teeth, 1))
        amps = _check_float_tuple("harmonic_amplitudes_n", self.harmonic_amplitudes_n, 0.0, min_len=1)
        set_(self, "harmonic_amplitudes_n", amps)
        if self.harmonic_phases_rad is None:
            set_(self, "harmonic_phases_rad", (0.0,) * len(amps))
        else:
            phases = _check_float_tuple("harmonic_phases_rad", self.harmonic_phases_rad, None)
            if len(phases) != len(amps):
                raise ValueError(
                    f"harmonic_phases_rad must hold {len(amps)} value(s) (one per harmonic amplitude), "
                    f"got {self.harmonic_phases_rad!r}"
                )
            set_(self, "harmonic_phases_rad", phases)
        am = _check_float_tuple("am_depth", self.am_depth, 0.0)
        for i, m in enumerate(am):
            check_float(f"am_depth[{i}]", m, 0.0, 1.0)
        if sum(am) > 1.0:
            raise ValueError(f"am_depth must sum to <= 1 (envelope >= 0), got {self.am_depth!r} (sum {sum(am):g})")
        set_(self, "am_depth", am)
        set_(self, "fm_index_rad", _check_float_tuple("fm_index_rad", self.fm_index_rad, 0.0))
        set_(self, "noise_rms_n", check_float("noise_rms_n", self.noise_rms_n, 0.0))
        set_(self, "impact_n", check_float("impact_n", self.impact_n, 0.0))
        set_(self, "impact_width_s", check_float("impact_width_s", self.impact_width_s, 0.0, low_open=True))
        acc_f = _check_float_tuple("accessory_hz", self.accessory_hz, 0.0)
        acc_a = _check_float_tuple("accessory_n", self.accessory_n, 0.0)
        if any(not f > 0.0 for f in acc_f):
            raise ValueError(f"accessory_hz must hold frequencies > 0 Hz, got {self.accessory_hz!r}")
        if len(acc_f) != len(acc_a):
            raise ValueError(
                f"accessory_n must hold one amplitude per accessory_hz frequency ({len(acc_f)}), "
                f"got {self.accessory_n!r}"
            )
        set_(self, "accessory_hz", acc_f)
        set_(self, "accessory_n", acc_a)
        set_(self, "seed", _check_seed("seed", self.seed))

    @property
    def harmonics(self) -> int:
        """Number K of mesh harmonics."""
        return len(self.harmonic_amplitudes_n)


@dataclass(frozen=True, kw_only=True)
class GearMeshBlock:
    """One block of generator output.

    Attributes
    ----------
    force_n : ndarray, shape (n,)
        Mesh force, N.
    shaft_angle_rad : ndarray, shape (n,)
        Unwrapped shaft angle θ, rad (0 at the first sample after construction or reset).
    shaft_hz : ndarray, shape (n,)
        Shaft speed acting from each sample to the next, rev/s.
    """

    force_n: np.ndarray
    shaft_angle_rad: np.ndarray
    shaft_hz: np.ndarray


@dataclass(frozen=True, kw_only=True)
class ToneLine:
    """One spectral line of the mesh force at constant speed.

    Attributes
    ----------
    label : str
        ``"1xGM"`` for mesh harmonics, ``"1xGM-2xS"`` for sidebands (harmonic k, shaft order p).
    freq_hz : float
        Line frequency, Hz.
    kind : {"harmonic", "sideband", "accessory"}
    amplitude_n : float
        Force amplitude of the line (N, including the live amplitude scale); NaN when unknown.
    """

    label: str
    freq_hz: float
    kind: str
    amplitude_n: float = field(default=float("nan"))


class GearMeshGenerator:
    """Streaming, seeded gear-mesh force generator.

    Parameters
    ----------
    spec : GearMeshSpec
    speed : SpeedProfile
    fs_hz : float
        Sample rate, Hz; must exceed twice the highest mesh harmonic K Z f at the profile's highest
        deterministic speed.

    Notes
    -----
    ``next(n)`` continues from the previous call; ``reset()`` returns to the state right after construction
    (time, angle, random streams and the live controls).  Live controls: :meth:`set_shaft_hz`,
    :meth:`set_amplitude_scale`, :meth:`set_sidebands`; each takes effect from the next generated sample.

    Each call costs about 0.1 ms of fixed Python/numpy overhead plus about 0.2 µs per sample, so ask for
    blocks (a control frame or more), not single samples.  The angle is a running sum in revolutions, never
    wrapped; its rounding acts as a relative speed error of order 1e-9 (about 1e-4 rev after 1e5 revolutions,
    42 minutes at 40 Hz).  Force and tachometer share that angle, so they stay exactly locked to each other.
    """

    def __init__(self, spec: GearMeshSpec, speed: SpeedProfile, fs_hz: float) -> None:
        if not isinstance(spec, GearMeshSpec):
            raise ValueError(f"spec must be a GearMeshSpec, got {type(spec).__name__}")
        if not isinstance(speed, SpeedProfile):
            raise ValueError(f"speed must be a SpeedProfile, got {type(speed).__name__}")
        self.spec = spec
        self.speed = speed
        self.fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
        self._check_nyquist("fs_hz", speed.max_nominal_hz)
        if spec.impact_n > 0.0 and spec.impact_width_s < 2.0 / self.fs_hz:
            raise ValueError(
                f"impact_width_s must be >= 2/fs_hz = {2.0 / self.fs_hz:g} s when impact_n > 0, "
                f"got {spec.impact_width_s:g}"
            )
        high = [f for f in spec.accessory_hz if not f < self.fs_hz / 2.0]
        if high:
            raise ValueError(f"accessory_hz has {high[0]:g} Hz, not under fs_hz / 2 = {self.fs_hz / 2:g} Hz")
        self._amps = np.asarray(spec.harmonic_amplitudes_n, dtype=np.float64)
        self._phases = np.asarray(spec.harmonic_phases_rad, dtype=np.float64)
        if speed.kind == "drift":
            inv = 1.0 / (self.fs_hz * speed.drift_time_s)
            self._drift_a = math.exp(-inv)
            self._drift_b = speed.drift_rel_rms * math.sqrt(-math.expm1(-2.0 * inv))
        self.reset()

    # ------------------------------------------------------------------ state and live controls
    def reset(self) -> None:
        """Restart at sample 0 with the construction-time state (angle, random streams, live controls)."""
        self._index = 0  # absolute index of the next sample
        self._turns = 0.0  # shaft angle of the next sample, revolutions
        self._drift_x = 0.0  # drift state ln(f / f0) of the next sample
        self._pending: list[tuple[int, float]] = []  # impact onsets (interval index j, fraction) still ringing
        self._base_hz = self.speed.shaft_hz
        self._scale = 1.0
        self._sidebands = True
        self._noise_rng = _rng(self.spec.seed, 1)
        self._drift_rng = _rng(self.speed.seed, 2)
        # the accessory lines' phases: their own stream, so that adding them leaves every other draw alone
        self._acc_phases = _rng(self.spec.seed, 3).uniform(0.0, 2.0 * np.pi, len(self.spec.accessory_hz))

    @property
    def sample_index(self) -> int:
        """Number of samples generated since construction or the last reset."""
        return self._index

    @property
    def shaft_hz(self) -> float:
        """Current nominal shaft speed (rev/s): the constant speed, or the drift's f0, or the ramp start."""
        return self._base_hz

    @property
    def mesh_hz(self) -> float:
        """Current nominal mesh frequency Z × :attr:`shaft_hz`, Hz."""
        return self.spec.teeth * self._base_hz

    @property
    def amplitude_scale(self) -> float:
        return self._scale

    @property
    def sidebands_enabled(self) -> bool:
        return self._sidebands

    def set_shaft_hz(self, hz: float) -> None:
        """Set the shaft speed (rev/s, > 0) from the next sample on; the angle stays continuous.

        For ``kind="constant"`` this is the speed; for ``kind="drift"`` it is f0 (the drift continues).  A
        ramp is a fixed function of time and raises ValueError.
        """
        if self.speed.kind == "ramp":
            raise ValueError("set_shaft_hz needs a 'constant' or 'drift' speed profile, got kind='ramp'")
        hz = check_float("shaft_hz", hz, 0.0, low_open=True)
        self._check_nyquist("shaft_hz", hz, value=hz)
        self._base_hz = hz

    def set_amplitude_scale(self, scale: float) -> None:
        """Multiply the whole force (harmonics, sidebands, noise, impacts) by ``scale`` (>= 0) from now on."""
        self._scale = check_float("amplitude_scale", scale, 0.0)

    def set_sidebands(self, enabled: bool) -> None:
        """Switch the AM/FM modulation on (True) or off (False: pure mesh harmonics)."""
        if not isinstance(enabled, (bool, np.bool_)):
            raise ValueError(f"enabled must be True or False, got {enabled!r}")
        self._sidebands = bool(enabled)

    def _check_nyquist(self, name: str, shaft_hz: float, value: float | None = None) -> None:
        top = self.spec.harmonics * self.spec.teeth * shaft_hz
        if self.fs_hz <= 2.0 * top:
            if value is None:
                raise ValueError(
                    f"fs_hz must be > {2.0 * top:g} (twice the highest mesh harmonic {self.spec.harmonics} x "
                    f"{self.spec.teeth} teeth x {shaft_hz:g} Hz), got {self.fs_hz:g}"
                )
            limit = self.fs_hz / (2.0 * self.spec.harmonics * self.spec.teeth)
            raise ValueError(f"{name} must be < {limit:g} (mesh harmonics below fs_hz/2), got {value:g}")

    # ------------------------------------------------------------------ generation
    def _speeds(self, n: int) -> np.ndarray:
        sp = self.speed
        if sp.kind == "constant":
            return np.full(n, self._base_hz)
        if sp.kind == "ramp":
            t = np.arange(self._index, self._index + n, dtype=np.float64) / self.fs_hz
            frac = np.clip((t - sp.ramp_start_s) / sp.ramp_duration_s, 0.0, 1.0)
            return sp.shaft_hz + (float(sp.end_shaft_hz) - sp.shaft_hz) * frac
        w = self._drift_rng.standard_normal(n)
        a = self._drift_a
        y, _ = lfilter([self._drift_b], [1.0, -a], w, zi=np.array([a * self._drift_x]))
        x = np.empty(n)
        x[0] = self._drift_x
        x[1:] = y[:-1]
        self._drift_x = float(y[-1])
        return self._base_hz * np.exp(x)

    def _impacts(self, turns_ext: np.ndarray, n: int) -> np.ndarray | None:
        spec = self.spec
        if spec.impact_n <= 0.0:
            return None
        i0 = self._index
        width = spec.impact_width_s * self.fs_hz  # pulse width in samples
        lo, hi = turns_ext[:-1], turns_ext[1:]
        cross = np.nonzero(np.ceil(hi) > np.ceil(lo))[0]  # a whole turn m with lo <= m < hi
        onsets = list(self._pending)
        for j in cross:
            m = math.ceil(lo[j])
            onsets.append((i0 + int(j), float((m - lo[j]) / (hi[j] - lo[j]))))
        out = np.zeros(n)
        pending = []
        for j, frac in onsets:
            k_lo = max(j + 1, i0)
            k_hi = min(j + math.ceil(frac + width), i0 + n)  # last k with k - j - frac < width, + 1
            if k_hi > k_lo:
                tau = (np.arange(k_lo, k_hi, dtype=np.float64) - j - frac) / width
                out[k_lo - i0 : k_hi - i0] += spec.impact_n * np.sin(np.pi * tau)
            if j + frac + width > i0 + n:
                pending.append((j, frac))
        self._pending = pending
        return out

    def next(self, n: int) -> GearMeshBlock:
        """Generate the next ``n`` samples (n >= 0).

        Returns
        -------
        GearMeshBlock
            ``force_n`` (n,) N, ``shaft_angle_rad`` (n,) rad, ``shaft_hz`` (n,) rev/s.
        """
        n = check_int("n", n, low=0)
        if n == 0:
            empty = np.zeros(0)
            return GearMeshBlock(force_n=empty, shaft_angle_rad=empty.copy(), shaft_hz=empty.copy())
        spec = self.spec
        f = self._speeds(n)
        steps = np.empty(n + 1)
        steps[0] = self._turns
        steps[1:] = f / self.fs_hz
        turns_ext = np.cumsum(steps)  # sequential: turns_ext[i+1] = turns_ext[i] + f[i] / fs
        theta = _TWO_PI * turns_ext[:n]

        env = pm = None
        if self._sidebands:
            for order, m in enumerate(spec.am_depth, 1):
                if m != 0.0:
                    term = m * np.cos(order * theta)
                    env = 1.0 + term if env is None else env + term
            for order, beta in enumerate(spec.fm_index_rad, 1):
                if beta != 0.0:
                    term = beta * np.sin(order * theta)
                    pm = term if pm is None else pm + term
        force = np.zeros(n)
        for k, (amp, phase) in enumerate(zip(self._amps, self._phases, strict=True), 1):
            if amp == 0.0:
                continue
            arg = float(k * spec.teeth) * theta
            if pm is not None:
                arg = arg + pm
            term = amp * np.sin(arg + phase)
            if env is not None:
                term = term * env
            force += term
        impacts = self._impacts(turns_ext, n)
        if impacts is not None:
            force += impacts
        if spec.noise_rms_n > 0.0:
            force += spec.noise_rms_n * self._noise_rng.standard_normal(n)
        if spec.accessory_hz:
            t = np.arange(self._index, self._index + n, dtype=np.float64) / self.fs_hz
            for f_acc, a, ph in zip(spec.accessory_hz, spec.accessory_n, self._acc_phases, strict=True):
                force += a * np.sin(2.0 * np.pi * f_acc * t + ph)
        if self._scale != 1.0:
            force *= self._scale

        self._turns = float(turns_ext[n])
        self._index += n
        return GearMeshBlock(force_n=force, shaft_angle_rad=theta, shaft_hz=f)

    # ------------------------------------------------------------------ spectrum
    def _envelope_coefficients(self) -> np.ndarray:
        """Fourier coefficients c_p of g(θ) = E exp(iP) over one revolution, shape (M,), index p mod M."""
        spec = self.spec
        am = spec.am_depth if self._sidebands else ()
        fm = spec.fm_index_rad if self._sidebands else ()
        band = max((o for o, m in enumerate(am, 1) if m), default=0)
        band += sum(o * (math.ceil(b) + 2) for o, b in enumerate(fm, 1) if b)
        size = 256
        while size < 16 * (band + 1):
            size *= 2
        theta = _TWO_PI * np.arange(size) / size
        env = np.ones(size)
        phase = np.zeros(size)
        for o, m in enumerate(am, 1):
            env += m * np.cos(o * theta)
        for o, b in enumerate(fm, 1):
            phase += b * np.sin(o * theta)
        return np.fft.fft(env * np.exp(1j * phase)) / size

    def accessory_lines(self) -> list[ToneLine]:
        """The accessory lines (fixed frequencies, no shaft order): ``"acc1"``, ``"acc2"``, ... in the order of
        ``spec.accessory_hz``, kind ``"accessory"``, amplitudes with the live amplitude scale."""
        spec = self.spec
        return [
            ToneLine(label=f"acc{j + 1}", freq_hz=f, kind="accessory", amplitude_n=a * self._scale)
            for j, (f, a) in enumerate(zip(spec.accessory_hz, spec.accessory_n, strict=True))
        ]

    def lines(self, shaft_hz: float | None = None, max_sideband_order: int | None = None) -> list[ToneLine]:
        """Spectral lines of the mesh force at a constant shaft speed, sorted by frequency.

        Parameters
        ----------
        shaft_hz : float, optional
            Shaft speed (rev/s, > 0); default the current nominal speed :attr:`shaft_hz` (the profile's
            start speed unless :meth:`set_shaft_hz` was called).
        max_sideband_order : int, optional
            Sidebands k f_m ± p f for p = 1..max_sideband_order (>= 0).  Default: the modulation orders
            present, i.e. the largest p whose coefficient |c_p| is at least 1e-3 of the largest (exactly the
            AM orders for pure AM; the significant Bessel sidebands for FM); 0 when sidebands are off.

        Returns
        -------
        list of ToneLine
            Harmonics of nonzero amplitude ``"kxGM"`` and their sidebands ``"kxGM±pxS"``; lines at
            frequencies <= 0 are skipped, and a frequency reached twice keeps one line (a harmonic before a
            sideband, else the lower sideband order, else the lower harmonic) whose amplitude is the sum of
            all contributions there.  Noise and impacts are not listed.
        """
        f = self._base_hz if shaft_hz is None else check_float("shaft_hz", shaft_hz, 0.0, low_open=True)
        spec = self.spec
        c = self._envelope_coefficients()
        size = c.size
        mag = np.abs(c)
        if max_sideband_order is None:
            big = np.nonzero(mag >= 1e-3 * mag.max())[0]
            orders = np.where(big < size // 2, big, big - size)
            max_p = int(np.max(np.abs(orders))) if self._sidebands else 0
        else:
            max_p = check_int("max_sideband_order", max_sideband_order, low=0)

        def coef(p: int) -> complex:
            return complex(c[p % size]) if abs(p) < size // 2 else 0.0j

        def big_c(q: int) -> complex:  # C_q = Σ_k a_k exp(iφ_k) c_{q - kZ}
            return sum(
                (
                    a * np.exp(1j * ph) * coef(q - k * spec.teeth)
                    for k, (a, ph) in enumerate(zip(self._amps, self._phases, strict=True), 1)
                    if a
                ),
                0.0j,
            )

        cand: dict[int, tuple[tuple[int, int, int], str, str]] = {}
        for k, a in enumerate(self._amps, 1):
            if a == 0.0:
                continue
            for p in range(-max_p, max_p + 1):
                q = k * spec.teeth + p
                if q <= 0:
                    continue
                if p == 0:
                    key, label, kind = (0, 0, k), f"{k}xGM", "harmonic"
                else:
                    key, label, kind = (1, abs(p), k), f"{k}xGM{'+' if p > 0 else '-'}{abs(p)}xS", "sideband"
                if q not in cand or key < cand[q][0]:
                    cand[q] = (key, label, kind)
        out = []
        for q in sorted(cand):
            amp = abs(big_c(q) - np.conj(big_c(-q))) * self._scale
            _, label, kind = cand[q]
            out.append(ToneLine(label=label, freq_hz=q * f, kind=kind, amplitude_n=float(amp)))
        return out


def mesh_orders(teeth: int, harmonics: Sequence[int] = (1,)) -> tuple[int, ...]:
    """Shaft orders k × teeth of the mesh harmonics k in ``harmonics`` (each int >= 1)."""
    teeth = check_int("teeth", teeth, 1)
    if isinstance(harmonics, (str, bytes)) or not isinstance(harmonics, Sequence) or not harmonics:
        raise ValueError(f"harmonics must be a non-empty sequence of integers >= 1, got {harmonics!r}")
    return tuple(check_int(f"harmonics[{i}]", k, 1) * teeth for i, k in enumerate(harmonics))


class Tachometer:
    """Reference signals phase-locked to the shaft.

    Parameters
    ----------
    orders : sequence of float
        Shaft orders o (multiples of the shaft speed, > 0); mesh harmonic k is order k × teeth
        (:func:`mesh_orders`).
    quadrature : bool
        Also give cos(o θ) beside sin(o θ).

    Notes
    -----
    ``reference(θ)`` has columns ``[sin(o1 θ), cos(o1 θ), sin(o2 θ), ...]`` (cosines only with quadrature).
    At order Z the sine is exactly the phase of a mesh harmonic sin(Z θ + φ) with φ = 0 (same θ, same
    arithmetic).
    """

    def __init__(self, orders: Sequence[float], quadrature: bool = True) -> None:
        if isinstance(orders, (str, bytes)) or not isinstance(orders, (Sequence, np.ndarray)) or len(orders) == 0:
            raise ValueError(f"orders must be a non-empty sequence of numbers > 0, got {orders!r}")
        self.orders = tuple(check_float(f"orders[{i}]", o, 0.0, low_open=True) for i, o in enumerate(orders))
        if not isinstance(quadrature, (bool, np.bool_)):
            raise ValueError(f"quadrature must be True or False, got {quadrature!r}")
        self.quadrature = bool(quadrature)
        names = []
        for o in self.orders:
            names.append(f"sin {o:g}xS")
            if self.quadrature:
                names.append(f"cos {o:g}xS")
        self.labels = tuple(names)

    @property
    def n_ref(self) -> int:
        """Number R of reference channels."""
        return len(self.labels)

    def pairs(self) -> list[tuple[float, int, int]]:
        """(order, column of its sine, column of its cosine) of every reference pair; none without quadrature."""
        if not self.quadrature:
            return []
        return [(o, 2 * i, 2 * i + 1) for i, o in enumerate(self.orders)]

    def reference(self, shaft_angle_rad: np.ndarray) -> np.ndarray:
        """Reference signals, shape (n, R), from the shaft angle (n,) in rad."""
        theta = check_array("shaft_angle_rad", shaft_angle_rad, ndim=1)
        out = np.empty((theta.size, self.n_ref))
        col = 0
        for o in self.orders:
            arg = o * theta
            out[:, col] = np.sin(arg)
            col += 1
            if self.quadrature:
                out[:, col] = np.cos(arg)
                col += 1
        return out
