"""The layers the docs claim, checked in fresh interpreters: what each package may load, and no cycles."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("numba", "mujoco", "matplotlib", "viser")

#: package -> heavy modules it must not load when imported on its own
FORBIDDEN = {
    "mslms.core": HEAVY,
    "mslms.metrics": HEAVY,
    "mslms.signals": HEAVY,
    "mslms.control": ("mujoco", "matplotlib", "viser"),
    "mslms.piezo": ("mujoco", "matplotlib", "viser"),
    "mslms.paper": ("mujoco", "matplotlib", "viser"),
    "mslms.testbed.scene": ("mujoco", "matplotlib", "viser"),
    "mslms.testbed.identification_file": HEAVY,  # reading a run's identification back is NumPy only
    "mslms.api": ("mujoco", "matplotlib", "viser"),  # they load when a scene runs or a figure is drawn
}


@pytest.mark.parametrize("package", list(FORBIDDEN))
def test_import_loads_no_forbidden_module(package):
    mods = FORBIDDEN[package]
    code = (
        f"import sys, {package}; bad = [m for m in {mods!r} if m in sys.modules "
        "or any(k.startswith(m + '.') for k in sys.modules)]; print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"import {package} loaded: {out.stdout.strip()}"


def _imports(path: Path, module: str) -> set[str]:
    """The mslms modules ``path`` (module ``module``) imports, at any depth of the file."""
    pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.startswith("mslms"):
                out.add(target)
                out |= {f"{target}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("mslms")}
    return out


def test_no_import_cycles_between_packages():
    """Package-level graph (mslms.X -> mslms.Y when a module of X imports one of Y), lazy imports included:
    it must be acyclic, so the layers can be read bottom up."""
    files = {p: ".".join(p.relative_to(REPO).with_suffix("").parts) for p in (REPO / "mslms").rglob("*.py")}

    def package(mod: str) -> str:
        parts = mod.split(".")
        return ".".join(parts[:2]) if len(parts) > 1 else parts[0]

    graph: dict[str, set[str]] = {}
    for path, mod in files.items():
        mod = mod.removesuffix(".__init__")
        src = package(mod)
        for t in _imports(path, mod):
            dst = package(t)
            if dst != src and dst != "mslms":
                graph.setdefault(src, set()).add(dst)
    seen, stack = set(), []

    def visit(n):
        if n in stack:
            raise AssertionError("import cycle: " + " -> ".join([*stack[stack.index(n) :], n]))
        if n in seen:
            return
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            visit(m)
        stack.pop()
        seen.add(n)

    for n in sorted(graph):
        visit(n)
