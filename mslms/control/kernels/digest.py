"""The kernel package's source digest, written into every module that compiles code from another one.

numba's cache (``cache=True``) keys a compiled function on its own source file: its modification time and
size.  A function that calls into another module of this package compiles that code in (inlined, or linked
from the callee's compiled form), and numba does not follow the call: after an edit to ``feedforward.py``
alone, the cached ``tick._output`` would still be loaded, with the old feedforward rule inside.  So each
module with compiled code carries the digest of the whole package's source (a line ``KERNELS_DIGEST = "..."``;
the closed loop's ``mslms/testbed/loop_kernel.py`` too).  An edit anywhere changes the digest, and writing
it (``python -m mslms.control.kernels.digest --write``) changes every such file, so numba compiles them
again.  ``tests/test_compiled_loop.py`` fails while a digest line is stale.
"""

from __future__ import annotations

import hashlib
import re
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
#: the consumers outside the package: they compile the package's kernels into their own
CONSUMERS = (PACKAGE.parents[1] / "testbed" / "loop_kernel.py",)
#: the package's Python-side modules: no compiled code, so they are not part of the digest (an edit there
#: compiles nothing again)
PYTHON_SIDE = ("__init__.py", "buffers.py", "digest.py", "supervision.py")
_LINE = re.compile(rb'^KERNELS_DIGEST = "[0-9a-f]*"', re.MULTILINE)
_BLANK = b'KERNELS_DIGEST = ""'


def package_digest() -> str:
    """sha256 (first 16 hex digits) of the package's compiled modules in name order, their digest lines blanked."""
    h = hashlib.sha256()
    for path in _modules():
        h.update(path.name.encode() + b"\0" + _LINE.sub(_BLANK, path.read_bytes()) + b"\0")
    return h.hexdigest()[:16]


#: compiled modules outside the package that the closed loop compiles in too (the piezo stacks)
COMPILED_ELSEWHERE = tuple(PACKAGE.parents[1] / "piezo" / name for name in ("hysteresis.py", "stack.py"))


def _modules() -> list[Path]:
    return [p for p in sorted(PACKAGE.glob("*.py")) if p.name not in PYTHON_SIDE] + list(COMPILED_ELSEWHERE)


def carriers() -> list[Path]:
    """Every file that carries the digest line: the package's modules that have one, and the consumers."""
    return [p for p in _modules() if _LINE.search(p.read_bytes())] + list(CONSUMERS)


def stale() -> list[Path]:
    """The carriers whose digest line is not the package's digest now."""
    want = f'KERNELS_DIGEST = "{package_digest()}"'.encode()
    return [p for p in carriers() if _LINE.search(p.read_bytes()).group(0) != want]


def write() -> list[Path]:
    """Write the present digest into every stale carrier; the files written."""
    want = f'KERNELS_DIGEST = "{package_digest()}"'.encode()
    out = stale()
    for p in out:
        p.write_bytes(_LINE.sub(want, p.read_bytes(), count=1))
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args == ["--write"]:
        for p in write():
            print(f"wrote {p}")
        return 0
    bad = stale()
    for p in bad:
        print(f"stale kernels digest: {p} (run python -m mslms.control.kernels.digest --write)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
