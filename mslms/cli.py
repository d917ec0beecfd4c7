"""Command line: ``mslms paper | list``.

Thin: parse, call the library, print, choose the exit code.  Bad input exits 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3  # only with --strict


class UsageError(ValueError):
    """A user-facing input error (reported in one line, exit code 2)."""


def parse_override(text: str) -> tuple[str, object]:
    """``key=value`` with a TOML value (``mu=0.02``, ``filtered=true``, ``name="x"``); bare words are strings."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise UsageError(f"--set expects key=value, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def _cmd_paper(args) -> int:
    from .atomic import write_json
    from .paper import PaperConfig, reproduce
    from .plots.paper_figures import write_paper_figures

    overrides = dict(parse_override(s) for s in args.set)
    if args.quick:
        overrides.setdefault("duration_s", 0.1)
    cfg = PaperConfig().overridden(**overrides)
    result = reproduce(cfg)
    out = Path(args.out)
    write_json(out / "summary.json", result.summary())
    figures = [] if args.no_figures else write_paper_figures(result, out)
    print(result.table())
    print(f"\nwrote {out / 'summary.json'} and {len(figures)} figure(s) in {out}")
    return 0


def _scene(args, controller: str | None = None):
    from .scene import load_scene

    overrides = [parse_override(s) for s in args.set]
    if controller is not None:
        overrides.append(("controller.name", controller))
    return load_scene(args.scene, overrides)


def _finish(summary: dict, args) -> int:
    if summary["diverged"] and getattr(args, "strict", False):
        return EXIT_DIVERGED
    return 0


def _cmd_run(args) -> int:
    from .atomic import write_json
    from .evaluate import summarize, tone_table
    from .sim import simulate

    scene = _scene(args, args.controller)
    result = simulate(scene, progress=not args.no_progress)
    out = Path(args.out)
    result.save(out)
    summary = summarize(result)
    write_json(out / "summary.json", summary)
    figures = []
    if not args.no_figures:
        from .plots.run_figures import write_run_figures

        figures = write_run_figures(result, summary, out)
    print(tone_table(summary))
    print(f"\nwrote {out / 'result.npz'}, {out / 'summary.json'} and {len(figures)} figure(s) in {out}")
    return _finish(summary, args)


def _cmd_list(args) -> int:
    from .control import CONTROLLERS
    from .scene import REPO_ROOT

    print("scenes:")
    for p in sorted((REPO_ROOT / "scenes").glob("*.toml")):
        print(f"  {p.relative_to(REPO_ROOT)}")
    print("models:")
    for p in sorted((REPO_ROOT / "models").glob("*.xml")):
        print(f"  {p.relative_to(REPO_ROOT)}")
    print("controllers:")
    for name, cls in CONTROLLERS.items():
        params = ", ".join(f"{s['name']}={s['default']}" for s in cls.Params.specs())
        print(f"  {name:<9} {cls.summary}\n  {'':<9} [{params}]")
    return 0


def _common(p, default_out: str) -> None:
    p.add_argument("--out", default=default_out, help=f"output folder (default: {default_out})")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene value, e.g. --set controller.mu=0.01 (repeatable)")
    p.add_argument("--strict", action="store_true", help="exit with code 3 when a controller diverged")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mslms", description="Multispectral LMS active vibration control testbed")
    sub = p.add_subparsers(dest="command", required=True)
    pp = sub.add_parser("paper", help="reproduce the paper's signal-level cases (tones, AM, FM)")
    pp.add_argument("--out", default="results/paper", help="output folder (default: results/paper)")
    pp.add_argument("--quick", action="store_true", help="short runs (0.1 s) for smoke tests")
    pp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a parameter, e.g. --set lam=0.01 (repeatable)",
    )
    pp.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    pp.set_defaults(func=_cmd_paper)
    pr = sub.add_parser("run", help="run a scene: control off, then on; per-tone attenuation")
    pr.add_argument("scene", help="scene file (TOML), e.g. scenes/gearbox_mesh.toml")
    pr.add_argument("--controller", help="override the scene's controller (off, lms, fxlms, ...)")
    _common(pr, "results/run")
    pr.set_defaults(func=_cmd_run)
    pl = sub.add_parser("list", help="list scenes, models and controllers (with their parameters)")
    pl.set_defaults(func=_cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:  # bad input or an unwritable output: one line, no traceback
        print(f"mslms: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("mslms: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
