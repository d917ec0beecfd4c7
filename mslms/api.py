"""The testbed from Python: a scene, a run, a comparison, their files and figures, in a few calls.

What ``mslms run`` and ``mslms compare`` do, for a notebook or a script, through the same functions the
command line calls:

- :func:`load_scene`: a scene file or a shipped scene's name, with overrides and a controller choice routed
  as ``--set`` and ``--controller`` route them (:func:`mslms.testbed.scene.scene_from_mapping`);
- :func:`run`: one run of the scene's controller, a :class:`Run` (the records and their summary);
- :func:`compare`: one run per controller on one identified path, a :class:`Comparison`;
- :meth:`Run.save`, :meth:`Comparison.save`: the files (and figures) the commands write;
  :meth:`Run.figures`, :meth:`Comparison.figures`: the figures alone; :func:`load_run`: a saved run back.

Importing this module loads neither MuJoCo nor matplotlib: they load when a scene runs or a figure is drawn.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .testbed.scene import Scene
from .testbed.scene import load_scene as _load_scene

if TYPE_CHECKING:
    from .testbed.results import SimResult

__all__ = ["Comparison", "Run", "compare", "load_run", "load_scene", "run"]

Overrides = Mapping[str, Any] | Iterable[tuple[str, Any]]


def load_scene(scene: str | Path, overrides: Overrides | None = None, controller: str | None = None) -> Scene:
    """A scene, validated, with ``overrides`` and ``controller`` applied as the command line applies them.

    Parameters
    ----------
    scene : str or Path
        A scene file (TOML, or a run's ``scene.json``) or a shipped scene's name (``"bench_strut"``).
    overrides : mapping or iterable of (key, value), optional
        ``{"sim.on_s": 1.0, "controller.mu": 1e-6}``: what ``--set SECTION.KEY=VALUE`` sets, with Python
        values in place of TOML ones.
    controller : str, optional
        What ``--controller`` chooses (``"off"`` or a registered name); ``controller.KEY`` overrides of its
        parameters apply to it.

    Returns
    -------
    Scene

    Raises
    ------
    mslms.testbed.scene.SceneError
        A bad file, key or value (one line naming the key, the value and what is valid).
    """
    pairs = list(overrides.items()) if isinstance(overrides, Mapping) else list(overrides or ())
    return _load_scene(scene, pairs, controller)


def _checked_out(out: str | Path, scene: Scene, overwrite: bool) -> Path:
    """``out`` as a folder the results of ``scene`` may be written into (see :mod:`mslms.core.atomic`)."""
    from .core.atomic import check_output_dir, check_output_scene

    out = check_output_dir(out, option="out")
    check_output_scene(out, scene.name, overwrite, option="out")
    return out


@dataclass
class Run:
    """One run: its records and their summary (``mslms run``'s ``result.npz`` and ``summary.json``).

    Attributes
    ----------
    result : mslms.testbed.results.SimResult
        Every recorded channel (``result.error`` (n, L), ``result.drive`` (n, M), ...) and the resolved scene.
    summary : dict
        The metrics: ``scene``, ``controller``, ``diverged``, ``tones`` (attenuation per sensor, dB),
        ``broadband_attenuation_db``, ``convergence_time_s``, ``effort``, ``sim``, ... (the README's list).
    """

    result: SimResult
    summary: dict

    @property
    def scene(self) -> Scene:
        """The resolved scene the run ran."""
        return self.result.scene

    def table(self) -> str:
        """The per-tone attenuation table ``mslms run`` prints."""
        from .testbed.evaluate import tone_table

        return tone_table(self.summary)

    def figures(self, out: str | Path) -> list[Path]:
        """Write the run's figures (``spectra.png``, ``switch_on.png``, ...) into ``out``; their paths."""
        from .plots.run_figures import write_run_figures

        return write_run_figures(self.result, self.summary, Path(out))

    def save(self, out: str | Path, figures: bool = True, overwrite: bool = False) -> list[Path]:
        """Write what ``mslms run`` writes into folder ``out``: ``result.npz``, ``scene.json``,
        ``summary.json`` and (with ``figures``) the figures, whose paths it returns.

        A folder that holds another scene's results is refused (ValueError) unless ``overwrite``.
        """
        from .core.atomic import write_json

        out = _checked_out(out, self.scene, overwrite)
        self.result.save(out)
        write_json(out / "summary.json", self.summary)
        return self.figures(out) if figures else []


@dataclass
class Comparison:
    """One run per controller of one scene (``mslms compare``); ``comparison["fxlms"]`` is that :class:`Run`.

    Attributes
    ----------
    scene : Scene
        The scene compared (each run's own, with its controller, is ``results[name].scene``).
    results : dict of str to SimResult
        Per controller, in the order asked.
    summaries : dict of str to dict
        Per controller, the run's summary (as :attr:`Run.summary`).
    """

    scene: Scene
    results: dict[str, SimResult]
    summaries: dict[str, dict]

    def __getitem__(self, name: str) -> Run:
        return Run(self.results[name], self.summaries[name])

    def table(self) -> str:
        """The table ``mslms compare`` prints (mean over the sensors / worst sensor, per controller)."""
        from .testbed.evaluate import compare_table

        return compare_table(self.summaries)

    def figures(self, out: str | Path) -> list[Path]:
        """Write the overlay figures into ``out``; their paths."""
        from .plots.compare_figures import write_compare_figures

        return write_compare_figures(self.results, self.summaries, Path(out))

    def save(self, out: str | Path, figures: bool = True, overwrite: bool = False) -> list[Path]:
        """Write what ``mslms compare`` writes into folder ``out``: ``compare.json`` (``scene`` and the
        ``controllers``' summaries) and (with ``figures``) the figures, whose paths it returns."""
        from .core.atomic import write_json

        out = _checked_out(out, self.scene, overwrite)
        write_json(out / "compare.json", {"scene": self.scene.name, "controllers": self.summaries})
        return self.figures(out) if figures else []


def run(scene: Scene, progress: bool = False) -> Run:
    """Run ``scene`` (identify its control path, the control-off window, then control on) and summarise it.

    The summary is computed before anything is returned, so a run whose metrics cannot be computed raises
    here (ValueError, one line) and nothing is written.
    """
    from .testbed.evaluate import summarize
    from .testbed.testbed import Testbed

    result = Testbed(scene).run(progress=progress)
    return Run(result, summarize(result))


def compare(scene: Scene, controllers: Iterable[str], progress: bool = False, workers: int | None = None) -> Comparison:
    """Run ``scene`` once per controller (``off`` included if named) on one control path identified first.

    ``workers``: runs side by side (default one per core; 1: one after the other; the same bits either way).
    Every name is checked before anything runs.
    """
    from .testbed.evaluate import summarize
    from .testbed.testbed import Testbed

    results = Testbed(scene).compare(list(controllers), progress=progress, workers=workers)
    return Comparison(scene, results, {name: summarize(r) for name, r in results.items()})


def load_run(folder: str | Path) -> Run:
    """A run saved by :meth:`Run.save` or ``mslms run`` (its folder or its ``result.npz``): the records,
    and the ``summary.json`` beside them (computed from the records when there is none)."""
    from .testbed.evaluate import summarize
    from .testbed.results import SimResult

    result = SimResult.load(folder)
    path = Path(folder)
    path = (path.parent if path.suffix == ".npz" else path) / "summary.json"
    summary = json.loads(path.read_text()) if path.is_file() else summarize(result)
    return Run(result, summary)
