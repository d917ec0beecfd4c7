"""Identification of the control path in the simulated loop, and the MuJoCo linearisation.

The probe is a seeded white-noise drive given through the very loop the controller uses (delay, zero-order
hold, amplifier, structure, anti-alias filter, sensor noise), so the identified path is the one a
controller sees.  Pairing follows the controller's convention: the drive computed at tick j and the error
sampled at tick j + 1 form sample j (``ControlPath``: tap 0 is the same-sample response).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import ARXModel, ControlPath
from .loop import ClosedLoop


@dataclass(frozen=True)
class PathIdentification:
    """An identified control path (L sensors x M actuators) at the control rate.

    Attributes
    ----------
    path : ControlPath
        FIR model (L, M, taps), least squares.
    arx : ARXModel
        ARX model (na, nb) for MPSMC, least squares.
    fir_fit_db, arx_fit_db : ndarray, shape (L,)
        Normalised simulation error on the held-out part of the record, 10 log10(|e - ê|² / |e|²), dB.
    drive, error : ndarray, shapes (n, M), (n, L)
        The paired records (drive at j, error at j + 1).
    n_fit : int
        Samples used for fitting (the rest is held out).
    control_hz : float
    """

    path: ControlPath
    arx: ARXModel
    fir_fit_db: np.ndarray
    arx_fit_db: np.ndarray
    drive: np.ndarray
    error: np.ndarray
    n_fit: int
    control_hz: float

    def diagonal(self, i: int) -> PathIdentification:
        """The SISO path actuator i -> sensor i (decentralised control)."""
        fir = self.path.fir[i : i + 1, i : i + 1]
        arx = ARXModel.fit(
            self.drive[: self.n_fit, i], self.error[: self.n_fit, i], self.arx.a.shape[0], self.arx.b.shape[0]
        )
        return PathIdentification(
            path=ControlPath(fir=fir),
            arx=arx,
            fir_fit_db=self.fir_fit_db[i : i + 1],
            arx_fit_db=self.arx_fit_db[i : i + 1],
            drive=self.drive[:, i : i + 1],
            error=self.error[:, i : i + 1],
            n_fit=self.n_fit,
            control_hz=self.control_hz,
        )


def fit_fir(u: np.ndarray, e: np.ndarray, taps: int) -> np.ndarray:
    """Least-squares multichannel FIR: e_l(j) = sum_m sum_i h[l, m, i] u_m(j - i).

    Parameters
    ----------
    u : ndarray, shape (n, M)
    e : ndarray, shape (n, L)
    taps : int

    Returns
    -------
    ndarray, shape (L, M, taps)
    """
    n, M = u.shape
    if n < 2 * taps * M:
        raise ValueError(f"identification record of {n} samples is too short for {taps} taps x {M} actuators")
    cols = [np.concatenate([np.zeros(i), u[: n - i, m]]) for m in range(M) for i in range(taps)]
    phi = np.stack(cols, axis=1)[taps:]  # drop the start-up rows with missing history
    theta, *_ = np.linalg.lstsq(phi, e[taps:], rcond=None)  # (M*taps, L)
    return np.ascontiguousarray(theta.T.reshape(e.shape[1], M, taps))


def _fit_db(e: np.ndarray, pred: np.ndarray) -> np.ndarray:
    return 10.0 * np.log10(np.sum((e - pred) ** 2, axis=0) / np.maximum(np.sum(e**2, axis=0), 1e-300))


def probe_record(loop: ClosedLoop, n_ticks: int, probe_rms_v: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Independent seeded white noise on every actuator through ``loop`` from the plant's current state (which
    is restored afterwards): the drive at tick j (n_ticks, M) and the error sampled at tick j + 1 (n_ticks, L)."""
    plant = loop.plant
    state = plant.get_state()
    rng = np.random.default_rng(np.random.SeedSequence([seed, 11]))
    probe = rng.standard_normal((n_ticks + 1, plant.n_act)) * probe_rms_v
    if plant.drive_limits is not None:
        probe = np.clip(probe, *plant.drive_limits)
    loop.reset()
    rec = loop.run(n_ticks + 1, probe=probe)
    plant.set_state(state)
    loop.reset()
    return rec.computed[:-1], rec.error[1:]


