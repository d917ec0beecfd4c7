"""Evaluation metrics (attenuation, transmissibility, effort, convergence), for simulated and measured records.

* :mod:`.tones`: per-line amplitudes by a single-bin DFT over whole periods, and their attenuation.
* :mod:`.orders`: shaft-order amplitudes in the shaft-angle domain (from the simulation's angle or a
  once-per-revolution tachometer pulse), and each line's floor.
* :mod:`.broadband`: band RMS from the record's FFT (Parseval), and its attenuation.
* :mod:`.frf`: the H1 frequency-response estimator with coherence, its multi-input form as an impulse
  response; closed-form SDOF transmissibility.
* :mod:`.convergence`: running RMS and the time to settle within a tolerance of the final level.
* :mod:`.effort`: RMS and peak drive, fraction of samples at a drive limit.

Records are arrays (n,) or (n, channels), time along axis 0; (n,) is one channel, so results keep a
channel axis.  Attenuations are in dB, positive when control lowers the level.  Every bad input raises
ValueError naming the parameter and the value.  This package imports numpy and scipy only (plus the shared
checks of :mod:`mslms.core.validation`), never mujoco, matplotlib or viser.
"""

from .broadband import band_rms, broadband_attenuation_db
from .convergence import convergence_time_s, running_rms
from .effort import effort
from .frf import (
    FRF,
    frf_magnitude_db,
    h1_frf,
    mimo_impulse_response,
    sdof_force_transmissibility,
    sdof_force_transmissibility_semi_implicit,
)
from .orders import angle_from_pair, angle_from_pulses, order_amplitudes, pulse_times
from .tones import tone_amplitudes, tone_attenuation_db, tone_phasors, tone_window

__all__ = [
    "FRF",
    "angle_from_pair",
    "angle_from_pulses",
    "band_rms",
    "broadband_attenuation_db",
    "convergence_time_s",
    "effort",
    "frf_magnitude_db",
    "h1_frf",
    "mimo_impulse_response",
    "order_amplitudes",
    "pulse_times",
    "running_rms",
    "sdof_force_transmissibility",
    "sdof_force_transmissibility_semi_implicit",
    "tone_amplitudes",
    "tone_attenuation_db",
    "tone_phasors",
    "tone_window",
]
