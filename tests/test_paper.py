"""`mslms paper`: the paper's signal-level cases, their JSON and the CLI's error handling."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal as sps

from mslms.cli import main
from mslms.paper import PaperConfig, run_case
from mslms.signals import paper_case, second_order_plant
from mslms.signals.plants import first_order_lag_delay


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


def test_mpsm_lms_beats_lms_on_the_tones_case():
    cfg = PaperConfig(duration_s=0.1)
    lms, mpsm = run_case(cfg, "tones", "lms"), run_case(cfg, "tones", "mpsm-lms")
    assert not lms.diverged and not mpsm.diverged
    # removing the referenced 1 kHz line perfectly takes off 10 log10(1/(1-share)) only
    assert mpsm.rms_error_db() < lms.rms_error_db() - 3.0


def test_paper_quick_writes_documented_json(tmp_path, capsys):
    assert main(["paper", "--quick", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "mpsm-lms" in out and "Robustness" in out
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["fs_hz"] == 20000.0
    assert set(s["cases"]) == {"tones", "am", "fm"}
    for algos in s["cases"].values():
        assert set(algos) == {"lms", "fxlms", "sm-lms1", "sm-lms2", "mpsm-lms"}
        for v in algos.values():
            assert isinstance(v["rms_error_db"], float) and isinstance(v["diverged"], bool)
    assert len(s["robustness"]) == 2
    for cases in s["robustness"].values():
        assert set(cases) == {"tones", "am", "fm"}
        for c in cases.values():
            assert set(c["mpsm-lms"]) == {"rms_error_db", "diverged"}
    assert s["parameters"]["taps"] == 2 and s["parameters"]["wn_hz"] == 800.0
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "tones_lms_mpsm.png" in pngs and "fm_error.png" in pngs and "robustness.png" in pngs
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


@pytest.mark.parametrize(
    "override, words",
    [
        ("lam=-1", ["lam", "-1", ">= 0"]),
        ("mu=0", ["mu", "0", "> 0"]),
        ("horizon=0", ["horizon", "0", ">= 1"]),
        ("nosuch=1", ["nosuch", "valid"]),
        ("taps", ["key=value"]),
    ],
)
def test_paper_bad_override_exits_2_with_one_line(override, words, tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mslms.cli",
            "paper",
            "--quick",
            "--no-figures",
            "--out",
            str(tmp_path),
            "--set",
            override,
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0]
