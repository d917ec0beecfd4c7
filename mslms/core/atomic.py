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


#: the files a command of this package writes that say which scene they are of
RESULT_FILES = (
    "scene.json",
    "summary.json",
    "compare.json",
    "transmissibility.json",
    "identification.json",
    "design.json",
)


def results_scene(path: str | os.PathLike) -> tuple[str, str] | None:
    """(file, scene name) of the first result file in folder ``path`` that names its scene; None when the
    folder holds none.  A result file that cannot be read gives its file and ``"?"``."""
    p = Path(path)
    if not p.is_dir():
        return None
    for name in RESULT_FILES:
        f = p / name
        if not f.is_file():
            continue
        try:
            data = json.loads(f.read_text())
            head = data.get("scene") if isinstance(data, dict) else None
            scene = head.get("name") if isinstance(head, dict) else head
        except (OSError, ValueError, UnicodeDecodeError):
            return name, "?"
        if isinstance(scene, str):
            return name, scene
        return name, "?"
    return None


def check_output_scene(path: str | os.PathLike, scene: str, overwrite: bool = False, option: str = "--out") -> None:
    """Refuse (before any work) to write the results of scene ``scene`` into a folder that holds another
    scene's results (or result files it cannot read), unless ``overwrite``: a rerun of the same scene
    replaces its own files, another scene's are never mixed in silently.

    Raises
    ------
    ValueError
        One line naming ``option``, the folder, the file and the two scenes.
    """
    found = results_scene(path)
    if found is None or overwrite or found[1] == scene:
        return
    file, other = found
    what = f"the results of scene {other!r}" if other != "?" else "a result file that cannot be read"
    raise ValueError(
        f"{option} {path}: holds {what} ({file}), not of {scene!r}; name another folder or add --overwrite"
    )


class OutputLock:
    """An output folder taken by one live process: a lock file named after the folder's absolute path in the
    temp folder (``TMPDIR``), holding the process id, so that nothing is created beside the results before a
    command has checked its input.  A lock whose process is gone (killed) is taken over.

    Use as a context manager; :class:`ValueError` (one line naming the folder and the process) when another
    live process holds it.
    """

    def __init__(self, path: str | os.PathLike, option: str = "--out"):
        import hashlib

        self.folder = Path(path).absolute()
        digest = hashlib.sha1(str(self.folder).encode()).hexdigest()[:16]
        self.file = Path(tempfile.gettempdir()) / f"mslms-out-{digest}.lock"
        self.option = option
        self._held = False

    def __enter__(self) -> OutputLock:
        for _ in range(2):
            try:
                fd = os.open(self.file, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = _lock_pid(self.file)
                if pid is not None and pid != os.getpid() and _alive(pid):
                    raise ValueError(
                        f"{self.option} {self.folder}: in use by another mslms process (pid {pid}, lock "
                        f"{self.file}); wait for it or name another folder"
                    ) from None
                self.file.unlink(missing_ok=True)  # its process is gone: a stale lock
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n{self.folder}\n")
            self._held = True
            return self
        raise ValueError(f"{self.option} {self.folder}: could not take its lock {self.file}")

    def __exit__(self, *exc) -> None:
        if self._held:
            self.file.unlink(missing_ok=True)
            self._held = False


def _lock_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True
