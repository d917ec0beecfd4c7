"""Exact frequency responses of the passive plant: the linearisation's, and a stepped sine through the simulation.

Both measure what the H1 estimate of :mod:`.transmissibility` estimates, the same paths in the same units:
mesh force -> each foot load cell (N/N) and gearbox-end -> foot acceleration of each strut (the ratio of the
two responses to the mesh force, as H1 with the gearbox end as its input measures it).

``linear``
    The MuJoCo linearisation about the settled state (``mjd_transitionFD``): x+ = A x + B u, y = C x + D u at
    the physics rate (the sensors are evaluated with the step's own control), so
    H(f) = C (z I - A)^-1 B + D at z = exp(j 2 pi f dt), with u the mesh force through the excitation
    channels' gains.  The error sensors go through the scene's first-order anti-alias filter,
    a / (1 - (1 - a) z^-1), as the loop samples them.  Exact for the simulated discrete system up to the
    finite-difference error of the linearisation (centred differences with ``LINEARIZE_EPS``).
``continuous``
    The continuous-time linearisation of the model's equations (:meth:`MujocoPlant.linearize_continuous`):
    H(f) = C (j 2 pi f I - A)^-1 B + D, with the anti-alias filter as the analogue first-order low-pass
    1 / (1 + j f / f_aa).  It does not depend on the integrator or the time step: it is the physical model
    the simulation discretises, so its difference from ``linear`` is what the time step does to the plant.
``sine``
    A stepped sine through the real loop (physics rate, control-rate sampling): for each frequency the mesh
    force is a sine, the response settles for ``settle_s`` and is then read by a least-squares sine fit
    (cos, sin, offset) of the control-rate record.  Exact up to the decay of the transient (the settling time
    is chosen from the slowest mode) and to nonlinearity, which a linearisation cannot see.
"""

from __future__ import annotations

import numpy as np

from .testbed import Testbed, at_ticks

# Finite-difference step of the linearisation (state and control units: m, rad, m/s, N).  The plants are linear
# over far larger excursions (the simulated response scales with the force to 1e-12), while 1e-6, MuJoCo's
# usual step, loses most digits to round-off against the gearbox's 4e4 N thrust and 2e7 N/m struts: its
# one-step-ahead prediction of the gearbox's sensors was 8-20 dB (normalised error) off the simulation,
# 1e-3 gives 71-81 dB.
LINEARIZE_EPS = 1e-3


def transmissibility_paths(plant) -> list[tuple[str, str, int | None, str]]:
    """(label, unit, output, input) of every transmissibility path of ``plant`` (H1 in :mod:`.transmissibility`
    and the exact methods here measure these): mesh force -> every load cell (a monitor sensor named ...force),
    and gearbox end -> foot acceleration of a strut (monitor ``topN`` -> error ``footN``).

    ``output`` and ``input`` name channels as ``("monitor", i)`` / ``("error", i)``; ``input`` None means the
    mesh force itself.
    """
    paths = []
    for i, s in enumerate(plant.monitor_names):
        if "force" in s:
            paths.append((f"mesh->{s}", "N/N", ("monitor", i), None))
    for li, foot in enumerate(plant.error_names):
        top = foot.replace("foot", "top")
        if top in plant.monitor_names:
            paths.append(
                (f"{top}->{foot}", "(m/s^2)/(m/s^2)", ("error", li), ("monitor", plant.monitor_names.index(top)))
            )
    return paths


def _channel_rows(plant) -> dict[tuple[str, int], int]:
    """sensordata row of every error and monitor channel."""
    rows = {("error", i): r for i, r in enumerate(plant.sensor_indices(plant.error_names))}
    rows |= {("monitor", i): r for i, r in enumerate(plant.sensor_indices(plant.monitor_names))}
    return rows


def _antialias(testbed: Testbed, plant, z: np.ndarray) -> np.ndarray:
    """The loop's first-order anti-alias filter on the error sensors at z (1 where it is off)."""
    hz = testbed.scene.sensing.antialias_hz
    if hz <= 0:
        return np.ones_like(z)
    a = 1.0 - np.exp(-2.0 * np.pi * hz * plant.dt)
    return a / (1.0 - (1.0 - a) / z)


def _antialias_analogue(testbed: Testbed, f: np.ndarray) -> np.ndarray:
    """The anti-alias filter as the analogue low-pass it discretises, at ``f`` (1 where it is off)."""
    hz = testbed.scene.sensing.antialias_hz
    return np.ones(f.shape, complex) if hz <= 0 else 1.0 / (1.0 + 1j * f / hz)


def _paths_from_outputs(plant, out: dict, anti) -> dict[str, np.ndarray]:
    """Path responses from the mesh-force responses of the channels (``anti``: the error channels' filter)."""

    def resp(ch):
        return out[ch] * (anti if ch[0] == "error" else 1.0)

    h = {}
    for label, _unit, o, i in transmissibility_paths(plant):
        h[label] = resp(o) if i is None else resp(o) / resp(i)
    return h


