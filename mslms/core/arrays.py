"""Records too long to hold in memory: ``.npy`` files written row block by row block, read back by slices.

A long run writes its control-rate records with :class:`NpyWriter` (the header first, for the final shape,
then the rows in order: nothing is mapped, so the process keeps only the block it writes) and reads them as
:class:`DiskArray`, whose row slices are read from the file on demand (``np.fromfile`` at an offset: the
pages go to the page cache, not into the process).  :func:`row_blocks` walks an ndarray or a DiskArray in
bounded blocks; the metrics use it to reduce a long record without loading it.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

BLOCK_ROWS = 1 << 16  # rows per block when a long record is reduced or copied


class NpyWriter:
    """Write an ``.npy`` file of known final ``shape`` (rows first) row block by row block.

    Parameters
    ----------
    path : path
    shape : tuple of int
        Final shape; the rows written must add up to ``shape[0]``.
    dtype : numpy dtype
    """

    def __init__(self, path, shape: tuple[int, ...], dtype=np.float64):
        self.path = Path(path)
        self.shape = tuple(int(s) for s in shape)
        self.dtype = np.dtype(dtype)
        self._rows = 0
        self._fh = open(self.path, "wb")  # closed by close()
        header = {"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False, "shape": self.shape}
        np.lib.format.write_array_header_2_0(self._fh, header)

    def write(self, rows: np.ndarray) -> None:
        """Append ``rows`` (k, *shape[1:])."""
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        if rows.shape[1:] != self.shape[1:] or self._rows + rows.shape[0] > self.shape[0]:
            raise ValueError(
                f"{self.path.name}: rows of shape {rows.shape} do not fit {self.shape} at row {self._rows}"
            )
        self._fh.write(rows.tobytes())
        self._rows += rows.shape[0]

    def abort(self) -> None:
        """Close the file without the check that every row was written (an interrupted run)."""
        self._fh.close()

    def close(self) -> DiskArray:
        """Close the file (every row must have been written); the array for reading."""
        self._fh.close()
        if self._rows != self.shape[0]:
            raise ValueError(f"{self.path.name}: {self._rows} rows written of {self.shape[0]}")
        return DiskArray(self.path)


class DiskArray:
    """A C-order ``.npy`` file read by row slices.

    Supports ``shape``, ``dtype``, ``ndim``, ``len()``, ``x[a:b]``, ``x[a:b, ...]``, ``x[i]`` (reads only those
    rows) and ``np.asarray(x)`` (reads everything: for short records only).
    """

    def __init__(self, path):
        self.path = Path(path)
        with open(self.path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, fortran, dtype = read(fh)
            self._offset = fh.tell()
        if fortran:
            raise ValueError(f"{self.path}: a Fortran-order array cannot be read by rows")
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self._row_items = int(np.prod(self.shape[1:], dtype=np.int64))

    def rows_from(self, a: int) -> DiskArray:
        """A view of rows a .. len (no data read)."""
        a = min(max(0, int(a)), self.shape[0])
        view = object.__new__(DiskArray)
        view.path, view.dtype, view._row_items = self.path, self.dtype, self._row_items
        view._offset = self._offset + a * self._row_items * self.dtype.itemsize
        view.shape = (self.shape[0] - a, *self.shape[1:])
        view.owner = getattr(self, "owner", None)
        return view

    @property
    def ndim(self) -> int:
        return len(self.shape)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def __len__(self) -> int:
        return self.shape[0]

    def rows(self, a: int, b: int) -> np.ndarray:
        """Rows a .. b (0 <= a <= b <= len) as a new array."""
        n = max(0, b - a)
        out = np.fromfile(
            self.path,
            dtype=self.dtype,
            count=n * self._row_items,
            offset=self._offset + a * self._row_items * self.dtype.itemsize,
        )
        return out.reshape((n, *self.shape[1:]))

    def __getitem__(self, key):
        first, rest = (key[0], key[1:]) if isinstance(key, tuple) else (key, ())
        if isinstance(first, slice):
            a, b, step = first.indices(self.shape[0])
            if step < 0:
                raise IndexError("DiskArray: negative slice steps are not supported")
            block = self.rows(a, max(a, b))[::step]
            return block[(slice(None), *rest)] if rest else block
        if isinstance(first, (int, np.integer)):
            i = int(first) + (self.shape[0] if first < 0 else 0)
            if not 0 <= i < self.shape[0]:
                raise IndexError(f"index {first} is out of bounds for {self.shape[0]} rows")
            row = self.rows(i, i + 1)[0]
            return row[rest] if rest else row
        raise IndexError(f"DiskArray: rows are read by int or slice, got {type(first).__name__}")

    def __array__(self, dtype=None, copy=None):
        x = self.rows(0, self.shape[0])
        return x if dtype is None else x.astype(dtype, copy=False)


def tail_rows(x, a: int):
    """Rows a .. len of an ndarray (a view) or a DiskArray (a view, nothing read)."""
    return x.rows_from(a) if isinstance(x, DiskArray) else x[a:]


def max_value(x) -> float:
    """The largest element of an ndarray or a DiskArray (read block by block)."""
    if not isinstance(x, DiskArray):
        return float(np.max(x))
    return max(float(np.max(block)) for _, block in row_blocks(x))


def row_blocks(x, start: int = 0, stop: int | None = None, rows: int = BLOCK_ROWS) -> Iterator[tuple[int, np.ndarray]]:
    """(first row, block) over rows start .. stop of an ndarray or DiskArray, ``rows`` at a time."""
    stop = len(x) if stop is None else stop
    for a in range(start, stop, rows):
        yield a, np.asarray(x[a : min(stop, a + rows)])


def write_npz(path, arrays: dict[str, object], compress: bool = True) -> None:
    """An ``.npz`` (what ``np.load`` reads) of ndarrays and DiskArrays, the long ones copied block by block."""
    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=mode, allowZip64=True) as zf:
        for name, x in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                if isinstance(x, DiskArray):
                    header = {"descr": np.lib.format.dtype_to_descr(x.dtype), "fortran_order": False, "shape": x.shape}
                    np.lib.format.write_array_header_2_0(fh, header)
                    for _, block in row_blocks(x):
                        fh.write(block.tobytes())
                else:
                    np.lib.format.write_array(fh, np.asanyarray(x), allow_pickle=False)
