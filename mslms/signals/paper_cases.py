"""The paper's three multispectral test signals (RESULTS section) and their references.

* ``tones``: 850 + 1000 + 1150 Hz, unit amplitudes; reference: a 1000 Hz sine.
* ``am``: a 1500 Hz carrier amplitude-modulated by a 120 Hz sine, (1 + m sin 2π120t) sin 2π1500t;
  reference: a 120 Hz sine.
* ``fm``: the 1500 Hz carrier frequency-modulated by the 120 Hz sine, sin(2π1500t + β sin 2π120t);
  reference: a 120 Hz sine.

The paper gives neither the modulation depth m nor the index β: they are parameters (defaults m = 0.8,
β = 2, i.e. sidebands out to about 1500 ± 3·120 Hz).  These are the disturbance-plant inputs; the
desired signal d is their response through the disturbance plant.
"""

from __future__ import annotations

import numpy as np

from ..core.validation import check_float, check_int

PAPER_CASES = ("tones", "am", "fm")


def paper_case(case: str, n: int, fs_hz: float, am_depth: float = 0.8, fm_index: float = 2.0):
    """Plant input x (n,) and reference u (n,) of one paper case.

    Parameters
    ----------
    case : {"tones", "am", "fm"}
    n : int
        Samples.
    fs_hz : float
        Sample rate, Hz.
    am_depth : float
        AM modulation depth m (dimensionless, >= 0).
    fm_index : float
        FM modulation index β (rad, >= 0).
    """
    n = check_int("n", n)
    fs_hz = check_float("fs_hz", fs_hz, 0.0, low_open=True)
    am_depth = check_float("am_depth", am_depth, 0.0)
    fm_index = check_float("fm_index", fm_index, 0.0)
    t = np.arange(n) / fs_hz
    two_pi = 2.0 * np.pi
    if case == "tones":
        x = sum(np.sin(two_pi * f * t) for f in (850.0, 1000.0, 1150.0))
        u = np.sin(two_pi * 1000.0 * t)
    elif case == "am":
        x = (1.0 + am_depth * np.sin(two_pi * 120.0 * t)) * np.sin(two_pi * 1500.0 * t)
        u = np.sin(two_pi * 120.0 * t)
    elif case == "fm":
        x = np.sin(two_pi * 1500.0 * t + fm_index * np.sin(two_pi * 120.0 * t))
        u = np.sin(two_pi * 120.0 * t)
    else:
        raise ValueError(f"case must be one of {', '.join(PAPER_CASES)}, got {case!r}")
    return x, u
