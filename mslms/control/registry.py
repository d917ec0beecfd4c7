"""Name -> controller class registry; a new algorithm is one module and one ``@register`` line."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .base import Controller

CONTROLLERS: dict[str, type[Controller]] = {}


def register(cls: type[Controller]) -> type[Controller]:
    """Class decorator: make ``cls`` findable by its ``name``."""
    if not cls.name or cls.name in CONTROLLERS:
        raise ValueError(f"controller name {cls.name!r} is empty or already registered")
    CONTROLLERS[cls.name] = cls
    return cls


def controller_names() -> list[str]:
    return list(CONTROLLERS)


def get_controller(name: str) -> type[Controller]:
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}") from None


def make_controller(name: str, n_refs: int = 1, n_act: int = 1, n_err: int = 1, **kwargs) -> Controller:
    """Build the controller registered as ``name`` (see :class:`mslms.control.base.Controller`)."""
    return get_controller(name)(n_refs, n_act, n_err, **kwargs)
