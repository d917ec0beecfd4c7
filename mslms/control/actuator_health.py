"""Actuator fault detection and isolation from the path model identified online.

A piezo stack that died, stuck or lost most of its gain no longer moves the structure the way the path model
says.  With online identification the model follows the plant (the per-actuator projection trigger in the
kernels starts a re-identification as soon as one actuator's path stops matching its model), so the
supervisor only has to compare each actuator's column of the online model with the column identified offline
before the run, by its level and its gain along it (the inner products over every sensor and tap):

    level_m = 10 log10(<Ŝ_m, Ŝ_m> / <S0_m, S0_m>) dB,      g_m = <Ŝ_m, S0_m> / <S0_m, S0_m>.

The level decides: a path that is gone leaves a column that decays towards zero, while a changed structure
(a heavier deck moving its modes) reshapes the columns and keeps their level, where the gain can fall to 0.05
(measured on gearbox_plant_change: a gain threshold isolated all four stacks there).  The gain says how the
path changed: -1 is a flipped sign, which the model follows and the controller goes on with.  An actuator
whose level falls below ``ISOLATE_DB`` is isolated: its control drive
is zeroed and its weights frozen at zero, its model column is zeroed (the model then says exactly what the
plant does), and it is probed at the full auxiliary noise level so that a recovery shows: the probe's
response, now unmodelled, starts a re-identification and the column grows again.  It is taken back once
its level is above ``RESTORE_DB`` (with the re-identified path, whatever its sign).  The supervisor runs
between blocks of the loop (every snapshot of the online model), not per sample: its decisions rest on a
model that takes tenths of a second to move.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

ISOLATE_DB = -10.0  # a column this far below its offline level: the path is gone (dead, stuck, < 30 % gain)
RESTORE_DB = -6.0  # above this: it moves the structure again (hysteresis against chattering)


def path_gains(model_fir: np.ndarray, reference_fir: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each actuator's column of ``model_fir`` against ``reference_fir``: its level and its gain along it.

    Parameters
    ----------
    model_fir, reference_fir : ndarray, shape (L, M, n)
        Path FIRs (sensor, actuator, tap); the reference columns must not be zero.

    Returns
    -------
    level_db : ndarray, shape (M,)
        10 log10(<Ŝ_m, Ŝ_m> / <S0_m, S0_m>), dB (-inf for a zero column).
    gain : ndarray, shape (M,)
        g_m = <Ŝ_m, S0_m> / <S0_m, S0_m>.
    """
    s, s0 = np.asarray(model_fir, float), np.asarray(reference_fir, float)
    if s.shape != s0.shape or s.ndim != 3:
        raise ValueError(f"model and reference FIRs must have the same (L, M, n) shape, got {s.shape}, {s0.shape}")
    den = np.sum(s0 * s0, axis=(0, 2))
    if not np.all(den > 0):
        raise ValueError(f"the reference path has a zero column (actuator {int(np.argmin(den))})")
    with np.errstate(divide="ignore"):
        level = 10.0 * np.log10(np.sum(s * s, axis=(0, 2)) / den)
    return level, np.sum(s * s0, axis=(0, 2)) / den


@dataclass
class ActuatorHealth:
    """What the supervisor knows and did about one actuator (sample indices count from switch-on)."""

    isolated: bool = False
    level_db: float = 0.0  # the latest column level against the offline one, dB
    gain: float = 1.0  # the latest path gain g_m
    isolations: int = 0
    first_isolated: int | None = None
    last_change: int | None = None
    reason: str | None = None  # of the last isolation

    def as_dict(self) -> dict:
        return asdict(self)


def decide(health: ActuatorHealth, level_db: float, gain: float, tick: int) -> str | None:
    """Update ``health`` with a new column level and gain at controller sample ``tick``: "isolate", "restore"
    or None."""
    health.level_db, health.gain = float(level_db), float(gain)
    if not health.isolated and level_db < ISOLATE_DB:
        health.isolated = True
        health.isolations += 1
        if health.first_isolated is None:
            health.first_isolated = tick
        health.last_change = tick
        health.reason = f"its path {-level_db:.1f} dB below the identified one: dead, stuck or gain lost"
        return "isolate"
    if health.isolated and level_db > RESTORE_DB:  # (``reason`` stays the isolation's; ``gain`` says the rest)
        health.isolated = False
        health.last_change = tick
        return "restore"
    return None
