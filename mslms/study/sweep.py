"""The points of a study: grids, Monte Carlo draws and controllers, expanded, identified and validated.

Syntax (the values of ``--grid`` and ``--set`` are TOML values, as ``mslms run --set`` reads them; a bare word
is a string):

- ``--grid SECTION.KEY=V1,V2,...`` one axis of the cartesian product (commas inside ``[...]`` or quotes do
  not split: ``excitation.harmonic_amplitudes_n=[200,60],[100,30]``), or ``SECTION.KEY=linspace(A,B,N)``
  for N evenly spaced numbers from A to B;
- ``--random SECTION.KEY=DIST`` with DIST one of ``uniform(A,B)``, ``loguniform(A,B)`` (0 < A < B; the log
  is uniform), ``normal(MU,SIGMA)`` and ``randint(A,B)`` (integers A..B, both included), drawn ``--samples``
  times from ``--seed``.  Each key has its own stream (seeded by the seed and the key), so adding a random
  parameter leaves the draws of the others unchanged;
- ``--controllers A,B,...``: every point once per controller, as ``mslms run --controller`` runs it;
- ``--cases FILE``: a TOML file of ``[[case]]`` tables, each a set of ``"SECTION.KEY" = value`` overrides
  that go together (a fault's target, channel, kind and value; a plant change's kind and target), one point
  per case; a shipped study is found by name (``plant_changes``: ``scenes/studies/plant_changes.toml``).

The points are the product of the cases, the grid points, the draws (the same draws for every grid point:
common random numbers) and the controllers.  A point's id is a hash of its overrides and controller, so the same command
finds the same points again (resume).
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
import zlib
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from ..testbed.resources import data_dir, find_scene
from ..testbed.scene import Scene, load_scene, scene_from_mapping

MAX_POINTS = 100_000
DISTRIBUTIONS = ("uniform(A,B)", "loguniform(A,B)", "normal(MU,SIGMA)", "randint(A,B)")
_CALL = re.compile(r"^\s*([A-Za-z_]\w*)\s*\((.*)\)\s*$", re.S)


def parse_value(raw: str) -> Any:
    """A TOML value (``0.02``, ``true``, ``[1, 2]``, ``"x"``); anything else is the bare string (as ``--set``
    reads it: ``nan`` and ``inf`` are words, never numbers)."""
    raw = raw.strip()
    if raw.lstrip("+-") in ("nan", "inf"):
        return raw
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def split_top_level(text: str) -> list[str]:
    """``text`` split at the commas outside brackets and quotes."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def _split_key(option: str, text: str, example: str) -> tuple[str, str]:
    key, sep, rest = text.partition("=")
    key = key.strip()
    section, _, name = key.partition(".")
    if not sep or not section or not name:
        raise ValueError(f"{option} {text!r}: expects SECTION.KEY={example}")
    return key, rest


def _numbers(option: str, text: str, args: str, n: int, what: str) -> list[float]:
    parts = [p.strip() for p in args.split(",")]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != n or not all(np.isfinite(vals)):
        raise ValueError(f"{option} {text}: expects {what} with {n} finite numbers")
    return vals


@dataclass(frozen=True)
class Axis:
    """One ``--grid`` axis: a key and its values."""

    key: str
    values: tuple

    @classmethod
    def parse(cls, text: str) -> Axis:
        """``SECTION.KEY=V1,V2,...`` or ``SECTION.KEY=linspace(A,B,N)``."""
        key, rest = _split_key("--grid", text, "V1,V2,... or SECTION.KEY=linspace(A,B,N)")
        call = _CALL.match(rest)
        if call and call.group(1) == "linspace":
            a, b, n = _numbers("--grid", text, call.group(2), 3, "linspace(A,B,N)")
            if n != int(n) or n < 1:
                raise ValueError(f"--grid {text}: linspace(A,B,N) needs an integer N >= 1, got {n:g}")
            return cls(key, tuple(float(v) for v in np.linspace(a, b, int(n))))
        if not rest.strip():
            raise ValueError(f"--grid {text!r}: no values; give SECTION.KEY=V1,V2,... or SECTION.KEY=linspace(A,B,N)")
        items = split_top_level(rest)
        if any(not s.strip() for s in items):
            raise ValueError(f"--grid {text!r}: an empty value between commas; give SECTION.KEY=V1,V2,...")
        values = tuple(parse_value(s) for s in items)
        if len({_canonical(v) for v in values}) != len(values):
            raise ValueError(f"--grid {text}: a value is repeated; each value of an axis once")
        return cls(key, values)


