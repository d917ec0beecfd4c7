"""What an FIR path model of a given length can be at the referenced lines of a scene, at best.

The online model is an NLMS filter driven by white auxiliary noise; in the mean it converges to the Wiener
solution for the spectrum of the noise it learns from.  This script measures the scene's true control path
as its 4096-tap impulse response (:meth:`mslms.testbed.testbed.Testbed.true_paths`, the same truth the runs are
measured against) on the scene's plant and on the plant with every ``[changes]`` entry applied, and prints
the matrix error 10 log10 ||S - Ŝ||² / ||S||² at the referenced lines of the Wiener FIR of each length, for
white noise and for white noise with a notch of ±``--notch-hz`` at each line (the "cleaned" scheme's
cancelling filter, idealised: what it removes from the modelling error there, the model cannot learn from).

Run by hand:  python scripts/online_model_limits.py [scene.toml] [--taps 128 256 512] [--notch-hz 5]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.linalg import solve_toeplitz

from mslms.control.online import matrix_error_db
from mslms.testbed.scene import load_scene
from mslms.testbed.testbed import Testbed


def noise_autocorrelation(lines_hz, notch_hz: float, fs_hz: float, n: int) -> np.ndarray:
    """Autocorrelation (n,) of unit white noise with its spectrum zeroed within ``notch_hz`` of each line."""
    nf = 1 << 17
    f = np.fft.rfftfreq(nf, 1.0 / fs_hz)
    psd = np.ones_like(f)
    for fl in lines_hz:
        psd[np.abs(f - fl) < notch_hz] = 0.0
    psd /= psd.mean()
    return np.fft.irfft(psd, nf)[:n]


def wiener_fir(truth: np.ndarray, acf: np.ndarray, taps: int) -> np.ndarray:
    """The FIR (L, M, taps) minimising the mean-square error for a noise of autocorrelation ``acf`` through
    ``truth`` (L, M, n): R w = p with R the Toeplitz matrix of ``acf`` and p = acf * truth."""
    n = truth.shape[2]
    lag = np.abs(np.arange(taps)[:, None] - np.arange(n)[None, :])
    p = np.einsum("ij,lmj->lmi", acf[lag], truth).reshape(-1, taps)
    w = solve_toeplitz(acf[:taps], p.T).T
    return w.reshape(truth.shape[0], truth.shape[1], taps)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="scenes/gearbox_plant_change.toml")
    ap.add_argument("--taps", type=int, nargs="+", default=[128, 256, 512])
    ap.add_argument("--notch-hz", type=float, default=5.0)
    a = ap.parse_args()
    scene = load_scene(a.scene)
    tb = Testbed(scene)
    fs = tb.identification.control_hz
    lines = list(tb.line_frequencies(fs)["feedforward_hz"])
    # the truths the runs are measured against, on the scene's plant and with every change applied at once
    truths = tb.true_paths([(1, c) for c in scene.changes])
    print(f"{scene.name}: matrix error at the lines {', '.join(f'{f:.1f}' for f in lines)} Hz, dB")
    print(f"{'plant':28s} {'taps':>5s}  {'white':>24s}  {f'white, ±{a.notch_hz:g} Hz notch':>24s}")
    for _, label, truth in truths:
        for taps in a.taps:
            cells = []
            for notch in (0.0, a.notch_hz):
                acf = noise_autocorrelation(lines, notch, fs, truth.shape[2] + taps)
                err = matrix_error_db(wiener_fir(truth, acf, taps), truth, lines, fs)
                cells.append(" ".join(f"{x:7.1f}" for x in err))
            print(f"{label:28s} {taps:5d}  {cells[0]:>24s}  {cells[1]:>24s}")


if __name__ == "__main__":
    main()
