"""Atomic writes: a result file is either the old one or the complete new one, never half written."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

_UMASK = os.umask(0)  # read the process umask once (mkstemp creates files 0600)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, allow_nan=False) + "\n")


def check_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Check, before any work is done, that ``path`` can become an output folder: it is a folder or does not
    exist yet, and its nearest existing ancestor is a writable folder.  Creates nothing.

    Raises
    ------
    ValueError
        One line naming ``option``, the path and what is wrong.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{option} {p}: exists and is not a folder; name a folder (new or existing)")
    probe = p if p.exists() else p.absolute().parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"{option} {p}: {probe} is a file, not a folder, so {p} cannot be created")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {p}: {probe} is not writable")
    return p
