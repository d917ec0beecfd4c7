"""No import circle between two files of the package, lazy (function-level) imports included.

A lazy import hides a circle from the interpreter, not from the reader: the two modules still need each
other.  The graph here has one node per module under ``mslms/`` and an edge for every import found anywhere
in its file (module level, inside functions, under ``TYPE_CHECKING``), relative imports resolved; ``from P
import name`` leads to ``P.name`` when that is a module, else to ``P``.  Importing a module runs its
packages' ``__init__`` too, but that is not an edge: a package's ``__init__`` importing its own modules is no
circle.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: circles allowed, each a frozenset of the modules on it: none
ALLOWED_CIRCLES: set[frozenset[str]] = set()


def module_files() -> dict[str, Path]:
    """Module name -> file, for every ``.py`` under ``mslms/`` (a package by its ``__init__.py``)."""
    out = {}
    for path in sorted((REPO / "mslms").rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports_of(module: str, path: Path, modules) -> set[str]:
    """The modules of ``modules`` that ``path`` (module ``module``) imports, at any depth of the file."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # from .x / from .. : relative to the importing module's package
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                if f"{target}.{a.name}" in modules:
                    out.add(f"{target}.{a.name}")
                elif target in modules:
                    out.add(target)
    out.discard(module)
    return out


def import_graph() -> dict[str, set[str]]:
    modules = module_files()
    return {m: imports_of(m, p, modules) for m, p in modules.items()}


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan), each a set of modules that all
    import one another, directly or through the others."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(frozenset(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_lazy_and_relative_imports():
    """The parser's own check: known edges, one of them only inside a function body."""
    g = import_graph()
    assert "mslms.testbed.loop" in g["mslms.testbed.testbed"]  # from .loop import ClosedLoop
    assert "mslms.testbed.records" in g["mslms.testbed.testbed"]  # from . import records: the module
    assert "mslms.control.kernels" in g["mslms.testbed.design"]  # from ..control import kernels as K
    assert "mslms.testbed.evaluate" in g["mslms.testbed.testbed"]  # lazy: inside Testbed._passive_after


def test_no_import_circle_between_files():
    found = circles(import_graph())
    unexpected = [sorted(c) for c in found if c not in ALLOWED_CIRCLES]
    assert not unexpected, "import circles between files: " + "; ".join(" <-> ".join(c) for c in unexpected)
