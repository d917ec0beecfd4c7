"""`mslms paper`: the paper's signal-level cases, their JSON and the CLI's error handling."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal as sps

from mslms.cli import main
from mslms.control import make_controller
from mslms.paper.reproduction import PaperConfig, control_path, run_case
from mslms.signals import PAPER_CASES, paper_case, second_order_plant
from mslms.signals.plants import first_order_lag_delay

ALGOS = {"lms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms", "mpsm-lms-ar"}


def test_second_order_plant_matches_closed_form():
    fs, wn, zeta = 20000.0, 800.0, 0.1
    b, a = second_order_plant(wn, zeta, fs)
    f = np.array([0.0, 200.0, 800.0, 1000.0, 1500.0])
    _, h = sps.freqz(b, a, worN=f, fs=fs)
    # continuous |H| = 1/sqrt((1-r²)² + (2 zeta r)²); prewarped Tustin is exact at r = 1 and close below
    r = f / wn
    exact = 1.0 / np.sqrt((1 - r**2) ** 2 + (2 * zeta * r) ** 2)
    np.testing.assert_allclose(abs(h[[0, 2]]), exact[[0, 2]], rtol=1e-9)
    np.testing.assert_allclose(abs(h), exact, rtol=0.05)  # Tustin warps frequencies away from wn


def _line_amplitude(x, f, fs):
    t = np.arange(x.size) / fs
    return 2 * abs(np.mean(x * np.exp(-2j * np.pi * f * t)))


@pytest.mark.parametrize(
    "case, lines, absent",
    [
        ("tones", {850: 1, 1000: 1, 1150: 1}, [120, 1500]),
        ("am", {1500: 1, 1380: 0.4, 1620: 0.4}, [120, 1000]),
        ("fm", {1500: 0.2239, 1380: 0.5767, 1620: 0.5767}, [120]),
    ],  # Bessel J0(2), J1(2)
)
def test_paper_case_spectra(case, lines, absent):
    fs, n = 20000.0, 20000  # 1 s: every line an integer number of periods
    x, u = paper_case(case, n, fs)
    for f, amp in lines.items():
        assert _line_amplitude(x, f, fs) == pytest.approx(amp, abs=2e-3)
    for f in absent:
        assert _line_amplitude(x, f, fs) < 1e-9
    f_ref = 1000 if case == "tones" else 120
    assert _line_amplitude(u, f_ref, fs) == pytest.approx(1.0, abs=1e-9)


def test_path_has_delay_and_unit_dc_gain():
    b, a = first_order_lag_delay(5000.0, 1, 20000.0)
    h = sps.lfilter(b, a, np.r_[1.0, np.zeros(199)])
    assert h[0] == 0.0 and h[1] > 0
    assert h.sum() == pytest.approx(1.0, rel=1e-9)


def test_no_amplifier_path_is_a_pure_gain_and_zero_bandwidth_is_refused():
    b, a = first_order_lag_delay(math.inf, 0, 20000.0, gain=0.8)
    np.testing.assert_array_equal(b, [0.8])
    np.testing.assert_array_equal(a, [1.0])
    with pytest.raises(ValueError, match="bandwidth_hz"):
        first_order_lag_delay(0.0, 1, 20000.0)


def test_default_config_is_the_papers_one_step_model():
    cfg = PaperConfig()
    assert cfg.path_delay_samples == 0 and cfg.path_bandwidth_hz == 0.0
    path = control_path(cfg)
    # e_t = d_t + y_t: the drive computed from the errors up to e_{t-1} acts on e_t, one step later (eq. 16)
    np.testing.assert_array_equal(path.fir, np.ones((1, 1, 1)))
    ctrl = make_controller("mpsm-lms", path=path, horizon=cfg.horizon, lam=cfg.lam)
    A, B = ctrl.design.A, ctrl.design.B
    assert B[0, 0] == 1.0 and not np.any(B[1:])  # U_j reaches e_{j+1} and nothing else
    assert not np.any(A[0])  # e_{j+1} = U_j + d_j: no path dynamics in the error row


def test_realistic_setting_keeps_the_delay_and_the_amplifier():
    cfg = PaperConfig()
    real = cfg.realistic()
    assert (real.path_delay_samples, real.path_bandwidth_hz, real.lam) == (
        cfg.latency_delay_samples,
        cfg.latency_bandwidth_hz,
        cfg.latency_lam,
    )
    assert real.path_delay_samples == 1 and real.path_bandwidth_hz == 5000.0
    h = control_path(real).fir[0, 0]
    assert h[0] == 0.0 and h[1] > 0 and h.sum() == pytest.approx(1.0, rel=1e-5)  # FIR truncated at 1e-12
    assert real.mu == cfg.mu and real.taps == cfg.taps  # every other choice is shared


@pytest.fixture(scope="module")
def short_runs():
    cfg = PaperConfig(duration_s=0.1)
    return {c: {a: run_case(cfg, c, a) for a in ("lms", "mpsm-lms", "mpsm-lms-ar")} for c in PAPER_CASES}


@pytest.mark.parametrize("case", PAPER_CASES)
def test_mpsm_lms_is_6_db_below_lms_in_the_paper_setting(short_runs, case):
    lms, mpsm = short_runs[case]["lms"], short_runs[case]["mpsm-lms"]
    assert not lms.diverged and not mpsm.diverged
    assert mpsm.rms_error_db() <= lms.rms_error_db() - 6.0


@pytest.mark.parametrize("case", PAPER_CASES)
def test_predictive_mpsm_lms_is_20_db_below_lms_in_the_paper_setting(short_runs, case):
    lms, ar = short_runs[case]["lms"], short_runs[case]["mpsm-lms-ar"]
    assert not ar.diverged
    assert ar.rms_error_db() <= lms.rms_error_db() - 20.0
    assert ar.rms_error_db() < short_runs[case]["mpsm-lms"].rms_error_db()


def _check_block(block, n_plants=2):
    assert set(block) >= {"cases", "robustness", "parameters"}
    assert set(block["cases"]) == set(PAPER_CASES)
    for algos in block["cases"].values():
        assert set(algos) == ALGOS
        for v in algos.values():
            assert set(v) == {"rms_error_db", "diverged"}
            assert isinstance(v["rms_error_db"], float) and isinstance(v["diverged"], bool)
    assert len(block["robustness"]) == n_plants
    for cases in block["robustness"].values():
        assert set(cases) == set(PAPER_CASES)
        for c in cases.values():
            assert set(c) == {"mpsm-lms", "mpsm-lms-ar"}
            for v in c.values():
                assert set(v) == {"rms_error_db", "diverged"}
    assert block["parameters"]["taps"] == 2 and block["parameters"]["wn_hz"] == 800.0


def test_paper_quick_writes_documented_json(tmp_path, capsys):
    assert main(["paper", "--quick", "--out", str(tmp_path), "--set", "mu=0.02"]) == 0
    out = capsys.readouterr().out
    assert "PAPER SETTING" in out and "REALISTIC LATENCY" in out and out.index("PAPER") < out.index("REALISTIC")
    assert "mpsm-lms-ar*" in out and "beyond the paper" in out and "Robustness" in out
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["fs_hz"] == 20000.0
    _check_block(s)
    _check_block(s["realistic_latency"])
    p, r = s["parameters"], s["realistic_latency"]["parameters"]
    assert (p["path_delay_samples"], p["path_bandwidth_hz"]) == (0, 0.0)
    assert (r["path_delay_samples"], r["path_bandwidth_hz"], r["lam"]) == (1, 5000.0, p["latency_lam"])
    assert p["mu"] == r["mu"] == 0.02  # --set applies to both settings
    assert s["cases"] != s["realistic_latency"]["cases"]
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "tones_lms_mpsm.png" in pngs and "fm_error.png" in pngs and "robustness.png" in pngs
    assert "realistic_tones_error.png" in pngs and "realistic_robustness.png" in pngs
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


@pytest.mark.parametrize(
    "override, words",
    [
        ("lam=-1", ["lam", "-1", ">= 0"]),
        ("mu=0", ["mu", "0", "> 0"]),
        ("horizon=0", ["horizon", "0", ">= 1"]),
        ("nosuch=1", ["nosuch", "valid"]),
        ("taps", ["key=value"]),
        ("path_bandwidth_hz=-1", ["path_bandwidth_hz", "-1", ">= 0", "no amplifier"]),
        ("path_bandwidth_hz=inf", ["path_bandwidth_hz", "inf", "0 = no amplifier"]),
        ("latency_delay_samples=-1", ["latency_delay_samples", "-1", ">= 0"]),
        ("latency_lam=-1", ["latency_lam", "-1", ">= 0"]),
        ("predictor_mu=3", ["predictor_mu", "3", "(0, 2)"]),
        ("predictor_order=0", ["predictor_order", "0", ">= 1"]),
    ],
)
def test_paper_bad_override_exits_2_with_one_line(override, words, tmp_path, capsys):
    assert main(["paper", "--quick", "--no-figures", "--out", str(tmp_path), "--set", override]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    for w in words:
        assert w in lines[0]
    assert not (tmp_path / "summary.json").exists()


def test_paper_bad_override_exits_2_as_a_process(tmp_path):
    cmd = [sys.executable, "-m", "mslms.cli", "paper", "--quick", "--no-figures", "--out", str(tmp_path)]
    proc = subprocess.run([*cmd, "--set", "path_bandwidth_hz=-1"], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr and "path_bandwidth_hz" in lines[0]