@dataclass(frozen=True)
class Distribution:
    """One ``--random`` parameter: a key and a distribution (see the module docstring)."""

    key: str
    kind: str
    a: float
    b: float
    text: str = field(default="", compare=False)

    @classmethod
    def parse(cls, text: str) -> Distribution:
        key, rest = _split_key("--random", text, "DIST, e.g. plant.mass_scale=uniform(0.8,1.2)")
        call = _CALL.match(rest)
        valid = ", ".join(DISTRIBUTIONS)
        if not call:
            raise ValueError(f"--random {text}: {rest.strip()!r} is not a distribution; valid: {valid}")
        kind = call.group(1)
        if kind not in ("uniform", "loguniform", "normal", "randint"):
            raise ValueError(f"--random {text}: unknown distribution {kind!r}; valid: {valid}")
        what = {"uniform": "uniform(A,B)", "loguniform": "loguniform(A,B)", "normal": "normal(MU,SIGMA)"}
        a, b = _numbers("--random", text, call.group(2), 2, what.get(kind, "randint(A,B)"))
        if kind == "uniform" and not a < b:
            raise ValueError(f"--random {text}: uniform(A,B) needs A < B")
        if kind == "loguniform" and not 0 < a < b:
            raise ValueError(f"--random {text}: loguniform(A,B) needs 0 < A < B")
        if kind == "normal" and not b > 0:
            raise ValueError(f"--random {text}: normal(MU,SIGMA) needs SIGMA > 0")
        if kind == "randint" and (a != int(a) or b != int(b) or a > b):
            raise ValueError(f"--random {text}: randint(A,B) needs integers A <= B")
        return cls(key, kind, a, b, text=f"{key}={kind}({a:g},{b:g})")

    def draw(self, n: int, seed: int) -> list:
        """``n`` draws from the stream of this key (seeded by ``seed`` and the key): plain Python numbers."""
        rng = np.random.default_rng([seed, zlib.crc32(self.key.encode())])
        if self.kind == "uniform":
            x = rng.uniform(self.a, self.b, n)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(np.log(self.a), np.log(self.b), n))
        elif self.kind == "normal":
            x = rng.normal(self.a, self.b, n)
        else:
            return [int(v) for v in rng.integers(int(self.a), int(self.b), n, endpoint=True)]
        return [float(v) for v in x]


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class Point:
    """One run of a study: the scene's overrides (``section.key``, value) and the controller (None: the
    scene's own, with the overrides as ``--set`` applies them)."""

    overrides: tuple[tuple[str, Any], ...]
    controller: str | None = None

    @property
    def id(self) -> str:
        """12 hex digits of a hash of the overrides (in key order) and the controller: stable across runs."""
        text = _canonical({"controller": self.controller, "overrides": sorted(map(list, self.overrides))})
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def label(self) -> str:
        """``key=value ...`` and the controller, for messages."""
        parts = [f"{k}={_canonical(v)}" for k, v in self.overrides]
        if self.controller is not None:
            parts.append(f"controller {self.controller}")
        return ", ".join(parts) or "the scene as it is"


def find_cases(ref: str) -> Path:
    """The cases file ``ref`` names: an existing file, else a shipped study by name (``plant_changes`` or
    ``plant_changes.toml`` in ``scenes/studies``)."""
    p = Path(ref)
    if p.is_file():
        return p
    shipped = data_dir("scenes") / "studies" / f"{p.stem}.toml"
    if p.parent == Path(".") and p.suffix in ("", ".toml") and shipped.is_file():
        return shipped
    names = ", ".join(sorted(q.stem for q in (data_dir("scenes") / "studies").glob("*.toml")))
    raise ValueError(f"--cases {ref}: no such file, and no shipped study of that name (shipped: {names or 'none'})")


