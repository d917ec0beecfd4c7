"""The result of a scene run, with save/load (``result.npz`` plus the resolved scene as ``scene.json``)."""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..core.arrays import write_npz
from ..core.atomic import atomic_path, write_json
from .scene import Scene, SceneError, scene_from_mapping

_ARRAYS = ("error", "drive", "monitor", "reference", "excitation_n", "shaft_hz", "weights", "weight_index", "stack")
_OPTIONAL = ("stack",)  # not in the results of earlier versions (read as no rows)


@dataclass
class SimResult:
    """Everything one run recorded; time index k is the control sample (``control_hz``).

    Attributes
    ----------
    error : ndarray, shape (n, L)
        Sampled error-sensor signals (dynamic part, sensor units), off window then on window.  In a run too
        long to hold in memory the records are :class:`~mslms.core.arrays.DiskArray` (row slices read from
        disk); a loaded result holds ndarrays.
    drive : ndarray, shape (n, M)
        Drive applied during each tick, V.
    monitor : ndarray, shape (n // record_divider, P)
        Monitor channels (gearbox-side accelerations, load cells), every ``record_divider`` samples.
    reference : ndarray, shape (n, R)
        Tachometer references.
    excitation_n : ndarray, shape (n,)
        Mesh force at each sample instant, N.
    shaft_hz : ndarray, shape (n,)
        Shaft speed, Hz.
    weights : ndarray, shape (n_w, M, R, taps)
        Controller weight snapshots at ``weight_index`` (control samples).
    n_off : int
        Samples in the control-off baseline window; the on window starts at ``n_off``.
    divergence_index : int or None
        Control sample where the controller stopped adapting, and why (``divergence_reason``).
    lines : list of (label, freq_hz)
        The excitation's tone lines at the nominal speed.
    """

    scene: Scene
    controller: str
    controller_info: dict
    physics_hz: float
    control_hz: float
    n_off: int
    error: np.ndarray
    drive: np.ndarray
    monitor: np.ndarray
    record_divider: int
    reference: np.ndarray
    excitation_n: np.ndarray
    shaft_hz: np.ndarray
    weights: np.ndarray
    weight_index: np.ndarray
    divergence_index: int | None
    divergence_reason: str | None
    error_names: list
    actuator_names: list
    monitor_names: list
    reference_labels: list
    lines: list
    drive_limits: tuple | None
    identification_fit_db: dict | None
    wall_s: float
    loop_wall_s: float
    # each actuator's amplifier time constant, s, and drive range, V (the electrical effort's ideal amplifier)
    actuator_poles_s: list | None = None
    actuator_ranges_v: list | None = None
    # the hysteresis compensator's identification (mslms.piezo.compensation.Compensator.report), None without one
    compensation: dict | None = None
    # (n, M N_REC) the piezo stacks per tick (mslms.piezo.stack.REC_NAMES), no rows without a stack model
    stack: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    sensor_health: list = field(default_factory=list)  # per error sensor, what the controller did (faults)
    actuator_health: list = field(default_factory=list)  # per actuator, what the supervisor did (online only)
    online: dict | None = None  # online path identification over time (mslms.testbed.online_track)
    # per plant change, the referenced lines' control-off amplitudes (n_lines, L) of the changed plant
    passive_after: dict | None = None
    # each restart after a divergence (online identification): diverged_s, reason, restarted_s (excited run's time)
    restarts: list = field(default_factory=list)

    @property
    def diverged(self) -> bool:
        return self.divergence_index is not None

    @property
    def n_samples(self) -> int:
        return self.error.shape[0]

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.control_hz

    @property
    def time_s(self) -> np.ndarray:
        """Time of each control sample from the start of the excited run, s."""
        return np.arange(self.n_samples) / self.control_hz

    def meta(self) -> dict[str, Any]:
        """JSON-ready scalars and lists (the scene as its resolved mapping)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in _ARRAYS}
        out["scene"] = self.scene.to_dict()
        return out

    def save(self, out_dir: str | Path) -> Path:
        """Write ``out_dir/result.npz`` and ``out_dir/scene.json`` atomically; returns the npz path."""
        out = Path(out_dir)
        npz = out / "result.npz"
        meta = self.meta()
        with atomic_path(npz) as tmp:  # long records on disk are copied block by block
            write_npz(tmp, {"meta": np.array(json.dumps(meta)), **{k: getattr(self, k) for k in _ARRAYS}})
        write_json(out / "scene.json", self.scene.to_dict())
        return npz

    @classmethod
    def load(cls, path: str | Path) -> SimResult:
        """Load from a run folder or a ``result.npz``.

        Raises
        ------
        FileNotFoundError
            No such file.
        ResultError
            A file that is not a whole result written by ``mslms run`` (truncated, corrupted, another
            program's, an inconsistent record): one line naming the file and what is wrong.
        """
        p = Path(path)
        if p.is_dir():
            p = p / "result.npz"
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such result file (expected a folder written by `mslms run`)")
        try:
            with np.load(p, allow_pickle=False) as z:
                missing = [k for k in ("meta", *_ARRAYS) if k not in z.files and k not in _OPTIONAL]
                if missing:
                    raise ResultError(f"{p}: not a result of `mslms run` (no {', '.join(missing)} in it)")
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in _ARRAYS if k in z.files}
        except ResultError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error, json.JSONDecodeError) as exc:
            raise ResultError(
                f"{p}: unreadable result file ({_reason(exc)}); rerun `mslms run` to write it again"
            ) from None
        try:
            if meta.get("drive_limits") is not None:
                meta["drive_limits"] = tuple(meta["drive_limits"])
            meta["lines"] = [tuple(x) for x in meta["lines"]]
            meta["scene"] = _saved_scene(meta["scene"], p)
            result = cls(**meta, **arrays)
        except SceneError as exc:
            raise ResultError(f"{p}: the scene saved in it is not valid ({exc})") from None
        except (KeyError, TypeError, AttributeError, ValueError) as exc:
            raise ResultError(f"{p}: not a result of `mslms run` (its metadata: {_reason(exc)})") from None
        result._check_consistent(p)
        return result

    def _check_consistent(self, where: Path) -> None:
        """The records agree with each other and with the metadata (a tampered or mixed file fails here)."""
        n = self.error.shape[0] if self.error.ndim == 2 else -1
        want = {
            "error": (n, len(self.error_names)),
            "drive": (n, len(self.actuator_names)),
            "reference": (n, len(self.reference_labels)),
            "excitation_n": (n,),
            "shaft_hz": (n,),
        }
        for k, shape in want.items():
            if getattr(self, k).shape != shape:
                raise ResultError(
                    f"{where}: {k} has shape {getattr(self, k).shape}, expected {shape} from the metadata"
                )
        if not 0 < self.n_off <= n or self.monitor.shape[1:] != (len(self.monitor_names),):
            raise ResultError(f"{where}: n_off = {self.n_off} or the monitor record does not fit {n} samples")


class ResultError(ValueError):
    """A result file that cannot be read back (the message is one line naming the file)."""


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _saved_scene(data: dict, where: Path) -> Scene:
    """The resolved scene a run saved (its own file path, if any, kept for error messages)."""
    data = {k: dict(v) for k, v in data.items()}
    head = data.get("scene", {})
    path = head.pop("path", "") or f"{where} (scene)"
    return scene_from_mapping(data, str(path))