def _state_space_paths(plant, abcd, s: np.ndarray, anti: np.ndarray) -> dict[str, np.ndarray]:
    """Every transmissibility path of the state-space model ``abcd`` = (A, B, C, D) at the points ``s`` (nf,)
    of its transfer variable (z for a discrete model, j 2 pi f for a continuous one); ``anti`` the error
    channels' filter there."""
    A, B, C, D = abcd
    exc = plant.actuator_ids(plant.excitation_names)
    b = B[:, exc] @ plant.excitation_gains  # the mesh force through every excitation channel
    dvec = D[:, exc] @ plant.excitation_gains
    eye = np.eye(A.shape[0])
    x = np.stack([np.linalg.solve(sk * eye - A, b) for sk in s])  # (nf, nx)
    out = {ch: x @ C[r] + dvec[r] for ch, r in _channel_rows(plant).items()}
    return _paths_from_outputs(plant, out, anti)


def linear_frf(testbed: Testbed, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """The linearisation's response of every transmissibility path at ``freq_hz`` (nf,): {label: complex (nf,)}."""
    plant = testbed.plant()
    z = np.exp(2j * np.pi * np.asarray(freq_hz, float) * plant.dt)
    return _state_space_paths(plant, plant.linearize(LINEARIZE_EPS), z, _antialias(testbed, plant, z))


def continuous_frf(testbed: Testbed, freq_hz: np.ndarray) -> dict[str, np.ndarray]:
    """The continuous-time linearisation's response of every transmissibility path at ``freq_hz`` (nf,):
    {label: complex (nf,)}."""
    plant = testbed.plant()
    f = np.asarray(freq_hz, float)
    abcd = plant.linearize_continuous(LINEARIZE_EPS)
    return _state_space_paths(plant, abcd, 2j * np.pi * f, _antialias_analogue(testbed, f))


def _slowest_decay_s(plant) -> float:
    """Time constant of the slowest decaying mode of the linearisation, s."""
    A = plant.linearize(LINEARIZE_EPS)[0]
    lam = np.abs(np.linalg.eigvals(A))
    lam = lam[(lam < 1.0) & (lam > 0.0)]
    return float(-plant.dt / np.log(lam.max())) if lam.size else 0.0


def stepped_sine(
    testbed: Testbed, freq_hz: np.ndarray, amplitude_n: float, settle_s: float | None = None, periods: int = 20
) -> dict[str, np.ndarray]:
    """Stepped-sine response of every transmissibility path at ``freq_hz`` (nf,), through the scene's loop
    with no controller: {label: complex (nf,)}.

    Parameters
    ----------
    amplitude_n : float
        Mesh-force amplitude, N.
    settle_s : float, optional
        Settling before each reading; default 16 time constants of the slowest mode (the transient is
        e^-16 = 1e-7 of its start: a resonance excited by the start is still far below the response above
        it), at least 0.05 s.
    periods : int
        Periods read at each frequency (at least 0.05 s of record).
    """
    plant = testbed.plant()
    state = plant.get_state()
    settle_s = max(0.05, 16.0 * _slowest_decay_s(plant)) if settle_s is None else settle_s
    physics_hz = 1.0 / plant.dt
    div = testbed.scene.sim.control_divider
    control_hz = physics_hz / div
    loop = testbed.loop(plant)
    loop.noise_rms = 0.0  # the sensor noise of the scene would only add variance to an exact method
    chans = _channel_rows(plant)
    out = {ch: np.empty(len(freq_hz), complex) for ch in chans}
    for k, f in enumerate(np.asarray(freq_hz, float)):
        plant.set_state(state)
        loop.reset()
        n_read = max(round(periods * control_hz / f), round(0.05 * control_hz))
        n_set = round(settle_s * control_hz)
        n = n_set + n_read
        t = np.arange(n * div) / physics_hz
        force = amplitude_n * np.sin(2 * np.pi * f * t)
        rec = loop.run(n, excitation=testbed.excitation_input(plant, force))
        tk = at_ticks(t, div)[n_set:]
        # least-squares sine fit (cos, sin, offset): exact for a record that is not a whole number of periods
        basis = np.column_stack([np.cos(2 * np.pi * f * tk), np.sin(2 * np.pi * f * tk), np.ones(tk.size)])
        ys = [at_ticks(force, div)[n_set:]]  # the force at the sample instants: the input, as H1 takes it
        ys += [rec.error[n_set:, i] if kind == "error" else rec.monitor[n_set:, i] for kind, i in chans]
        coef = np.linalg.lstsq(basis, np.column_stack(ys), rcond=None)[0]
        phasors = coef[0] - 1j * coef[1]
        for j, ch in enumerate(chans):
            out[ch][k] = phasors[j + 1] / phasors[0]
    plant.set_state(state)
    return _paths_from_outputs(plant, out, 1.0)


def worst_difference_db(h_a: np.ndarray, h_b: np.ndarray, mask: np.ndarray) -> dict:
    """The largest |20 log10 |h_a / h_b|| over ``mask``, and where (freq index), for the doc and the JSON."""
    d = 20.0 * np.log10(np.abs(h_a[mask]) / np.abs(h_b[mask]))
    if d.size == 0:
        return {"worst_db": None, "index": None}
    j = int(np.argmax(np.abs(d)))
    return {"worst_db": float(d[j]), "index": int(np.flatnonzero(mask)[j])}