def load_cases(ref: str) -> tuple[str, tuple[tuple[tuple[str, Any], ...], ...]]:
    """(path, cases) of a ``--cases`` file: each ``[[case]]`` table's ``"SECTION.KEY" = value`` pairs, in file
    order; a ValueError naming the file and the case for anything else."""
    path = find_cases(ref)
    try:
        doc = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--cases {path}: cannot read it as TOML ({str(exc).splitlines()[0]})") from None
    extra = sorted(set(doc) - {"case"})
    if extra:
        raise ValueError(f"--cases {path}: unknown table {extra[0]!r}; the file holds [[case]] tables only")
    cases = doc.get("case")
    if not isinstance(cases, list) or not cases:
        raise ValueError(f"--cases {path}: no [[case]] table; give at least one")
    out, seen = [], set()
    for i, case in enumerate(cases, 1):
        if not case:
            raise ValueError(f'--cases {path}: case {i} is empty; give its "SECTION.KEY" = value overrides')
        for key, value in case.items():
            if key.count(".") < 1 or isinstance(value, dict):
                raise ValueError(
                    f'--cases {path}: case {i}: {key!r} must be "SECTION.KEY" = value (quoted, with a value)'
                )
        items = tuple(case.items())
        canon = _canonical(sorted(map(list, items)))
        if canon in seen:
            raise ValueError(f"--cases {path}: case {i} repeats an earlier case; each case once")
        seen.add(canon)
        out.append(items)
    return str(path), tuple(out)


@dataclass(frozen=True)
class Study:
    """What a sweep runs: a scene, fixed overrides, cases, grid axes, random parameters and controllers."""

    scene: str
    fixed: tuple[tuple[str, Any], ...] = ()
    axes: tuple[Axis, ...] = ()
    random: tuple[Distribution, ...] = ()
    samples: int = 0
    seed: int = 0
    controllers: tuple[str, ...] | None = None
    cases: tuple[tuple[tuple[str, Any], ...], ...] = ()
    cases_file: str | None = None

    @classmethod
    def parse(
        cls,
        scene: str,
        grids: list[str] = (),
        randoms: list[str] = (),
        samples: int | None = None,
        seed: int = 0,
        controllers: str | None = None,
        fixed: list[tuple[str, Any]] = (),
        cases: str | None = None,
    ) -> Study:
        """The study of the command-line options; a ValueError (one line naming the option) when malformed."""
        cases_file, case_list = load_cases(cases) if cases is not None else (None, ())
        axes = tuple(Axis.parse(g) for g in grids)
        dists = tuple(Distribution.parse(r) for r in randoms)
        if dists and samples is None:
            raise ValueError("--random needs --samples N (the number of draws)")
        if samples is not None and not dists:
            raise ValueError(f"--samples {samples}: needs at least one --random SECTION.KEY=DIST")
        if samples is not None and samples < 1:
            raise ValueError(f"--samples {samples}: must be an integer >= 1")
        if seed < 0:
            raise ValueError(f"--seed {seed}: must be an integer >= 0")
        names = None
        if controllers is not None:
            names = tuple(c.strip() for c in controllers.split(","))
            if not names or any(not c for c in names):
                raise ValueError(f"--controllers {controllers!r}: a comma-separated list of names, e.g. off,fxlms")
            if len(set(names)) != len(names):
                raise ValueError(f"--controllers {controllers}: a controller is named twice")
        seen: dict[str, str] = {}
        case_keys = list(dict.fromkeys(k for case in case_list for k, _ in case))
        for option, key in (
            [("--set", k) for k, _ in fixed]
            + [("--cases", k) for k in case_keys]
            + [("--grid", a.key) for a in axes]
            + [("--random", d.key) for d in dists]
        ):
            if key in seen:
                raise ValueError(f"{option} {key}: already given by {seen[key]}; each key once")
            seen[key] = option
        if not axes and not dists and names is None and not case_list:
            raise ValueError(
                "sweep needs at least one --grid SECTION.KEY=V1,V2,..., --random, --cases or --controllers"
            )
        study = cls(scene, tuple(fixed), axes, dists, samples or 0, seed, names, case_list, cases_file)
        n = study.n_points
        if n > MAX_POINTS:
            raise ValueError(f"the sweep has {n} points; at most {MAX_POINTS} (fewer grid values or --samples)")
        return study

    @property
    def n_points(self) -> int:
        n = int(np.prod([len(a.values) for a in self.axes], dtype=np.int64))
        return max(len(self.cases), 1) * n * max(self.samples, 1) * len(self.controllers or (None,))

    @property
    def swept_keys(self) -> list[str]:
        case_keys = list(dict.fromkeys(k for case in self.cases for k, _ in case))
        return case_keys + [a.key for a in self.axes] + [d.key for d in self.random]

    def points(self) -> list[Point]:
        """Every point: cases (in file order, slowest), grid points (first axis slowest), then draws, then
        controllers."""
        draws = [d.draw(self.samples, self.seed) for d in self.random]
        rows = [tuple(zip([d.key for d in self.random], col, strict=True)) for col in zip(*draws, strict=True)]
        out = []
        for case in self.cases or ((),):
            for combo in product(*(a.values for a in self.axes)):
                grid = tuple(zip([a.key for a in self.axes], combo, strict=True))
                for draw in rows or [()]:
                    for c in self.controllers or (None,):
                        out.append(Point(self.fixed + case + grid + draw, c))
        return out

    def describe(self) -> dict:
        """JSON-ready description (``sweep.json``)."""
        return {
            "fixed": dict(self.fixed),
            "grid": {a.key: list(a.values) for a in self.axes},
            "random": {d.key: d.text for d in self.random},
            "samples": self.samples,
            "seed": self.seed,
            "controllers": None if self.controllers is None else list(self.controllers),
            "cases_file": self.cases_file,
            "cases": [dict(c) for c in self.cases],
        }


