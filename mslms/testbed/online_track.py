"""What a run records of online control-path identification, and what it is measured against.

During the on window the run session (:class:`~mslms.testbed.session.RunSession`) stops the loop every
``SNAPSHOT_S`` and, after supervising the actuators and redesigning the model-based parts when due, keeps the
model identified online so far and the controller's online state (noise level, the model's estimate of the
noise at the sensors, the modelling and control errors against their floors), with what the supervisor and
the redesign did.  After the run each snapshot is compared with the true path of the plant as it was then: a
4096-tap response measured offline (its impulse response, :func:`~mslms.testbed.identify.reference_path`) on
the scene's plant, and again on the plant with the changes applied, settled anew, with the actuator faults
active then (:func:`~mslms.testbed.faults.faulted_paths`).
"""

from __future__ import annotations

import math

import numpy as np

from ..control.online import matrix_error_db, modelling_error_db

SNAPSHOT_S = 0.05  # model snapshots per second: 20 (a 64-tap 4 x 4 model is 8 KiB)


class OnlineTrack:
    """Snapshots of a controller's online identification during a run, kept in the order the session's hook
    takes them at a boundary: :meth:`supervised`, :meth:`refreshed` (when a redesign was due), :meth:`snapshot`.

    Parameters
    ----------
    ctrl : Controller
        Built with online identification (``ctrl.online.on``).
    control_hz : float
    """

    def __init__(self, ctrl, control_hz: float):
        self.ctrl = ctrl
        self.control_hz = control_hz
        self.ticks: list[int] = []
        self.models: list[np.ndarray] = []
        self.status: list[dict] = []
        self.shaft_hz: list[float] = []
        self.refreshes: list[tuple[int, str]] = []
        # (tick of the snapshot that saw it, samples in its record, each reference's step scale after it)
        self.refits: list[tuple[int, int, np.ndarray]] = []
        self.actuator_events: list[tuple[int, int, str]] = []  # (tick, actuator, "isolate" | "restore")
        self.gains: list[list[float]] = []

    def supervised(self, tick: int, events: list[tuple[int, str]]) -> None:
        """The actuator supervisor's decisions ((actuator, "isolate" | "restore")) at global tick ``tick``, and
        every actuator's path level and gain after them."""
        self.actuator_events += [(tick, m, what) for m, what in events]
        self.gains.append([(h["level_db"], h["gain"]) for h in self.ctrl.actuator_health()])

    def refreshed(self, tick: int, outcome: str | None) -> None:
        """The outcome of a redesign at ``tick`` (None: nothing to redesign)."""
        if outcome is not None:
            self.refreshes.append((tick, outcome))

    def snapshot(self, tick: int, shaft_hz: float) -> None:
        """The loop has run up to (not including) global tick ``tick`` at shaft speed ``shaft_hz`` (Hz): keep the
        online model and status."""
        self.ticks.append(tick)
        self.models.append(self.ctrl.online_model().fir)
        status = self.ctrl.online_status()
        done = self.status[-1]["refits"] if self.status else 0
        if status["refits"] > done:
            self.refits.append((tick, status["refit_samples"], self.ctrl.reference_step_scales))
        self.status.append(status)
        self.shaft_hz.append(float(shaft_hz))

    def finish(self, true_paths: list[tuple[int, str, np.ndarray]], orders, labels, error_names, actuator_names):
        """The run's ``online`` record (JSON-ready).

        Parameters
        ----------
        true_paths : list of (first tick, what, fir (L, M, n))
            The plant's true path from each tick on (the scene's plant, then after each change).
        orders, labels : sequence
            Shaft orders and labels of the referenced lines the modelling error is evaluated at.
        """
        o = self.ctrl.online
        fs = self.control_hz
        errs, mats = [], []
        for tick, fir, f_shaft in zip(self.ticks, self.models, self.shaft_hz, strict=True):
            true = [p for p in true_paths if p[0] <= tick][-1][2]
            errs.append(modelling_error_db(fir, true, np.asarray(orders) * f_shaft, fs))
            mats.append(matrix_error_db(fir, true, np.asarray(orders) * f_shaft, fs))
        errs = np.array(errs)  # (n_snap, n_lines, L, M)
        L, M = len(error_names), len(actuator_names)
        st = self.status
        last = self.models[-1] if self.models else None
        g2 = (st[-1]["noise_v"] / o.noise_v) ** 2 if st else 0.0
        per_sensor = (g2 * o.noise_v**2 * np.sum(last**2, axis=(1, 2))).tolist() if last is not None else [None] * L
        accepted = [t for t, x in self.refreshes if x == "accepted"]
        rejected = [(t, x) for t, x in self.refreshes if x != "accepted"]
        return {
            "scheme": o.scheme,
            "noise_v_full": o.noise_v,
            "time_s": [round(t / fs, 6) for t in self.ticks],
            "noise_v": [_r(s["noise_v"]) for s in st],
            "model_noise_rms": [_r(math.sqrt(max(s["model_noise"], 0.0))) for s in st],
            "modelling_error_rms": [_r(math.sqrt(max(s["modelling_error"], 0.0))) for s in st],
            "control_error_rms": [_r(math.sqrt(max(s["control_error"], 0.0))) for s in st],
            "excess": [_r(s["excess"]) for s in st],
            "modelling_step": [_r(s["step"]) for s in st],
            "control_step_scale": [_r(s["control_step_scale"]) for s in st],
            "final_model_noise_ms": dict(zip(error_names, per_sensor, strict=True)),
            "modelling_error_db": {
                "lines": list(labels),
                "paths": [f"{e}<-{a}" for e in error_names for a in actuator_names],
                # None for a path the plant does not have (true response zero: a dead stack's column)
                "values": [_rounded(e, 2) for e in errs.reshape(len(self.ticks), len(labels), L * M)],
                "matrix": np.round(np.array(mats).reshape(len(self.ticks), len(labels)), 2).tolist(),
            },
            "actuator_paths": {
                "actuators": list(actuator_names),
                "level_db": _rounded(np.array(self.gains)[..., 0].reshape(len(self.ticks), M), 2),
                "gain": _rounded(np.array(self.gains)[..., 1].reshape(len(self.ticks), M), 4),
            },
            "actuator_events": [
                {"time_s": round(t / fs, 6), "actuator": actuator_names[m], "action": what}
                for t, m, what in self.actuator_events
            ],
            "true_paths": [{"from_s": round(t / fs, 6), "identified_on": what} for t, what, _ in true_paths],
            # least-squares refits (online_refit), by the snapshot that first saw each (within 50 ms of it)
            # with online_normalise_step, each reference's feedforward step scale after the refit, dB (power)
            "refits": [self._refit_entry(t / fs, k, q) for t, k, q in self.refits],
            "refreshes": {
                "accepted": len(accepted),
                "rejected": len(rejected),
                "last_rejection": None if not rejected else f"{rejected[-1][0] / fs:.3f} s: {rejected[-1][1]}",
            },
        }

    def _refit_entry(self, t_s: float, samples: int, scales: np.ndarray) -> dict:
        entry = {"by_s": round(t_s, 6), "samples": samples}
        if self.ctrl.online.normalise_step:
            entry["step_scale_db"] = [_r(x, 2) for x in 10.0 * np.log10(scales)]
        return entry


def _rounded(a: np.ndarray, digits: int) -> list:
    """Nested lists, rounded, with None where not finite (a zeroed column's level is -inf)."""
    return [[_r(x, digits) for x in row] for row in a]


def _r(x: float, digits: int = 6) -> float | None:
    return round(float(x), digits) if math.isfinite(x) else None
