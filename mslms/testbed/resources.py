"""Where the shipped models and scenes are: inside the installed package (``mslms/models``,
``mslms/scenes``, from a wheel) or, in a source checkout, the repository's top-level ``models/`` and
``scenes/`` folders.  Scenes are found by path or by name; a scene's model by its path relative to the
scene, to the folder above it (the repository layout), to the working folder, or else by its file name
among the shipped models."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]  # the mslms package folder


def data_dir(kind: str) -> Path:
    """The folder of the shipped ``kind`` ("models" or "scenes")."""
    packaged = _PACKAGE / kind
    return packaged if packaged.is_dir() else _PACKAGE.parent / kind


def shipped_scenes() -> list[Path]:
    """The shipped scene files, sorted by name."""
    return sorted(data_dir("scenes").glob("*.toml"))


def shipped_models() -> list[Path]:
    return sorted(data_dir("models").glob("*.xml"))


def find_scene(ref: str | Path) -> Path | None:
    """The scene file ``ref`` names: an existing file, else a shipped scene by name (``gearbox_mesh`` or
    ``gearbox_mesh.toml``); None when neither exists."""
    p = Path(ref)
    if p.is_file():
        return p
    if p.parent == Path(".") and p.suffix in ("", ".toml"):
        shipped = data_dir("scenes") / f"{p.stem}.toml"
        if shipped.is_file():
            return shipped
    return None


def find_model(ref: str | Path, scene_path: str | Path | None = None) -> Path:
    """The model file a scene names (see the module docstring); ``ref`` itself when nothing exists, so that
    the error names what the scene said."""
    p = Path(ref)
    if p.is_absolute():
        return p
    bases = []
    if scene_path:
        here = Path(scene_path).resolve().parent
        bases += [here, here.parent]
    bases.append(Path.cwd())
    for base in bases:
        if (base / p).is_file():
            return base / p
    shipped = data_dir("models") / p.name
    return shipped if shipped.is_file() else p
