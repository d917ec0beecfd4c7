"""The Dask side of a study: the cluster, the worker warm-up, and the task that runs one point.

By default a :class:`distributed.LocalCluster` of single-threaded worker processes bound to 127.0.0.1 with
no dashboard; ``--scheduler tcp://HOST:PORT`` uses a running cluster instead.  A task carries the scene's
raw mapping, the point's overrides and its controller (plain data): the worker builds the scene and the
MuJoCo model itself (a model never crosses a process boundary) and returns the run's summary.  Files are
written by the parent, so a remote worker needs no access to the output folder.

Each worker warms up once (:class:`WarmUp`, a worker plugin): it imports MuJoCo and the testbed and runs a
tiny closed loop, so the compiled kernels are loaded (numba's cache) before the first point; on a local
cluster the parent compiles them first, so that the workers load one cache instead of each writing it.  Each worker
also keeps the control paths it identified: every point of a study whose scene differs only in the
controller or in ``plant.mass_scale``/``plant.stiffness_scale`` is designed on the same nominal plant (what
:attr:`~mslms.testbed.testbed.Testbed.identification` identifies), so it is identified once per worker and
reused, which gives the same numbers as identifying it again (seeded), at a fraction of the cost.
"""

from __future__ import annotations

import contextlib
import gc
import io
import json
import logging
import os
import signal
import socket
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from urllib.parse import urlsplit

import dask
from distributed import Client, LocalCluster, WorkerPlugin, as_completed

from .sweep import SceneSource, point_scene

#: identifications one worker keeps (a few kB to a few MB each)
_IDENT_CACHE_SIZE = 8
_IDENTS: OrderedDict[str, object] = OrderedDict()


def warm_up() -> float:
    """Import MuJoCo and the testbed and compile (or load from numba's cache) every kernel, with one tiny closed
    loop (:func:`mslms.testbed.warm.compile_kernels`: the controller's modes are run-time values, so one
    controller loads the kernels every point needs); seconds taken.  A failure here only costs the first point
    that meets it the same failure, reported there."""
    t0 = time.perf_counter()
    try:
        from ..testbed.warm import compile_kernels

        compile_kernels()
    except Exception as exc:  # the points report any real problem themselves
        logging.getLogger("mslms.study").warning("worker warm-up failed: %s", exc)
    return time.perf_counter() - t0


class WarmUp(WorkerPlugin):
    """Worker plugin: :func:`warm_up` once per worker process, when it joins (or when registered)."""

    name = "mslms-warm-up"

    def setup(self, worker):
        worker.mslms_warm_up_s = warm_up()


def _ident_key(scene) -> str:
    """What the nominal identification depends on: the resolved scene without the controller and without the
    plant perturbation (which the nominal plant ignores)."""
    d = scene.to_dict()
    d.pop("controller")
    d["plant"] = {k: v for k, v in d["plant"].items() if k not in ("mass_scale", "stiffness_scale")}
    return json.dumps(d, sort_keys=True)


def _testbed(scene, reuse: bool):
    from ..testbed.testbed import Testbed

    if not reuse or scene.controller.name == "off":  # `off` identifies nothing (its summary says so)
        return Testbed(scene), False
    key = _ident_key(scene)
    ident = _IDENTS.get(key)
    tb = Testbed(scene, ident)
    if ident is None:
        _IDENTS[key] = tb.identification
        while len(_IDENTS) > _IDENT_CACHE_SIZE:
            _IDENTS.popitem(last=False)
    else:
        _IDENTS.move_to_end(key)
    return tb, ident is not None


