"""The control-rate records of one run: in memory when they are small, streamed to disk when they are long.

A run's records have a size known before it starts (ticks x channels).  Up to ``IN_MEMORY_BYTES`` they are
numpy arrays allocated once at their final size and filled chunk by chunk.  Past that, each is an ``.npy``
file in a scratch folder, written chunk by chunk and read back as a :class:`~mslms.core.arrays.DiskArray`:
the memory a run holds then does not grow with its length (the metrics, the figures and ``result.npz`` read
those files block by block).  The scratch folder is removed when the last array that reads it is gone, or
at once when the run is interrupted.
"""

from __future__ import annotations

import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

from ..core.arrays import NpyWriter
from ..piezo.stack import N_REC
from ..plant import MujocoPlant
from .loop import LoopRecord

IN_MEMORY_BYTES = 64 * 2**20  # records up to this size stay in memory; longer runs stream them to disk
_NAMES = ("error", "drive", "monitor", "reference", "excitation_n", "shaft_hz", "weights", "weight_index", "stack")


class _Scratch:
    """A temporary folder that lives as long as an array reading it (``weakref.finalize`` removes it)."""

    def __init__(self):
        self.path = Path(tempfile.mkdtemp(prefix="mslms-records-"))
        self.remove = weakref.finalize(self, shutil.rmtree, self.path, True)


class RunRecords:
    """Records of ``n`` ticks, filled chunk by chunk in tick order (see the module docstring).

    Parameters
    ----------
    n : int
        Ticks of the whole run (off and on windows).
    plant : MujocoPlant
    n_refs : int
        Reference channels.
    record_divider : int
        Monitor rows every ``record_divider`` ticks.
    ctrl : controller or None
        Its weights' size sets the snapshot width.
    n_on, every : int
        Ticks with control on, and ticks between weight snapshots.
    in_memory_bytes : int, optional
        The size up to which the records stay in memory (default ``IN_MEMORY_BYTES``).
    stacks : bool
        Keep the piezo stacks' record (``stack``: (n, M, N_REC) flattened to (n, M N_REC)); else no rows.
    """

    def __init__(
        self,
        n: int,
        plant: MujocoPlant,
        n_refs: int,
        record_divider: int,
        ctrl,
        n_on: int,
        every: int,
        in_memory_bytes: int | None = None,
        stacks: bool = False,
    ):
        in_memory_bytes = IN_MEMORY_BYTES if in_memory_bytes is None else in_memory_bytes
        n_w = -(-n_on // every) if ctrl is not None else 0
        self.shapes = {
            "error": (n, plant.n_err),
            "drive": (n, plant.n_act),
            "monitor": (-(-n // record_divider), len(plant.monitor_names)),
            "reference": (n, n_refs),
            "excitation_n": (n,),
            "shaft_hz": (n,),
            "weights": (n_w, np.size(ctrl.weights) if ctrl is not None else 0),
            "weight_index": (n_w,),
            "stack": (n if stacks else 0, plant.n_act * N_REC),
        }
        dtypes = {k: np.int64 if k == "weight_index" else np.float64 for k in _NAMES}
        size = sum(8 * int(np.prod(s)) for s in self.shapes.values())
        self.on_disk = size > in_memory_bytes
        self._scratch = _Scratch() if self.on_disk else None
        self._writers: dict[str, NpyWriter] = {}
        for k in _NAMES:
            if self.on_disk:
                self._writers[k] = NpyWriter(self._scratch.path / f"{k}.npy", self.shapes[k], dtypes[k])
            else:
                setattr(self, k, np.empty(self.shapes[k], dtype=dtypes[k]))
        self._rd = record_divider
        self._nw = 0
        self._off_error = None  # (a, b, rows): the error rows the watchdog reads, kept when on disk

    @staticmethod
    def bytes_per_tick(plant: MujocoPlant, n_refs: int, record_divider: int) -> float:
        return 8.0 * (plant.n_err + plant.n_act + len(plant.monitor_names) / record_divider + n_refs + 2)

    def _put(self, name: str, a: int, rows: np.ndarray) -> None:
        if self.on_disk:
            self._writers[name].write(rows)
        else:
            getattr(self, name)[a : a + rows.shape[0]] = rows

    def add(self, k0: int, seg: LoopRecord, reference, excitation_n, shaft_hz) -> None:
        """The records of ticks k0 .. k0 + m (the next ones in order)."""
        m = seg.error.shape[0]
        self._put("error", k0, seg.error)
        self._put("drive", k0, seg.drive)
        self._put("monitor", -(-k0 // self._rd), seg.monitor)
        self._put("reference", k0, reference)
        self._put("excitation_n", k0, excitation_n)
        self._put("shaft_hz", k0, shaft_hz)
        if self.shapes["stack"][0]:
            self._put("stack", k0, seg.stack.reshape(m, -1))
        self.add_weights(seg.weights, seg.weight_index)
        if self.on_disk and self._off_error is not None:
            a, b, rows = self._off_error
            lo, hi = max(a, k0), min(b, k0 + m)
            if lo < hi:
                rows[lo - a : hi - a] = seg.error[lo - k0 : hi - k0]

    def keep_error_rows(self, a: int, b: int) -> None:
        """Keep error rows a .. b in memory as they are added (for :meth:`error_rows` during the run)."""
        self._off_error = (a, b, np.empty((b - a, self.shapes["error"][1])))

    def error_rows(self, a: int, b: int) -> np.ndarray:
        """Error rows a .. b, already added."""
        if not self.on_disk:
            return self.error[a:b]
        ka, _, rows = self._off_error
        return rows[a - ka : b - ka]

    def add_weights(self, w: np.ndarray, index: np.ndarray) -> None:
        k = w.shape[0]
        if k == 0:
            return
        self._put("weights", self._nw, w)
        self._put("weight_index", self._nw, index)
        self._nw += k

    def finish(self) -> None:
        """Every row added: the disk records become readable arrays."""
        if self.on_disk:
            for k, w in self._writers.items():
                arr = w.close()
                arr.owner = self._scratch  # the folder lives while this array does
                setattr(self, k, arr)
            self._writers = {}
            self._off_error = None

    def discard(self) -> None:
        """An interrupted run: close and remove what was written."""
        for w in self._writers.values():
            w.abort()
        self._writers = {}
        if self._scratch is not None:
            self._scratch.remove()

    def weights_as(self, shape: tuple[int, ...]):
        """The weight snapshots (n_w, *shape): in memory (they are read whole by the figures)."""
        w = np.asarray(self.weights)
        return w.reshape((w.shape[0], *shape))
