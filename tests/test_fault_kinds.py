"""Every fault kind, compiled against Python: the closed loop's two implementations apply each member of the
fault vocabularies the same way, bit for bit, before, during and after the fault's window."""

from __future__ import annotations

import numpy as np
import pytest

from mslms.testbed import loop_kernel
from mslms.testbed.fault_kinds import ACTUATOR_FAULTS, SENSOR_FAULTS, ActuatorFault, SensorFault, kind_name
from mslms.testbed.faults import PATH_FACTOR, LoopFaults, actuator_value_py, sensor_faults_py
from mslms.testbed.scene import Fault

TICKS = range(0, 12)  # the window is ticks [4, 8): before it (the hold follows), in it, after it
START, END = 4, 8


def _faults(sensor_kind=None, actuator_kind=None):
    sf = [[1, int(sensor_kind), START, END]] if sensor_kind is not None else []
    af = [[0, int(actuator_kind), START, END]] if actuator_kind is not None else []
    return LoopFaults(
        sf=np.array(sf, dtype=np.int64).reshape(-1, 4),
        sv=np.array([2.5] * len(sf)),
        af=np.array(af, dtype=np.int64).reshape(-1, 4),
        av=np.array([0.4] * len(af)),
        names=("f",),
    )


@pytest.mark.parametrize("kind", list(SensorFault), ids=kind_name)
def test_sensor_fault_compiled_equals_python(kind):
    rng = np.random.default_rng(int(kind))
    fnoise = rng.standard_normal((len(TICKS), 3))
    a, b = _faults(sensor_kind=kind), _faults(sensor_kind=kind)
    changed = False
    for k in TICKS:
        e = rng.standard_normal(3)
        ea, eb = e.copy(), e.copy()
        loop_kernel.sensor_faults(a.sf, a.sv, a.shold, fnoise, k, k, ea)
        sensor_faults_py(b, fnoise, k, k, eb)
        assert ea.tobytes() == eb.tobytes(), (kind, k)
        assert np.array_equal(ea[[0, 2]], e[[0, 2]])  # only its own channel
        changed |= not np.array_equal(ea, e, equal_nan=False)
        if not START <= k < END:
            assert ea.tobytes() == e.tobytes(), (kind, k)
    assert changed


@pytest.mark.parametrize("kind", list(ActuatorFault), ids=kind_name)
def test_actuator_fault_compiled_equals_python(kind):
    rng = np.random.default_rng(10 + int(kind))
    a, b = _faults(actuator_kind=kind), _faults(actuator_kind=kind)
    changed = False
    for k in TICKS:
        v = float(rng.standard_normal())
        va = loop_kernel.actuator_value(a.af, a.av, a.ahold, k, 0, v)
        vb = actuator_value_py(b, k, 0, v)
        assert np.float64(va).tobytes() == np.float64(vb).tobytes(), (kind, k)
        assert loop_kernel.actuator_value(a.af, a.av, a.ahold.copy(), k, 1, v) == v  # another stack
        changed |= va != v
        if not START <= k < END:
            assert va == v
    assert changed


@pytest.mark.parametrize("kind", list(ActuatorFault), ids=kind_name)
def test_every_actuator_fault_has_a_path_effect(kind):
    assert kind in PATH_FACTOR


@pytest.mark.parametrize(
    ("target", "name"), [("sensor", n) for n in SENSOR_FAULTS] + [("actuator", n) for n in ACTUATOR_FAULTS]
)
def test_a_scene_accepts_every_kind_by_name(target, name):
    errors = []
    Fault(name="f", target=target, channel="c", kind=name, value=1.0).check(lambda *a: errors.append(a))
    assert not errors
