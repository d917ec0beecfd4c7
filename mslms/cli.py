"""Command line: ``mslms run | compare | transmissibility | identify | design | view | paper | list``.

Thin: parse, call the library, print, choose the exit code.  Bad input exits 2 with one line on stderr.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tomllib
from pathlib import Path

import numpy as np

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3  # only with --strict


class UsageError(ValueError):
    """A user-facing input error (reported in one line, exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors in the package's form: one line on stderr, exit code 2."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"mslms: error: {self.prog}: {message} (see {self.prog} --help)\n")


#: what ``mslms compare`` runs by default (then the scene's variants)
DEFAULT_COMPARE = "off,lms,fxlms,sm-lms1,sm-lms2,mpsm-lms"


def _progress(args) -> bool:
    """Progress bars: asked for, refused, or (the default) only when stderr is a terminal, so that a batch
    log or CI's output holds the summary lines, not hundreds of carriage-return updates."""
    if getattr(args, "progress", False):
        return True
    if getattr(args, "no_progress", False):
        return False
    return sys.stderr.isatty()


def parse_override(text: str) -> tuple[str, object]:
    """``key=value`` with a TOML value (``mu=0.02``, ``filtered=true``, ``name="x"``); bare words are strings."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise UsageError(f"--set expects key=value, got {text!r}")
    raw = raw.strip()
    if raw.lstrip("+-") in ("nan", "inf"):  # TOML reads these as floats; a scene value is never one: the word
        return key, raw
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _check_workers(args) -> None:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: must be an integer >= 1")


def _cmd_paper(args) -> int:
    from .core.atomic import write_json
    from .paper.reproduction import PaperConfig, reproduce
    from .plots.paper_figures import write_paper_figures

    overrides = dict(parse_override(s) for s in args.set)
    if args.quick:
        overrides.setdefault("duration_s", 0.1)
    _check_workers(args)
    cfg = PaperConfig().overridden(**overrides)
    result = reproduce(cfg, workers=args.workers)
    out = Path(args.out)
    write_json(out / "summary.json", result.summary())
    figures = [] if args.no_figures else write_paper_figures(result, out)
    print(result.table())
    print(f"\nwrote {out / 'summary.json'} and {len(figures)} figure(s) in {out}")
    return 0


def _scene(args, controller: str | None = None):
    """The scene with the ``--set`` overrides and ``controller`` (``--controller``), routed by
    :func:`mslms.testbed.scene.load_scene` (see :func:`~mslms.testbed.scene.scene_from_mapping` for the order)."""
    from .testbed.scene import load_scene

    scene = load_scene(args.scene, [parse_override(s) for s in args.set], controller)
    if getattr(args, "out", None) is not None:  # before any work: another scene's results are not mixed in
        from .core.atomic import check_output_scene

        check_output_scene(args.out, scene.name, getattr(args, "overwrite", False))
    return scene


def _finish(summary: dict, args) -> int:
    if summary["diverged"] and getattr(args, "strict", False):
        return EXIT_DIVERGED
    return 0


def _cmd_run(args) -> int:
    from . import api

    scene = _scene(args, args.controller)
    run = api.run(scene, progress=_progress(args))  # summarised: a run whose metrics fail writes nothing
    out = Path(args.out)
    figures = run.save(out, figures=not args.no_figures, overwrite=args.overwrite)
    print(run.table())
    print(f"\nwrote {out / 'result.npz'}, {out / 'summary.json'} and {len(figures)} figure(s) in {out}")
    return _finish(run.summary, args)


def _cmd_compare(args) -> int:
    from . import api

    given = DEFAULT_COMPARE if args.controllers is None else args.controllers
    names = [c.strip() for c in given.split(",") if c.strip()]
    if not names:
        raise UsageError("--controllers needs at least one name, e.g. off,fxlms,mpsm-lms")
    _check_workers(args)
    scene = _scene(args)
    if args.controllers is None:  # the algorithms, then the scene's own variants (e.g. fxlms-all)
        names += [v.name for v in scene.variants]
    comparison = api.compare(scene, names, progress=_progress(args), workers=args.workers)
    out = Path(args.out)
    figures = comparison.save(out, figures=not args.no_figures, overwrite=args.overwrite)
    print(comparison.table())
    print(f"\nwrote {out / 'compare.json'} and {len(figures)} figure(s) in {out}")
    return EXIT_DIVERGED if args.strict and any(s["diverged"] for s in comparison.summaries.values()) else 0


def _cmd_transmissibility(args) -> int:
    from .core.atomic import write_json
    from .testbed.transmissibility import transmissibility

    scene = _scene(args, args.controller)
    data = transmissibility(scene, args.controller, args.method)
    out = Path(args.out)
    write_json(out / "transmissibility.json", data)
    figures = []
    if not args.no_figures:
        from .plots.frf_figures import write_transmissibility_figure

        figures = [write_transmissibility_figure(data, out / "transmissibility.png")]
    f = np.asarray(data["freq_hz"])
    print(
        f"{scene.name}: transmissibility, controller {data['controller']}"
        + ("  ** DIVERGED" if data["diverged"] else "")
    )
    method = data["method"]
    head = "" if method == "linear" else f"{method} vs linear, worst"
    print(f"{'path':<32}{'unit':<18}{'peak passive':>14}{'at Hz':>9}{head:>28}{'time step, worst':>28}")

    def worst_at(db, hz):
        return "" if db is None else f"{db:+.2f} dB at {hz:.1f} Hz"

    for label, p in data["paths"].items():
        mag = np.asarray(p["passive"])
        k = int(np.argmax(mag))
        cmp_ = "" if method == "linear" else worst_at(p["passive_vs_linear_worst_db"], p["passive_vs_linear_worst_hz"])
        step = worst_at(p["linear_vs_continuous_worst_db"], p["linear_vs_continuous_worst_hz"])
        print(f"{label:<32}{p['unit']:<18}{20 * np.log10(mag[k]):>11.1f} dB{f[k]:>9.1f}{cmp_:>28}{step:>28}")
    if method != "linear":
        print(
            f"({method} vs linear: the worst difference from the linearisation where {data['passive_vs_linear_band']})"
        )
    print(
        "(time step: the linearisation against the continuous-time one, what the time step does to the plant, "
        f"where {data['linear_vs_continuous_band']})"
    )
    print(f"\nwrote {out / 'transmissibility.json'} and {len(figures)} figure(s) in {out}")
    return EXIT_DIVERGED if args.strict and data["diverged"] else 0


def _cmd_identify(args) -> int:
    from .testbed.identification_file import write_identification
    from .testbed.testbed import Testbed

    scene = _scene(args)
    plant, ident, lin = Testbed(scene).identify_and_linearize()
    out = Path(args.out)
    npz, js = write_identification(out, scene.name, plant, ident, lin)
    figures = []
    if not args.no_figures:
        from .plots.frf_figures import write_identification_figure

        figures = [write_identification_figure(ident, out / "identification.png")]
    print(f"{scene.name}: control path identified at {ident.control_hz:g} Hz (held-out fit, dB)")
    print(f"{'sensor':<14}{'FIR':>8}{'ARX':>8}{'linearisation':>15}")
    for i, sname in enumerate(plant.error_names):
        print(f"{sname:<14}{ident.fir_fit_db[i]:>8.1f}{ident.arx_fit_db[i]:>8.1f}{lin['fit_db'][i]:>15.1f}")
    stable = "stable" if lin["max_abs_eig"] < 1 else "UNSTABLE"
    print(
        f"linearisation: max |eig| = {lin['max_abs_eig']:.6f} ({stable}); modes (Hz): "
        + ", ".join(f"{m['freq_hz']:.1f}" for m in lin["modes"])
    )
    if scene.actuators.settings().active:
        print(
            "  (the linearisation is of the structure and the amplifiers' pole: it takes the stacks as linear; "
            "the identified path is of the plant with its stacks)"
        )
    written = [js, npz]
    tb = Testbed(scene)
    if scene.actuators.hysteresis != "none":  # the stacks' loop as a bench sweep sees it, and its compensator
        from .core.atomic import write_json

        comp = tb.compensation(plant)
        rep = comp.report()
        write_json(out / "stack_compensation.json", {"scene": scene.name, **rep})
        written.append(out / "stack_compensation.json")
        if not args.no_figures:
            from .plots.stack_figures import write_stack_loop_figure

            figures.append(write_stack_loop_figure(comp, out / "stack_loop.png"))
        print(
            f"stacks ({scene.actuators.hysteresis}): quasi-static loop {rep['measured_width']:.3g} of the stroke "
            f"wide; fitted {rep['operators']}-operator Prandtl-Ishlinskii {rep['fitted_width']:.3g} wide (rms "
            f"residual {100 * rep['fit_residual']:.2g} % of the stroke); its inverse leaves "
            f"{100 * rep['compensated_residual']:.2g} % at worst ({100 * rep['uncompensated_residual']:.2g} % without)"
        )
    print(f"\nwrote {', '.join(str(p) for p in written)} and {len(figures)} figure(s)")
    return 0


def _cmd_design(args) -> int:
    from .core.atomic import write_json
    from .testbed.design import check_mpsmc, design_scene

    if args.controller:
        check_mpsmc(args.controller)  # before anything is loaded or identified: a bad name fails fast
    scene = _scene(args, args.controller)
    check_mpsmc(scene.controller.name)
    report = design_scene(scene, auto_lam=args.auto_lam)
    if args.auto_lam:
        print(
            f"auto lam: {report.lam:g} (smallest of 1e-3 .. 1e6, 4 per decade, with a stable loop and "
            f"modulus margin >= 0.5 on the identified {report.model.upper()} model)"
        )
    out = Path(args.out)
    write_json(out / "design.json", report.to_dict())
    figures = []
    if not args.no_figures:
        from .plots.design_figures import write_design_figure

        figures = [write_design_figure(report, out / "design.png")]
    print(report.table())
    print(f"\nwrote {out / 'design.json'} and {len(figures)} figure(s) in {out}")
    return 0


def _cmd_view(args) -> int:
    from .viz.app import PortInUseError, run_view  # viser and the viewer load only for this command

    if args.scene is None and args.replay is None:
        raise UsageError("view needs a SCENE or --replay DIR")
    if args.port < 0 or args.port > 65535:
        raise UsageError(f"--port {args.port}: must be 0..65535")
    if args.replay is not None and not Path(args.replay).exists():
        raise UsageError(f"--replay {args.replay}: no such folder")
    # the scene (and --controller with its controller.* overrides) is checked before the path is identified
    scene = _scene(args, args.controller) if args.scene is not None and args.replay is None else None
    try:
        return run_view(
            args.scene,
            controller=None if scene is not None else args.controller,
            host=args.host,
            port=args.port,
            replay=args.replay,
            overrides=[parse_override(s) for s in args.set],
            scene=scene,
        )
    except PortInUseError as exc:
        raise UsageError(str(exc)) from None


def _cmd_sweep(args) -> int:
    from .study.runner import run_sweep

    res = run_sweep(
        args.scene,
        grids=args.grid,
        randoms=args.random,
        samples=args.samples,
        seed=args.seed,
        controllers=args.controllers,
        fixed=[parse_override(s) for s in args.set],
        cases=args.cases,
        out=args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        progress=_progress(args),
        figures=not args.no_figures,
    )
    print(res.table)
    c = res.counts
    print(
        f"\n{res.n_points} points ({res.n_resumed} done before, {res.n_run} run): {c['ok']} ok, "
        f"{c['diverged']} diverged, {c['failed']} failed; {res.wall_s:.1f} s"
    )
    print(f"wrote {res.out / 'sweep.csv'}, {res.out / 'sweep.json'} and {len(res.figures)} figure(s) in {res.out}")
    return EXIT_DIVERGED if args.strict and res.n_bad else 0


def _cmd_list(args) -> int:
    import tomllib

    from .control import CONTROLLERS
    from .testbed.resources import data_dir, shipped_models, shipped_scenes

    print(f"scenes (run one by name, e.g. `mslms run bench_strut`; from {data_dir('scenes')}):")
    for p in shipped_scenes():
        try:
            about = tomllib.loads(p.read_text()).get("scene", {}).get("description", "")
        except (OSError, tomllib.TOMLDecodeError):
            about = "(unreadable)"
        print(f"  {p.stem:<18} {about}")
    print(f"models (from {data_dir('models')}):")
    for p in shipped_models():
        print(f"  {p.name}")
    print("controllers:")
    for name, cls in CONTROLLERS.items():
        params = ", ".join(f"{s['name']}={s['default']}" for s in cls.Params.specs())
        print(f"  {name:<9} {cls.summary}\n  {'':<9} [{params}]")
    return 0


def _common(p, default_out: str) -> None:
    p.add_argument("--out", default=default_out, help=f"output folder (default: {default_out})")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a scene value, e.g. --set controller.mu=0.01 (repeatable)",
    )
    p.add_argument("--strict", action="store_true", help="exit with code 3 when a controller diverged")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    bars = p.add_mutually_exclusive_group()
    bars.add_argument(
        "--progress",
        action="store_true",
        help="progress bars even when stderr is not a terminal (default: only on one)",
    )
    bars.add_argument("--no-progress", "--quiet", action="store_true", help="no progress bars (the summary lines stay)")
    p.add_argument(
        "--overwrite", action="store_true", help="write into an --out folder that holds another scene's results"
    )


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="mslms", description="Multispectral LMS active vibration control testbed")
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
    pp.add_argument(
        "--workers",
        type=int,
        help="cases run side by side (default: one per CPU; 1: one after the other; the same bits)",
    )
    pp.set_defaults(func=_cmd_paper)
    pr = sub.add_parser("run", help="run a scene: control off, then on; per-tone attenuation")
    pr.add_argument("scene", help="scene file (TOML), e.g. scenes/gearbox_mesh.toml")
    pr.add_argument("--controller", help="override the scene's controller (off, lms, fxlms, ...)")
    _common(pr, "results/run")
    pr.set_defaults(func=_cmd_run)
    pc = sub.add_parser("compare", help="run a scene with several controllers: one table, overlay plots")
    pc.add_argument("scene")
    pc.add_argument(
        "--controllers",
        help=f"comma-separated controller or scene-variant names (default: {DEFAULT_COMPARE} and the scene's "
        "[variants.NAME], e.g. fxlms-all)",
    )
    pc.add_argument(
        "--workers",
        type=int,
        help="controllers run side by side (default: one per CPU; 1 runs them one after the other; the same bits)",
    )
    _common(pc, "results/compare")
    pc.set_defaults(func=_cmd_compare)
    pt = sub.add_parser("transmissibility", help="H1 transmissibility, passive and controlled")
    pt.add_argument("scene")
    pt.add_argument("--controller", help="controller for the controlled curve (default: the scene's; off = passive)")
    pt.add_argument(
        "--method",
        choices=("h1", "linear", "continuous", "sine"),  # scene.TRANSMISSIBILITY_METHODS (the CLI imports lazily)
        help="passive curves: h1 (broadband estimate), linear (the linearisation's exact response), continuous "
        "(the continuous-time linearisation: the model without its time step) or sine (stepped sine through the "
        "simulation); default: the scene's transmissibility.method",
    )
    _common(pt, "results/transmissibility")
    pt.set_defaults(func=_cmd_transmissibility)
    pi = sub.add_parser("identify", help="identify the control path; check the MuJoCo linearisation")
    pi.add_argument("scene")
    _common(pi, "results/identify")
    pi.set_defaults(func=_cmd_identify)
    pd = sub.add_parser("design", help="predict the MPSMC feedback loop: stability, sensitivity, change per line")
    pd.add_argument("scene")
    pd.add_argument("--controller", help="mpsmc or mpsm-lms (default: the scene's controller)")
    pd.add_argument(
        "--auto-lam",
        action="store_true",
        help="use the smallest lam with a stable loop and modulus margin >= 0.5 (printed)",
    )
    _common(pd, "results/design")
    pd.set_defaults(func=_cmd_design)
    pv = sub.add_parser("view", help="interactive 3D viewer in the browser (viser): live simulation or --replay")
    pv.add_argument("scene", nargs="?", help="scene file (not needed with --replay)")
    pv.add_argument("--controller", help="initial controller (off or a registered name)")
    pv.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    pv.add_argument(
        "--port", type=int, default=8080, help="port (default 8080; 0 = any free port); a busy port is an error"
    )
    pv.add_argument("--replay", metavar="DIR", help="play back a saved `mslms run` result instead of simulating")
    pv.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="override a scene value (repeatable)"
    )
    pv.set_defaults(func=_cmd_view)
    pw = sub.add_parser("sweep", help="parameter sweep or Monte Carlo study of a scene, each point a run, on Dask")
    pw.add_argument("scene")
    pw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2,...",
        help="one axis of the cartesian product (or SECTION.KEY=linspace(A,B,N)); repeatable",
    )
    pw.add_argument(
        "--random",
        action="append",
        default=[],
        metavar="SECTION.KEY=DIST",
        help="a random parameter: uniform(A,B), loguniform(A,B), normal(MU,SIGMA) or randint(A,B); repeatable",
    )
    pw.add_argument("--samples", type=int, help="number of random draws (with --random)")
    pw.add_argument("--seed", type=int, default=0, help="seed of the random draws (default 0)")
    pw.add_argument("--controllers", help="run every point once per controller, e.g. off,fxlms,mpsm-lms")
    pw.add_argument(
        "--cases",
        metavar="FILE",
        help="TOML of [[case]] tables of overrides that go together, one point each (or a shipped study's name)",
    )
    where = pw.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, help="local worker processes (default: the number of CPUs)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="use a running Dask scheduler instead")
    _common(pw, "results/sweep")
    pw.set_defaults(func=_cmd_sweep)
    pl = sub.add_parser("list", help="list scenes, models and controllers (with their parameters)")
    pl.set_defaults(func=_cmd_list)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP (a batch scheduler, a Dask nanny, a closed terminal) raised in the main thread as an
    interrupt, so that every Ctrl-C path runs for it too: the runs stop, scratch records are removed, nothing
    half-written is left; the exit code is 128 + the signal's number (143, 129)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def _stop_signals() -> dict:
    """Route SIGTERM and SIGHUP to :class:`Terminated` (main thread only); the previous handlers, to restore."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for name in ("SIGTERM", "SIGHUP"):
        sig = getattr(signal, name, None)
        if sig is not None:
            old[sig] = signal.signal(sig, _raise_terminated)
    return old


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = _stop_signals()
    try:
        return _dispatch(args)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _dispatch(args) -> int:
    try:
        if getattr(args, "out", None) is not None:  # before any work: a run is never lost to a bad --out
            from .core.atomic import OutputLock, check_output_dir

            check_output_dir(args.out)
            with OutputLock(args.out):  # one live command per output folder: no mixed results
                return args.func(args)
        return args.func(args)
    except BrokenPipeError:  # the reader of stdout went away (`mslms list | head`): not an error of ours
        sys.stdout = open(os.devnull, "w")  # keep the interpreter's final flush quiet
        return 0
    except (ValueError, OSError) as exc:  # bad input or an unwritable output: one line, no traceback
        print(f"mslms: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Terminated as exc:
        print(f"mslms: stopped by {signal.Signals(exc.signum).name}", file=sys.stderr)
        return 128 + exc.signum
    except KeyboardInterrupt:
        print("mslms: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
