"""Sensor gain faults found through the online path model's rows (mslms.control.sensor_health).

Oracles: a row scaled by g with its shape kept reads 20 log10 g with correlation 1 (closed form); one
sensor's row scaled 3 times while the others stay is a fault, at that sensor; the same scale on every row (a
stack's gain, seen at every sensor), a reshaped row (the plant moved) or two scaled rows are not; in a
controller, the supervisor judges once per refit, isolates the sensor for good (clean readings do not take it
back), reports the reason, and a reset takes it back.
"""

from __future__ import annotations

import numpy as np
import pytest

from mslms.control import make_controller
from mslms.control.base import Watchdog
from mslms.control.kernels.layout import O_NREFIT
from mslms.control.online import OnlinePath
from mslms.control.paths import ControlPath
from mslms.control.sensor_health import gain_fault, row_gains

RNG = np.random.default_rng(7)
S0 = RNG.standard_normal((4, 4, 32))


def test_a_scaled_row_reads_its_gain_with_its_shape_kept():
    s = S0.copy()
    s[2] *= 3.0
    gain_db, shape = row_gains(s, S0)
    assert gain_db[2] == pytest.approx(20 * np.log10(3.0), abs=1e-12)
    assert np.allclose(np.delete(gain_db, 2), 0.0, atol=1e-12) and np.allclose(shape, 1.0)
    with pytest.raises(ValueError, match="zero row"):
        row_gains(S0, np.zeros_like(S0))


@pytest.mark.parametrize(
    "change, want",
    [
        (lambda s: s.__setitem__(2, 3.0 * s[2]), (2, 20 * np.log10(3.0))),
        (lambda s: s.__setitem__(1, 0.1 * s[1]), (1, -20.0)),
        (lambda s: s.__imul__(3.0), None),  # every row: the plant or every stack, not one sensor
        (lambda s: s.__setitem__(2, 3.0 * RNG.standard_normal(s[2].shape)), None),  # reshaped: the plant moved
        (lambda s: (s.__setitem__(1, 3.0 * s[1]), s.__setitem__(2, 3.0 * s[2])), None),  # two at once
        (lambda s: s.__setitem__(2, 1.5 * s[2]), None),  # 3.5 dB: under the threshold
    ],
    ids=["x3", "x0.1", "all rows", "reshaped", "two rows", "small"],
)
def test_one_sensor_scaled_alone_is_the_fault(change, want):
    s = S0.copy()
    change(s)
    got = gain_fault(s, S0, [True] * 4)
    if want is None:
        assert got is None
    else:
        assert got[0] == want[0] and got[1] == pytest.approx(want[1], abs=1e-9)


def test_fewer_than_three_sensors_in_service_are_not_judged():
    s = S0.copy()
    s[2] *= 3.0
    assert gain_fault(s, S0, [True, False, True, False]) is None
    assert gain_fault(s, S0, [True, False, True, True]) == (2, pytest.approx(20 * np.log10(3.0)))


def _controller():
    path = ControlPath(fir=S0)
    online = OnlinePath(scheme="cleaned", noise_v=1.0, seed=0)
    c = make_controller(
        "fxlms", n_refs=2, n_act=4, n_err=4, path=path, mu=1e-6, online=online, watchdog=Watchdog(isolate_sensors=True)
    )
    c.warm_up()
    return c


def test_the_controller_isolates_a_scaled_sensor_once_per_refit_and_for_good():
    c = _controller()
    k = c.kernel
    sp = k.view("sp")
    sp[2] *= 3.0
    assert c.supervise_sensors() == []  # no refit yet: nothing is judged on a model still learning
    k.section("os")[O_NREFIT] = 1.0  # as a refit's swap counts it
    (found,) = c.supervise_sensors()
    assert found[0] == 2 and found[1] == pytest.approx(20 * np.log10(3.0))
    health = c.sensor_health()
    assert health[2]["isolated"] and health[2]["reason"].startswith("gain changed")
    rng = np.random.default_rng(1)
    for _ in range(3000):  # clean readings, more than recover_samples: an implausible sensor would come back
        c.update(1e-3 * rng.standard_normal(4), rng.standard_normal(2), out=np.zeros(4))
    assert c.sensor_health()[2]["isolated"]
    assert c.supervise_sensors() == []  # judged once per refit
    c.reset()
    assert not c.sensor_health()[2]["isolated"]
