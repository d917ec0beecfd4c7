"""The closed loop's ticks in compiled code: ``mj_step`` called from numba, the GIL released.

:func:`run_ticks` does, tick by tick, what :meth:`ClosedLoop.run <mslms.testbed.loop.ClosedLoop.run>` does in
Python (the reference it is tested against, bit for bit): apply the delayed drive, write each physics
step's excitation sample, step the physics, low-pass and sample the error sensors, add the sensor noise,
call the controller's fused tick kernel (:func:`mslms.control.kernels.update`), keep the monitor channels
and weight snapshots.  The physics is libmujoco's own ``mj_step``, called through its C address with the
``mjModel*`` / ``mjData*`` of the Python objects (``MjModel._address``), on the ``d.ctrl`` / ``d.sensordata``
arrays, which are views of the same ``mjData``: nothing is copied between MuJoCo and the loop.

The function address is an argument, not a compiled-in constant, so the kernel caches across processes.
A MuJoCo *error* (not a warning) inside the loop would end the process: MuJoCo raises those only on
programming errors (e.g. its arena exhausted), never on an unstable simulation, which it resets and warns.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ..control import kernels as K
from ..piezo.hysteresis import pi_step
from ..piezo.stack import accumulate, finish_tick, stack_substep
from .fault_kinds import A_DEAD, A_GAIN, A_SIGN, A_STUCK, S_BIAS, S_DROPOUT, S_GAIN, S_NAN, S_NOISE, S_STUCK

# numba's cache of :func:`run_ticks` is keyed on this file only, not on the controller kernels it compiles in:
# the digest of the kernel package (mslms.control.kernels.digest) is written here so that a change there
# changes this file too (tests/test_compiled_loop.py fails until it is updated), and no stale loop is loaded
KERNELS_DIGEST = "bdd38eed9929f5c6"

MODE_ZERO, MODE_CONTROLLER, MODE_PROBE = 0, 1, 2


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def _active(f, i, tick) -> bool:
    return tick >= f[i, 2] and (f[i, 3] < 0 or tick < f[i, 3])


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def sensor_faults(sf, sv, shold, fnoise, k, tick, e):
    """Apply the sensor faults active at global tick ``tick`` to the sample ``e`` (L,), in place.

    ``sf`` (n_f, 4) int64 rows [channel, kind, start tick, end tick or -1], ``sv`` (n_f,) values, ``shold``
    (n_f,) the last healthy sample of each (a stuck sensor repeats it), ``fnoise`` (n, L) unit noise.
    """
    for i in range(sf.shape[0]):
        l = sf[i, 0]
        kind = sf[i, 1]
        if not _active(sf, i, tick):
            if tick < sf[i, 2]:
                shold[i] = e[l]
            continue
        if kind == S_DROPOUT:
            e[l] = 0.0
        elif kind == S_NAN:
            e[l] = np.nan
        elif kind == S_STUCK:
            e[l] = shold[i]
        elif kind == S_NOISE:
            e[l] += sv[i] * fnoise[k, l]
        elif kind == S_GAIN:
            e[l] *= sv[i]
        elif kind == S_BIAS:
            e[l] += sv[i]


@njit(cache=True, nogil=True, _nrt=False, inline="always")
def actuator_value(af, av, ahold, tick, m, v) -> float:
    """The drive stack ``m`` receives at global tick ``tick`` when commanded ``v`` (the faults on it applied);
    ``ahold`` keeps the last healthy drive of each fault (a stuck stack holds it)."""
    for i in range(af.shape[0]):
        if af[i, 0] != m:
            continue
        if not _active(af, i, tick):
            if tick < af[i, 2]:
                ahold[i] = v
            continue
        kind = af[i, 1]
        if kind == A_DEAD:
            v = 0.0
        elif kind == A_STUCK:
            v = ahold[i]
        elif kind == A_GAIN:
            v *= av[i]
        elif kind == A_SIGN:
            v = -v
    return v


@functools.cache
def mj_step_address() -> int:
    """The C address of ``mj_step`` in the libmujoco the ``mujoco`` package loaded."""
    here = Path(mujoco.__file__).parent
    libs = sorted(here.glob("libmujoco*.so*")) + sorted(here.glob("libmujoco*.dylib")) + sorted(here.glob("mujoco.dll"))
    if not libs:
        raise RuntimeError(f"no libmujoco shared library beside {mujoco.__file__}: the compiled loop cannot run")
    lib = ctypes.CDLL(str(libs[0]))
    return int(ctypes.cast(lib.mj_step, ctypes.c_void_p).value)


@intrinsic
def _call_mj_step(typingctx, fn, m, d):
    """``((void (*)(const mjModel*, mjData*)) fn)(m, d)`` with the three addresses as uint64."""
    sig = types.void(types.uint64, types.uint64, types.uint64)

    def codegen(context, builder, signature, args):
        f, ma, da = args
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        builder.call(builder.inttoptr(f, fnty.as_pointer()), [builder.inttoptr(ma, vp), builder.inttoptr(da, vp)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True, _nrt=False)
def run_ticks(
    addr,
    ctrl,
    sd,
    act,
    exc,
    err,
    mon,
    rest,
    div,
    excitation,
    aa,
    filt,
    noise,
    mode,
    ib,
    fb,
    reference,
    probe,
    drives,
    delay,
    e,
    E,
    P,
    t0,
    record_divider,
    first,
    W,
    w_every,
    w_origin,
    sf,
    sv,
    shold,
    fnoise,
    af,
    av,
    ahold,
    spar,
    sst,
    splay,
    sthr,
    swgt,
    vcmd,
    SR,
    cthr,
    cwgt,
    cplay,
):
    """Run ``E.shape[0]`` control ticks.

    Parameters
    ----------
    addr : ndarray of uint64, shape (4,)
        ``mj_step``, ``mjModel*``, ``mjData*`` and a copy of the model with its sensors disabled, stepped on
        every sub-step but a tick's last when no anti-alias filter reads them (0: always the model).
    ctrl, sd : ndarray
        ``d.ctrl`` (nu,) and ``d.sensordata`` (nsensordata,), views of the ``mjData``.
    act, exc, err, mon : ndarray of int64
        Indices of the M drives, C excitation channels, L error and P monitor values.
    rest : ndarray, shape (L,)
        Error-sensor readings at rest (subtracted).
    div : int
        Physics steps per tick.
    excitation : ndarray, shape (n * div, C) or (0, C)
        Excitation at each physics step (no rows: none written).
    aa : float
        Anti-alias low-pass coefficient per physics step (0: off); ``filt`` (L,) its state, updated.
    noise : ndarray, shape (n, L) or (0, L)
        Sensor noise added to each sample (no rows: none).
    mode : int
        ``MODE_ZERO``, ``MODE_CONTROLLER`` (``ib``, ``fb``: the controller's kernel arrays, ``reference``
        (n, R)) or ``MODE_PROBE`` (``probe`` (n, M)).
    drives : ndarray, shape (n + delay + 1, M)
        Rows 0..delay hold the pending drives; tick k applies row k and writes row k + delay + 1.
    e : ndarray, shape (L,)
        Scratch for the sample.
    E : ndarray, shape (n, L)
        Sampled error, written.
    P : ndarray, shape (n_mon, P)
        Monitor values at global ticks ``t0 + k`` that are multiples of ``record_divider`` (the first at
        local tick ``first``), written (the rest readings are subtracted by the caller).
    W : ndarray, shape (n_w, n_weights)
        Weight snapshots after each tick whose global index j satisfies (j - w_origin + 1) % w_every == 0
        (``w_every`` 0: none).
    sf, sv, shold, fnoise : ndarray
        Sensor faults (see :func:`sensor_faults`): applied to the sample the controller sees; ``E`` keeps
        the sample as it was measured.
    af, av, ahold : ndarray
        Actuator faults (see :func:`actuator_value`): applied to the drive the stacks receive; ``drives``
        keeps what the controller commanded.
    spar, sst, splay, sthr, swgt, vcmd, SR : ndarray
        The piezo stacks (:mod:`mslms.piezo.stack`): parameters (M, N_PAR) (no rows: the drive goes to the
        actuators as it is), state, play states, PI thresholds and weights, scratch for the tick's drive
        (M,) and the record of each tick (n, M, N_REC), written; with stacks the effective voltage is
        written at every physics step.
    cthr, cwgt, cplay : ndarray
        Hysteresis compensation (:mod:`mslms.piezo.compensation`): the inverse PI operator's thresholds and
        weights and each actuator's play states (M, n) (no thresholds: none), applied to every drive computed
        (the controller's or the probe's) before it enters the delay line.

    Returns
    -------
    int
        Weight snapshots written.
    """
    n = E.shape[0]
    L = err.shape[0]
    M = act.shape[0]
    C = exc.shape[0]
    has_exc = excitation.shape[0] > 0
    has_noise = noise.shape[0] > 0
    has_af = af.shape[0] > 0
    has_stack = spar.shape[0] > 0
    j = 0
    nw = 0
    for k in range(n):
        tick = t0 + k
        for m in range(M):
            v = actuator_value(af, av, ahold, tick, m, drives[k, m]) if has_af else drives[k, m]
            if has_stack:
                vcmd[m] = v
            else:
                ctrl[act[m]] = v
        for sub in range(div):
            if has_stack:  # the amplifier, the hysteresis and the creep at the physics rate
                rec = SR[k]
                for m in range(M):
                    y, cur, lim = stack_substep(spar, sst, splay, sthr, swgt, m, vcmd[m])
                    ctrl[act[m]] = y
                    accumulate(rec, m, cur, lim, sub == 0)
            if has_exc:
                for c in range(C):
                    ctrl[exc[c]] = excitation[j, c]
                j += 1
            # a sub-step whose sensors nobody reads steps the sensor-less copy of the model (addr[3], 0: none)
            _call_mj_step(addr[0], addr[3] if sub < div - 1 and addr[3] != 0 else addr[1], addr[2])
            if aa != 0.0:
                for l in range(L):
                    filt[l] += ((sd[err[l]] - rest[l]) - filt[l]) * aa
        if has_stack:
            finish_tick(SR[k], sst, div)
        if aa != 0.0:
            for l in range(L):
                e[l] = filt[l]
        else:
            for l in range(L):
                e[l] = sd[err[l]] - rest[l]
        if has_noise:
            for l in range(L):
                e[l] += noise[k, l]
        for l in range(L):
            E[k, l] = e[l]
        if sf.shape[0] > 0:
            sensor_faults(sf, sv, shold, fnoise, k, tick, e)
        out = drives[k + delay + 1]
        if mode == MODE_CONTROLLER:
            K.update(ib, fb, e, reference[k], out)
        elif mode == MODE_PROBE:
            for m in range(M):
                out[m] = probe[k, m]
        else:
            for m in range(M):
                out[m] = 0.0
        if cthr.shape[0] > 0:
            for m in range(M):
                out[m] = pi_step(cthr, cwgt, cplay[m], out[m])
        if tick % record_divider == 0:
            row = (k - first) // record_divider
            for i in range(mon.shape[0]):
                P[row, i] = sd[mon[i]]
        if w_every > 0 and (tick - w_origin + 1) % w_every == 0:
            wflat = K.weights_view(ib, fb)
            for i in range(wflat.shape[0]):
                W[nw, i] = wflat[i]
            nw += 1
    return nw
