"""The result of a scene run, with save/load (``result.npz`` plus the resolved scene as ``scene.json``)."""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ..core.arrays import write_npz
from ..core.atomic import atomic_path, write_json
from .scene import Scene, scene_from_mapping

_ARRAYS = ("error", "drive", "monitor", "reference", "excitation_n", "shaft_hz", "weights", "weight_index")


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
        """Load from a run folder or a ``result.npz``."""
        p = Path(path)
        if p.is_dir():
            p = p / "result.npz"
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such result file (expected a folder written by `mslms run`)")
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in _ARRAYS}
        if meta.get("drive_limits") is not None:
            meta["drive_limits"] = tuple(meta["drive_limits"])
        meta["lines"] = [tuple(x) for x in meta["lines"]]
        meta["scene"] = _saved_scene(meta["scene"], p)
        return cls(**meta, **arrays)


def _saved_scene(data: dict, where: Path) -> Scene:
    """The resolved scene a run saved (its own file path, if any, kept for error messages)."""
    data = {k: dict(v) for k, v in data.items()}
    head = data.get("scene", {})
    path = head.pop("path", "") or f"{where} (scene)"
    return scene_from_mapping(data, str(path))
