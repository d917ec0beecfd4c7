"""Reproduction of the paper's RESULTS section at signal level (``mslms paper``).

Setting (the paper's silent choices are the fields of :class:`PaperConfig`): the desired signal d is a
test signal (three tones, AM or FM) through the disturbance plant, a second-order low-pass with
wn = 800 Hz and zeta = 0.1; a 2-tap adaptive FIR driven by a single reference sine gives the drive y,
which reaches the error point through a control path S: e = d + S y.

Two timings are run.

*Paper setting* (the default): the paper's own one-step model, eq. 16, E_{k+1} = A E_k + B U_k + d_k.
In the library's streaming contract (drive y_t, then e_t = d_t + S y_t, then adapt on e_t) that is a
path with direct feedthrough, S = 1: the drive computed from the errors up to e_{t-1} acts on e_t, one
step after the last error it saw.  ``path_delay_samples`` counts samples of delay beyond that step and
``path_bandwidth_hz`` an amplifier lag; both are off (0).

*Realistic latency*: the same configuration with one sample of computation delay and a first-order
amplifier lag (5 kHz at 20 kHz sampling, 29 degrees of phase at 1 kHz), the ``latency_*`` fields.  MPSMC
then acts on a disturbance estimate two samples old, which eq. 26 holds constant over the horizon.

MPSMC is designed on each setting's nominal path (exact ARX model); the robustness check runs MPSM-LMS,
designed on the nominal plant, on plants whose disturbance dynamics and actuator path both differ from
the design.  ``mpsm-lms-ar`` (beyond the paper) is MPSM-LMS with an online AR predictor of the lumped
disturbance over the horizon in place of eq. 26's hold.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
from scipy import signal as sps

from ..control import ControlPath, controller_needs, get_controller, make_controller, run_signal
from ..core.validation import check_float, check_int, thread_count
from ..signals import PAPER_CASES, paper_case
from ..signals.plants import first_order_lag_delay, second_order_plant

#: Algorithm columns that are not in the paper (marked as such in the table).
BEYOND_PAPER = ("mpsm-lms-ar",)


def _check_bandwidth(name: str, value) -> float:
    """An amplifier bandwidth in Hz, or 0 for no amplifier (JSON and TOML have no infinity)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number >= 0 Hz (0 = no amplifier lag), got {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0 Hz (0 = no amplifier lag), got {value:g}")
    return value


@dataclass(frozen=True, kw_only=True)
class PlantVariant:
    """A true plant: disturbance dynamics and actuator path (``path_bandwidth_hz = 0``: no amplifier)."""

    label: str
    wn_hz: float
    zeta: float
    path_bandwidth_hz: float
    path_gain: float

    def __post_init__(self):
        _check_bandwidth("path_bandwidth_hz", self.path_bandwidth_hz)
        check_float("path_gain", self.path_gain, 0.0, low_open=True)


@dataclass(frozen=True, kw_only=True)
class PaperConfig:
    """Every choice of the reproduction (units in the names).

    The fields describe the paper setting; the realistic-latency setting (:meth:`realistic`) is the same
    configuration with ``path_delay_samples``, ``path_bandwidth_hz`` and ``lam`` replaced by the
    ``latency_*`` fields, so every other override applies to both.
    """

    fs_hz: float = 20000.0  # sample rate: 13x the highest line (1.62 kHz), the testbed's physics rate
    duration_s: float = 0.5  # 10 000 samples: LMS at mu = 0.01 settles in a few hundred
    wn_hz: float = 800.0  # paper
    zeta: float = 0.1  # paper
    taps: int = 2  # paper
    mu: float = 0.01  # one step size for every LMS-family update; LMS reaches the Wiener bound on the tones
    alpha: float = 2.0  # s = 2 e_k + e_{k-1}: s = 0 means e decays by half per sample
    gain: float = 0.5  # sliding-mode magnitude M, ~ 1/4 of the tone case's d amplitude
    epsilon: float = 0.5  # boundary layer in error units, the size of M
    horizon: int = 10  # MPSMC horizon N (0.5 ms)
    lam: float = 0.001  # MPSMC λ relative to trace(HᵀH)/N: one-step path, within 0.2 dB of λ = 0
    path_bandwidth_hz: float = 0.0  # amplifier bandwidth of the control path; 0 = none (eq. 16)
    path_delay_samples: int = 0  # computation delay beyond eq. 16's one step
    latency_bandwidth_hz: float = 5000.0  # realistic setting: amplifier bandwidth
    latency_delay_samples: int = 1  # realistic setting: one sample of computation delay
    latency_lam: float = 0.03  # realistic setting: λ; 0.01 is better nominally but unstable off-design
    predictor_order: int = 12  # mpsm-lms-ar: AR order of the disturbance predictor (2 per spectral line)
    predictor_mu: float = 0.1  # mpsm-lms-ar: NLMS step; 0.3 diverges on the softer plant, 0.1 is robust
    am_depth: float = 0.8
    fm_index: float = 2.0
    algorithms: tuple[str, ...] = ("lms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms", "mpsm-lms-ar")
    robustness: tuple[PlantVariant, ...] = field(
        default_factory=lambda: (
            PlantVariant(
                label="softer: wn=640Hz zeta=0.05, path 2.5kHz x0.8",
                wn_hz=640.0,
                zeta=0.05,
                path_bandwidth_hz=2500.0,
                path_gain=0.8,
            ),
            PlantVariant(
                label="stiffer: wn=960Hz zeta=0.2, path 10kHz x1.25",
                wn_hz=960.0,
                zeta=0.2,
                path_bandwidth_hz=10000.0,
                path_gain=1.25,
            ),
        )
    )

    def __post_init__(self):
        check_float("fs_hz", self.fs_hz, 4000.0)
        check_float("duration_s", self.duration_s, 0.0, low_open=True)
        check_float("wn_hz", self.wn_hz, 0.0, self.fs_hz / 2, low_open=True, high_open=True)
        check_float("zeta", self.zeta, 0.0, low_open=True)
        _check_bandwidth("path_bandwidth_hz", self.path_bandwidth_hz)
        _check_bandwidth("latency_bandwidth_hz", self.latency_bandwidth_hz)
        check_int("path_delay_samples", self.path_delay_samples, low=0)
        check_int("latency_delay_samples", self.latency_delay_samples, low=0)
        check_float("latency_lam", self.latency_lam, 0.0)
        # the controllers' own range checks, before any run (same names and ranges as `mslms list`)
        get_controller("mpsm-lms").Params(
            taps=self.taps,
            mu=self.mu,
            alpha=self.alpha,
            horizon=self.horizon,
            lam=self.lam,
            predictor_order=self.predictor_order,
            predictor_mu=self.predictor_mu,
        )
        if int(self.duration_s * self.fs_hz) < 200:
            raise ValueError(f"duration_s={self.duration_s:g} gives under 200 samples at fs_hz={self.fs_hz:g}")

    def overridden(self, **changes) -> PaperConfig:
        """Copy with ``changes`` (validated); unknown names raise naming the valid ones."""
        valid = [f.name for f in fields(self) if f.name not in ("algorithms", "robustness")]
        for k in changes:
            if k not in valid:
                raise ValueError(f"unknown paper parameter {k!r}; valid: {', '.join(valid)}")
        return replace(self, **changes)

    def realistic(self) -> PaperConfig:
        """The realistic-latency setting: this configuration with the ``latency_*`` path and λ."""
        return replace(
            self,
            path_delay_samples=self.latency_delay_samples,
            path_bandwidth_hz=self.latency_bandwidth_hz,
            lam=self.latency_lam,
        )

    def describe_path(self) -> str:
        """One line on this configuration's nominal control path."""
        if self.path_delay_samples == 0 and self.path_bandwidth_hz == 0.0:
            return "one-step path of eq. 16 (no computation delay, no amplifier)"
        amp = "no amplifier" if self.path_bandwidth_hz == 0.0 else f"{self.path_bandwidth_hz:g} Hz amplifier lag"
        return f"{self.path_delay_samples} sample(s) of computation delay beyond eq. 16's step, {amp}"


@dataclass(frozen=True)
class CaseRun:
    """One algorithm on one case: desired d, error e, drive y (all (n,)) and the divergence."""

    d: np.ndarray
    e: np.ndarray
    y: np.ndarray
    diverged: bool
    divergence_reason: str | None

    @property
    def output(self) -> np.ndarray:
        """The path output in the paper's sign, y* = -S y = d - e (overlays d when control works)."""
        return self.d - self.e

    def rms_error_db(self) -> float:
        """20 log10(rms(e) / rms(d)) over the second half of the run."""
        h = self.d.size // 2
        return float(20.0 * np.log10(np.sqrt(np.mean(self.e[h:] ** 2)) / np.sqrt(np.mean(self.d[h:] ** 2))))


def control_path(cfg: PaperConfig, bandwidth_hz: float | None = None, gain: float = 1.0) -> ControlPath:
    """The control path of ``cfg`` (its own bandwidth unless ``bandwidth_hz`` is given; 0 = no amplifier).

    With ``path_delay_samples = 0`` the path has direct feedthrough: a drive acts on the error of the
    same sample, the one step of eq. 16 in the streaming contract of :func:`mslms.control.run_signal`.
    """
    bw = cfg.path_bandwidth_hz if bandwidth_hz is None else bandwidth_hz
    b, a = first_order_lag_delay(math.inf if bw == 0.0 else bw, cfg.path_delay_samples, cfg.fs_hz, gain)
    return ControlPath.from_tf(b, a)


#: table columns that are a registered controller with extra settings (beyond the paper)
_VARIANTS = {"mpsm-lms-ar": ("mpsm-lms", ("predictor",))}


def _controller(cfg: PaperConfig, algo: str, model: ControlPath):
    """Build ``algo`` (a column name) designed on ``model``: every parameter of the configuration that the
    controller has, and the path model when the registry says it needs one."""
    name, extra = _VARIANTS.get(algo, (algo, ()))
    cls = get_controller(name)
    values = dict(
        taps=cfg.taps, mu=cfg.mu, alpha=cfg.alpha, gain=cfg.gain, epsilon=cfg.epsilon, horizon=cfg.horizon, lam=cfg.lam
    )
    if "predictor" in extra:
        values |= dict(predictor="ar", predictor_order=cfg.predictor_order, predictor_mu=cfg.predictor_mu)
    have = {f.name for f in fields(cls.Params)}
    kw = {k: v for k, v in values.items() if k in have}
    if "path" in controller_needs(cls):
        kw["path"] = model
    return make_controller(name, **kw)


def run_case(cfg: PaperConfig, case: str, algo: str, plant: PlantVariant | None = None) -> CaseRun:
    """Run ``algo`` on ``case``; the controller is always designed on the nominal plant of ``cfg``."""
    n = round(cfg.duration_s * cfg.fs_hz)
    x, u = paper_case(case, n, cfg.fs_hz, cfg.am_depth, cfg.fm_index)
    wn, zeta = (cfg.wn_hz, cfg.zeta) if plant is None else (plant.wn_hz, plant.zeta)
    b, a = second_order_plant(wn, zeta, cfg.fs_hz)
    d = sps.lfilter(b, a, x)
    model = control_path(cfg)
    true = model if plant is None else control_path(cfg, plant.path_bandwidth_hz, plant.path_gain)
    ctrl = _controller(cfg, algo, model)
    res = run_signal(ctrl, u, d, path=true, record_every=max(1, n // 500))
    why = None if res.divergence is None else f"{res.divergence.reason} at sample {res.divergence.index}"
    return CaseRun(d=d, e=res.e[:, 0], y=res.y[:, 0], diverged=res.diverged, divergence_reason=why)


def _robust_algos(cfg: PaperConfig) -> tuple[str, ...]:
    return tuple(a for a in ("mpsm-lms", *BEYOND_PAPER) if a in cfg.algorithms)


def _entry(r: CaseRun) -> dict:
    return {"rms_error_db": round(r.rms_error_db(), 3), "diverged": r.diverged}


def _cell(r: CaseRun) -> str:
    return "DIVERGED" if r.diverged else f"{r.rms_error_db():.2f}"


@dataclass
class PaperResult:
    """One setting's runs; the paper setting carries the realistic-latency one in ``realistic_latency``.

    Attributes
    ----------
    config : PaperConfig
    runs : dict
        case -> algorithm -> :class:`CaseRun`.
    robustness : dict
        plant label -> case -> algorithm -> :class:`CaseRun` (MPSM-LMS and its predictive variant).
    realistic_latency : PaperResult or None
    """

    config: PaperConfig
    runs: dict[str, dict[str, CaseRun]]
    robustness: dict[str, dict[str, dict[str, CaseRun]]]
    realistic_latency: PaperResult | None = None

    def _block(self) -> dict:
        cfg = self.config
        return {
            "cases": {c: {a: _entry(r) for a, r in algos.items()} for c, algos in self.runs.items()},
            "robustness": {
                p: {c: {a: _entry(r) for a, r in algos.items()} for c, algos in cases.items()}
                for p, cases in self.robustness.items()
            },
            "parameters": {k: v for k, v in asdict(cfg).items() if k != "robustness"}
            | {"robustness_plants": [asdict(p) for p in cfg.robustness]},
        }

    def summary(self) -> dict:
        """JSON-ready: ``fs_hz``, ``cases``, ``robustness``, ``parameters`` of this setting, and
        ``realistic_latency`` with the same ``cases`` / ``robustness`` / ``parameters`` schema."""
        out = {"fs_hz": self.config.fs_hz, **self._block()}
        if self.realistic_latency is not None:
            out["realistic_latency"] = self.realistic_latency._block()
        return out

    def _table(self, title: str) -> list[str]:
        cfg = self.config
        algos = cfg.algorithms
        name = lambda a: a + "*" if a in BEYOND_PAPER else a  # noqa: E731
        lines = [title, f"  path: {cfg.describe_path()}; MPSMC λ = {cfg.lam:g}, N = {cfg.horizon}", ""]
        lines.append("RMS estimation error, dB re. the desired signal (second half of each run)")
        lines.append(f"{'case':<8}" + "".join(f"{name(a):>13}" for a in algos))
        for c, runs in self.runs.items():
            lines.append(f"{c:<8}" + "".join(f"{_cell(runs[a]):>13}" for a in algos))
        if any(a in BEYOND_PAPER for a in algos):
            lines.append("* beyond the paper: MPSM-LMS with an AR disturbance predictor instead of eq. 26's hold")
        robust = _robust_algos(cfg)
        if self.robustness and robust:
            lines += ["", "Robustness: designed on the nominal plant, run on other plants"]
            cols = [(c, a) for a in robust for c in PAPER_CASES]
            lines.append(f"{'':<48}" + "".join(f"{name(a):^{13 * len(PAPER_CASES)}}" for a in robust).rstrip())
            lines.append(f"{'plant':<48}" + "".join(f"{c:>13}" for c, _ in cols))
            nominal = "".join(f"{_cell(self.runs[c][a]):>13}" for c, a in cols)
            lines.append(f"{'nominal (design plant)':<48}{nominal}")
            for p, cases in self.robustness.items():
                lines.append(f"{p:<48}" + "".join(f"{_cell(cases[c][a]):>13}" for c, a in cols))
        return lines

    def table(self) -> str:
        """Both settings as text, the paper setting first."""
        lines = self._table("PAPER SETTING")
        if self.realistic_latency is not None:
            lines += ["", "", *self.realistic_latency._table("REALISTIC LATENCY")]
        return "\n".join(lines)


def reproduce_setting(cfg: PaperConfig, workers: int | None = None) -> PaperResult:
    """All cases x algorithms of one setting, and MPSM-LMS (and its variant) on the robustness plants.

    The runs go side by side on ``workers`` threads (default one per core; 1: one after the other): they are
    independent and their block loop is compiled code that releases the GIL, so each gives the bits it gives
    alone."""
    jobs = [(c, a, None) for c in PAPER_CASES for a in cfg.algorithms]
    jobs += [(c, a, p) for p in cfg.robustness for c in PAPER_CASES for a in _robust_algos(cfg)]
    n = thread_count(workers, len(jobs))
    if n == 1:
        out = [run_case(cfg, *job) for job in jobs]
    else:
        with ThreadPoolExecutor(max_workers=n, thread_name_prefix="mslms-paper") as pool:
            out = list(pool.map(lambda job: run_case(cfg, *job), jobs))
    done = {(c, a, None if p is None else p.label): r for (c, a, p), r in zip(jobs, out, strict=True)}
    runs = {c: {a: done[c, a, None] for a in cfg.algorithms} for c in PAPER_CASES}
    robust = {
        p.label: {c: {a: done[c, a, p.label] for a in _robust_algos(cfg)} for c in PAPER_CASES} for p in cfg.robustness
    }
    return PaperResult(config=cfg, runs=runs, robustness=robust)


def reproduce(cfg: PaperConfig, workers: int | None = None) -> PaperResult:
    """The paper setting ``cfg`` with its realistic-latency setting ``cfg.realistic()`` attached."""
    result = reproduce_setting(cfg, workers)
    result.realistic_latency = reproduce_setting(cfg.realistic(), workers)
    return result
