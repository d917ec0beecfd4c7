"""Reproduction of the paper's RESULTS section at signal level (``mslms paper``).

Setting (DESIGN.md section 5; the paper's silent choices are the fields of :class:`PaperConfig`):
the desired signal d is a test signal (three tones, AM or FM) through the disturbance plant, a
second-order low-pass with wn = 800 Hz and zeta = 0.1; a 2-tap adaptive FIR driven by a single reference
sine gives the drive y, which reaches the error point through a control path S: e = d + S y.

The paper does not say whether its simulations had a control path.  A realistic minimum is chosen: one
sample of computation delay and a first-order amplifier lag (5 kHz at 20 kHz sampling), 29 degrees of
phase at 1 kHz, so that plain LMS is still stable as in the paper.  MPSMC is designed on this path
(exact ARX model); the robustness check runs MPSM-LMS, designed on the nominal plant, on two plants whose
disturbance dynamics and actuator path both differ from the design.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np
from scipy import signal as sps

from .control import ControlPath, make_controller, run_signal
from .control.validation import check_float, check_int
from .signals import PAPER_CASES, paper_case
from .signals.plants import first_order_lag_delay, second_order_plant


@dataclass(frozen=True, kw_only=True)
class PlantVariant:
    """A true plant: disturbance dynamics and actuator path."""

    label: str
    wn_hz: float
    zeta: float
    path_bandwidth_hz: float
    path_gain: float


@dataclass(frozen=True, kw_only=True)
class PaperConfig:
    """Every choice of the reproduction (units in the names)."""

    fs_hz: float = 20000.0  # sample rate: 13x the highest line (1.62 kHz), the testbed's physics rate
    duration_s: float = 0.5  # 10 000 samples: LMS at mu = 0.01 settles in a few hundred
    wn_hz: float = 800.0  # paper
    zeta: float = 0.1  # paper
    taps: int = 2  # paper
    mu: float = 0.01  # one step size for every LMS-family update (unit-amplitude reference)
    alpha: float = 2.0  # s = 2 e_k + e_{k-1}: s = 0 means e decays by half per sample
    gain: float = 0.5  # sliding-mode magnitude M, ~ 1/4 of the tone case's d amplitude
    epsilon: float = 0.5  # boundary layer in error units, the size of M
    horizon: int = 10  # MPSMC horizon N (0.5 ms)
    lam: float = 0.03  # MPSMC λ relative to trace(HᵀH)/N: 0.01 is better nominally but unstable off-design
    path_bandwidth_hz: float = 5000.0  # amplifier bandwidth of the control path
    path_delay_samples: int = 1  # computation delay
    am_depth: float = 0.8
    fm_index: float = 2.0
    algorithms: tuple[str, ...] = ("lms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms")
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
        check_float("path_bandwidth_hz", self.path_bandwidth_hz, 0.0, low_open=True)
        check_int("path_delay_samples", self.path_delay_samples, low=0)
        if int(self.duration_s * self.fs_hz) < 200:
            raise ValueError(f"duration_s={self.duration_s:g} gives under 200 samples at fs_hz={self.fs_hz:g}")

    def overridden(self, **changes) -> PaperConfig:
        """Copy with ``changes`` (validated); unknown names raise naming the valid ones."""
        valid = [f.name for f in fields(self) if f.name not in ("algorithms", "robustness")]
        for k in changes:
            if k not in valid:
                raise ValueError(f"unknown paper parameter {k!r}; valid: {', '.join(valid)}")
        kw = asdict(self) | changes
        kw["robustness"] = self.robustness
        kw["algorithms"] = self.algorithms
        return PaperConfig(**kw)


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


def _path(cfg: PaperConfig, bandwidth_hz: float, gain: float) -> ControlPath:
    b, a = first_order_lag_delay(bandwidth_hz, cfg.path_delay_samples, cfg.fs_hz, gain)
    return ControlPath.from_tf(b, a)


def _controller_kwargs(cfg: PaperConfig, algo: str, model: ControlPath) -> dict:
    kw: dict = {"path": model}
    if algo in ("lms", "fxlms", "nlms", "sm-lms1", "sm-lms2", "mpsm-lms"):
        kw |= dict(taps=cfg.taps, mu=cfg.mu if algo != "nlms" else 0.5)
    if algo in ("sm-lms1", "sm-lms2", "mpsmc", "mpsm-lms"):
        kw["alpha"] = cfg.alpha
    if algo == "sm-lms2":
        kw |= dict(gain=cfg.gain, epsilon=cfg.epsilon)
    if algo in ("mpsmc", "mpsm-lms"):
        kw |= dict(horizon=cfg.horizon, lam=cfg.lam)
    if algo == "lms":
        kw.pop("path")  # plain LMS knows nothing of the path
    return kw


def run_case(cfg: PaperConfig, case: str, algo: str, plant: PlantVariant | None = None) -> CaseRun:
    """Run ``algo`` on ``case``; the controller is always designed on the nominal plant of ``cfg``."""
    n = round(cfg.duration_s * cfg.fs_hz)
    x, u = paper_case(case, n, cfg.fs_hz, cfg.am_depth, cfg.fm_index)
    wn, zeta = (cfg.wn_hz, cfg.zeta) if plant is None else (plant.wn_hz, plant.zeta)
    b, a = second_order_plant(wn, zeta, cfg.fs_hz)
    d = sps.lfilter(b, a, x)
    model = _path(cfg, cfg.path_bandwidth_hz, 1.0)
    true = model if plant is None else _path(cfg, plant.path_bandwidth_hz, plant.path_gain)
    ctrl = make_controller(algo, **_controller_kwargs(cfg, algo, model))
    res = run_signal(ctrl, u, d, path=true, record_every=max(1, n // 500))
    why = None if res.divergence is None else f"{res.divergence.reason} at sample {res.divergence.index}"
    return CaseRun(d=d, e=res.e[:, 0], y=res.y[:, 0], diverged=res.diverged, divergence_reason=why)


@dataclass
class PaperResult:
    config: PaperConfig
    runs: dict[str, dict[str, CaseRun]]  # case -> algo -> run
    robustness: dict[str, dict[str, CaseRun]]  # plant label -> case -> run

    def summary(self) -> dict:
        cfg = self.config
        entry = lambda r: {"rms_error_db": round(r.rms_error_db(), 3), "diverged": r.diverged}  # noqa: E731
        return {
            "fs_hz": cfg.fs_hz,
            "cases": {c: {a: entry(r) for a, r in algos.items()} for c, algos in self.runs.items()},
            "robustness": {
                p: {c: {"mpsm-lms": entry(r)} for c, r in cases.items()} for p, cases in self.robustness.items()
            },
            "parameters": {k: v for k, v in asdict(cfg).items() if k != "robustness"}
            | {"robustness_plants": [asdict(p) for p in cfg.robustness]},
        }

    def table(self) -> str:
        algos = self.config.algorithms
        lines = ["RMS estimation error, dB re. the desired signal (second half of each run)", ""]
        lines.append(f"{'case':<8}" + "".join(f"{a:>11}" for a in algos))
        for c, runs in self.runs.items():
            cells = "".join(f"{_cell(runs[a]):>11}" for a in algos)
            lines.append(f"{c:<8}{cells}")
        lines += ["", "Robustness: MPSM-LMS designed on the nominal plant, run on other plants", ""]
        lines.append(f"{'plant':<48}" + "".join(f"{c:>9}" for c in PAPER_CASES))
        nominal = "".join(f"{_cell(self.runs[c]['mpsm-lms']):>9}" for c in PAPER_CASES)
        lines.append(f"{'nominal (design plant)':<48}{nominal}")
        for p, cases in self.robustness.items():
            lines.append(f"{p:<48}" + "".join(f"{_cell(cases[c]):>9}" for c in PAPER_CASES))
        return "\n".join(lines)


def _cell(r: CaseRun) -> str:
    return "DIVERGED" if r.diverged else f"{r.rms_error_db():.2f}"


def reproduce(cfg: PaperConfig) -> PaperResult:
    """All cases x algorithms, and MPSM-LMS on the robustness plants."""
    runs = {c: {a: run_case(cfg, c, a) for a in cfg.algorithms} for c in PAPER_CASES}
    robust = {p.label: {c: run_case(cfg, c, "mpsm-lms", p) for c in PAPER_CASES} for p in cfg.robustness}
    return PaperResult(config=cfg, runs=runs, robustness=robust)
