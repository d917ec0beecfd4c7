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


def controller_needs(cls: type[Controller]) -> frozenset[str]:
    """What a caller must give controller class ``cls`` beyond its parameters, read from the class itself
    (the one place that knows it; callers never test names):

    - ``"path"``: a :class:`~mslms.control.paths.ControlPath` model (filtered references, the direction of
      sliding-mode feedback, the ARX model of MPSMC when none is given);
    - ``"filtered"``: it has the ``filtered`` option (the filtered-reference choice of a scene applies);
    - ``"model"``: an :class:`~mslms.control.paths.ARXModel` of the path (its feedback is model based);
    - ``"lines"``: the disturbance's line frequencies, those the feedforward cancels and the control rate
      (``lines_hz``, ``feedforward_hz``, ``fs_hz``: a model-based feedback that can predict known lines).
    """
    from dataclasses import fields

    from .kernels.codes import FeedbackLaw

    needs = set()
    has_filtered = "filtered" in {f.name for f in fields(cls.Params)}
    if cls.needs_path or has_filtered or cls.fb_law != FeedbackLaw.NONE:
        needs.add("path")
    if has_filtered:
        needs.add("filtered")
    if cls.fb_law == FeedbackLaw.MPSMC:
        needs.add("model")
        needs.add("lines")
    return frozenset(needs)


def uses_path_model(cls: type[Controller], filtered: bool = False) -> bool:
    """Whether controller class ``cls`` (with the ``filtered`` option as given) acts through a path model: a
    filtered reference or model-based feedback (what online path identification can refresh)."""
    from .kernels.codes import FeedbackLaw, FeedforwardRule

    return cls.fb_law != FeedbackLaw.NONE or (cls.needs_path and cls.ff_rule != FeedforwardRule.NONE) or bool(filtered)


def filters_reference(cls: type[Controller], filtered: bool = False) -> bool:
    """Whether controller class ``cls`` (with the ``filtered`` option as given) filters its reference through
    the path model (what its ``reference_filter`` parameter chooses the form of)."""
    from .kernels.codes import FeedforwardRule

    return cls.ff_rule != FeedforwardRule.NONE and (cls.needs_path or bool(filtered))


def model_based(name: str) -> bool:
    """Whether controller ``name`` has model-based (MPSMC) feedback, whose loop ``mslms design`` analyses."""
    return "model" in controller_needs(get_controller(name))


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