def reference_path(loop: ClosedLoop, amplitude_v: float, taps: int = 4096) -> np.ndarray:
    """The control path through ``loop`` as long as ``taps`` (L, M, taps), for measuring a shorter model
    against: its impulse response, one actuator at a time, from the plant's current state (restored after
    each), with the sensor noise off.

    ``amplitude_v`` is the impulse's height (V, at drive index 0; error read from the next tick on: the
    convention of :func:`probe_record`).  The plants are linear at these levels (on gearbox_plant_change the
    responses to 5 V and 50 V agree to -58 dB or better, -78 dB at the mesh lines), so this is the discrete
    loop's path itself, with no estimation error: a white-noise probe read by the multi-input H1 (what it
    was before) was only -22 dB good at the deck-mode lines (window bias and finite averaging), and a
    least-squares FIR of the model's own length would hide the model's truncation.
    """
    plant = loop.plant
    state = plant.get_state()
    noise = loop.noise_rms
    loop.noise_rms = 0.0
    out = np.zeros((plant.n_err, plant.n_act, taps))
    try:
        for m in range(plant.n_act):
            probe = np.zeros((taps + 1, plant.n_act))
            probe[0, m] = amplitude_v
            loop.reset()
            rec = loop.run(taps + 1, probe=probe)
            plant.set_state(state)
            out[:, m, :] = rec.error[1:].T / amplitude_v
    finally:
        loop.noise_rms = noise
        loop.reset()
    return out


def identify_control_path(
    loop: ClosedLoop, n_ticks: int, probe_rms_v: float, taps: int, na: int, nb: int, holdout: float, seed: int
) -> PathIdentification:
    """Probe every actuator at once with independent white noise from the plant's current state.

    The plant state is restored afterwards, so identification does not disturb the run that follows.
    """
    u, e = probe_record(loop, n_ticks, probe_rms_v, seed)
    n_fit = round(u.shape[0] * (1.0 - holdout))
    h = fit_fir(u[:n_fit], e[:n_fit], taps)
    arx = ARXModel.fit(u[:n_fit], e[:n_fit], na, nb)
    path = ControlPath(fir=h)
    fir_db = _fit_db(e[n_fit:], path.response(u)[n_fit:])
    arx_db = _fit_db(e[n_fit:], arx.simulate(u)[n_fit:])
    return PathIdentification(
        path=path,
        arx=arx,
        fir_fit_db=fir_db,
        arx_fit_db=arx_db,
        drive=u,
        error=e,
        n_fit=n_fit,
        control_hz=loop.control_hz,
    )


def linearization_check(plant, n_steps: int = 4000, probe_v: float = 1.0, seed: int = 0, eps: float = 1e-6) -> dict:
    """Linearise the plant about its current (settled) state and check the model against the simulation.

    A seeded white-noise drive (``probe_v`` rms) on the control actuators is applied at the physics rate for
    ``n_steps``; the discrete model x+ = A x + B u, s = C x + D u predicts the error sensors' dynamic part.
    The plant state is restored afterwards.

    Returns
    -------
    dict
        ``max_abs_eig`` (spectral radius of A; < 1 is stable), ``modes`` (list of {"freq_hz", "zeta"} of the
        oscillatory eigenvalues), ``fit_db`` (per error sensor, 10 log10 of normalised prediction error),
        and the matrices ``A, B, C, D``.
    """
    import mujoco

    state = plant.get_state()
    A, B, C, D = plant.linearize(eps)
    z = np.linalg.eigvals(A)
    s = np.log(z.astype(complex)) / plant.dt
    modes = sorted(
        ({"freq_hz": float(abs(v) / (2 * np.pi)), "zeta": float(-v.real / abs(v))} for v in s if v.imag > 1e-6),
        key=lambda m: m["freq_hz"],
    )
    rng = np.random.default_rng(np.random.SeedSequence([seed, 31]))
    act = plant.actuator_ids(plant.actuator_names)
    err = plant.sensor_indices(plant.error_names)
    u = rng.standard_normal((n_steps, len(act))) * probe_v
    m, d = plant.model, plant.data
    sim = np.empty((n_steps, len(err)))
    rest = d.sensordata[err].copy()  # settled, zero drive
    d.ctrl[:] = 0.0
    for k in range(n_steps):
        d.ctrl[act] = u[k]
        mujoco.mj_step(m, d)  # sensors are evaluated at the start of the step, with this step's control
        sim[k] = d.sensordata[err] - rest
    plant.set_state(state)
    d.ctrl[:] = 0.0
    Bu, Cs, Ds = B[:, act], C[err], D[np.ix_(err, act)]
    x = np.zeros(A.shape[0])
    pred = np.empty_like(sim)
    for k in range(n_steps):
        pred[k] = Cs @ x + Ds @ u[k]
        x = A @ x + Bu @ u[k]
    fit = _fit_db(sim, pred)
    return {
        "max_abs_eig": float(np.max(np.abs(z))),
        "modes": modes,
        "fit_db": fit.tolist(),
        "A": A,
        "B": B,
        "C": C,
        "D": D,
        "simulated": sim,
        "predicted": pred,
    }