@dataclass(frozen=True)
class SceneSource:
    """A scene file read once (its raw mapping and absolute path): what a worker rebuilds each point from."""

    raw: dict
    where: str

    @classmethod
    def read(cls, ref: str) -> SceneSource:
        """The scene ``ref`` (a path or a shipped scene's name), checked as ``mslms run`` checks it."""
        load_scene(ref)  # the scene's own errors (no such file, bad TOML, bad value), in its words
        path = find_scene(ref).resolve()
        text = path.read_text()
        raw = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
        return cls(raw, str(path))


def point_scene(source: SceneSource, overrides, controller: str | None) -> Scene:
    """The scene of one point: what ``mslms run SCENE [--controller C] --set K=V ...`` runs (the same router,
    :func:`mslms.testbed.scene.scene_from_mapping`)."""
    return scene_from_mapping(source.raw, source.where, [tuple(kv) for kv in overrides], controller)


def scene_digest(scene: Scene) -> str:
    """A hash of the resolved scene: a stored point counts as done only for the very same scene."""
    return hashlib.sha256(_canonical(scene.to_dict()).encode()).hexdigest()[:16]


def validate(study: Study, source: SceneSource, points: list[Point]) -> list[Scene]:
    """Every point's scene, built and checked in this process before anything runs.

    Raises
    ------
    ValueError
        One line: the option and key at fault when the scene's message names one, else the point, then the
        scene's own message (the value and what is valid).
    """
    options = {k: "--set" for k, _ in study.fixed} | {a.key: "--grid" for a in study.axes}
    options |= {d.key: "--random" for d in study.random}
    scenes = []
    for i, p in enumerate(points):
        try:
            scenes.append(point_scene(source, p.overrides, p.controller))
        except ValueError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            at_fault = [k for k, _ in p.overrides if re.search(rf"\b{re.escape(k)}\b", msg)]
            where = f"{options[at_fault[0]]} {at_fault[0]}" if at_fault else f"sweep point {i + 1} ({p.label()})"
            if p.controller is not None and not at_fault:
                where = f"--controllers {p.controller} ({p.label()})"
            raise ValueError(f"{where}: {msg}") from None
    return scenes