def one_line(exc: BaseException) -> str:
    """``Type: first line of the message``."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def run_point(task: dict) -> dict:
    """On a worker: build the point's scene, run it as ``mslms run`` does, summarise.  Never raises: a
    failure is a record with ``status = "failed"`` and the error line.

    Parameters
    ----------
    task : dict
        ``raw`` and ``where`` (:class:`~mslms.study.sweep.SceneSource`), ``overrides`` (list of
        (key, value)), ``controller`` (name or None), ``reuse_identification`` (bool).

    Returns
    -------
    dict
        ``status`` (ok, diverged or failed), ``error`` (None or one line), ``summary`` (the run's
        ``summary.json`` or None), ``referenced`` (labels of the lines the tachometer references),
        ``wall_s``, ``worker`` (host:pid), ``warnings`` (lines the run wrote on stderr), ``identification``
        (``reused`` or ``identified``).
    """
    from ..testbed.evaluate import summarize

    t0 = time.perf_counter()
    err = io.StringIO()
    rec = {"summary": None, "referenced": [], "error": None, "identification": None}
    try:
        with contextlib.redirect_stderr(err):
            scene = point_scene(SceneSource(task["raw"], task["where"]), task["overrides"], task["controller"])
            tb, reused = _testbed(scene, task.get("reuse_identification", True))
            summary = summarize(tb.run(progress=False))
        orders = tb.tachometer().orders
        rec["referenced"] = [
            t["label"]
            for t in summary["tones"]
            if t["order"] is not None and any(abs(t["order"] - o) <= 1e-6 * o for o in orders)
        ]
        rec["summary"] = summary
        rec["status"] = "diverged" if summary["diverged"] else "ok"
        if scene.controller.name != "off":
            rec["identification"] = "reused" if reused else "identified"
    except Exception as exc:
        rec["status"] = "failed"
        rec["error"] = one_line(exc)
    rec["wall_s"] = round(time.perf_counter() - t0, 3)
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    rec["warnings"] = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    return rec


def _check_reachable(address: str, timeout_s: float) -> None:
    parts = urlsplit(address)
    if parts.scheme not in ("tcp", "tls") or not parts.hostname or parts.port is None:
        raise ValueError(f"--scheduler {address}: expects tcp://HOST:PORT (a running `dask scheduler`)")
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=timeout_s).close()
    except OSError as exc:
        raise ValueError(
            f"--scheduler {address}: cannot connect ({exc.strerror or exc}); start `dask scheduler` and "
            "`dask worker` there, or leave --scheduler out for a local cluster"
        ) from None


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while processes are started (they inherit it); restored after.  A no-op off the main
    thread (where signal handlers cannot be set)."""
    try:
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextlib.contextmanager
def dask_client(
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout_s: float = 3.0,
    workers_timeout_s: float = 30.0,
) -> Iterator[Client]:
    """A client of a new local cluster (``workers`` processes, default ``os.cpu_count()``) or of the running
    ``scheduler``, with :class:`WarmUp` registered on every worker; closed (and the local cluster stopped)
    on exit, Ctrl-C included.

    Raises
    ------
    ValueError
        One line: an unreachable scheduler, one without workers, workers that cannot load mslms, a bad
        ``workers``.
    """
    cluster = None
    if scheduler is not None:
        _check_reachable(scheduler, connect_timeout_s)
        try:
            client = Client(scheduler, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, ValueError) as exc:
            gc.collect()  # the half-made client closes now, quietly, not at exit
            raise ValueError(f"--scheduler {scheduler}: {str(exc).splitlines()[0]}") from None
    else:
        n = (os.cpu_count() or 1) if workers is None else workers
        if n < 1:
            raise ValueError(f"--workers {workers}: must be an integer >= 1")
        warm_up()  # compiled here once, so the workers load numba's cache instead of writing it side by side
        # a point that kills its worker fails at once here (execute() runs it again, on another worker, and
        # records it); the worker processes are started with SIGINT ignored, so Ctrl-C reaches this process
        # only, which stops them in order
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}), _sigint_ignored():
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,  # no dashboard; the scheduler's bare HTTP endpoints on a free loopback port
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                silence_logs=logging.ERROR,
            )
        client = Client(cluster, set_as_default=False)
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=workers_timeout_s)
            except (TimeoutError, OSError):
                raise ValueError(
                    f"--scheduler {scheduler}: no worker joined in {workers_timeout_s:g} s; start `dask worker "
                    f"{scheduler}`"
                ) from None
        try:
            client.register_plugin(WarmUp(), name=WarmUp.name)
        except Exception as exc:
            raise ValueError(f"the Dask workers cannot load mslms: {one_line(exc)}") from None
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


def n_workers(client: Client) -> int:
    return len(client.scheduler_info(n_workers=-1)["workers"])


#: how many times a point whose worker is lost under it is run again (on another worker when there is one)
LOST_WORKER_RETRIES = 1


def execute(
    client: Client,
    tasks: list[tuple[str, dict]],
    on_result: Callable[[str, dict], None],
    fn: Callable[[dict], dict] = run_point,
    retries: int = LOST_WORKER_RETRIES,
) -> None:
    """Run ``tasks`` ((key, task) pairs) on the cluster; ``on_result(key, record)`` for each as it completes.

    A point whose worker is lost while running it (killed by the OS, a crash: ``KilledWorker``) is submitted
    again, ``retries`` times, on a worker other than the one lost when the cluster has one (the local cluster
    lets a task fail once, ``allowed-failures = 0``; a scheduler of your own applies its own
    ``allowed-failures`` first).  Its record then carries ``lost_workers`` (the addresses, in order) and a
    warning line; a point that loses a worker on every try is recorded ``failed``, naming them.  ``fn`` runs
    a task on a worker (:func:`run_point`; a test gives its own).  Ctrl-C cancels what is left."""
    futures = {}
    for key, task in tasks:
        futures[client.submit(fn, task, key=key, pure=False)] = key
    by_key = dict(tasks)
    lost: dict[str, list[str]] = {}
    done = as_completed(list(futures), loop=client.loop)
    try:
        for fut in done:
            key = futures.pop(fut)
            try:
                rec = fut.result()
            except Exception as exc:  # the worker died (KilledWorker) or the task was lost with it
                worker = getattr(getattr(exc, "last_worker", None), "address", None) or "an unknown worker"
                lost.setdefault(key, []).append(worker)
                fut.release()
                if len(lost[key]) <= retries:
                    others = [w for w in client.scheduler_info(n_workers=-1)["workers"] if w != worker]
                    # preferred, not required: the others may all be gone by then
                    where = {"workers": others, "allow_other_workers": True} if others else {}
                    again = client.submit(fn, by_key[key], key=f"{key}-retry{len(lost[key])}", pure=False, **where)
                    futures[again] = key
                    done.add(again)
                    continue
                rec = {
                    "status": "failed",
                    "error": f"the worker running it was lost on each of {len(lost[key])} tries "
                    f"({', '.join(lost[key])}): {one_line(exc)}",
                    "summary": None,
                }
            else:
                fut.release()
            if key in lost:
                rec["lost_workers"] = lost[key]
                if rec["status"] != "failed":
                    rec["warnings"] = [
                        *rec.get("warnings", []),
                        f"its worker was lost ({', '.join(lost[key])}); run again on another worker",
                    ]
            on_result(key, rec)
    except BaseException:
        with contextlib.suppress(Exception):
            client.cancel(list(futures), force=True)
        raise
