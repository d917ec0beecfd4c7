"""The files ``mslms identify`` writes (:mod:`mslms.testbed.identification_file`): the documented arrays in
their order, the summary's keys, written atomically and read back; from a synthetic identification (no
simulation).
"""

from __future__ import annotations

import json
import types
import zipfile

import numpy as np

from mslms.control import ARXModel, ControlPath
from mslms.testbed.identification_file import (
    JSON_NAME,
    NPZ_NAME,
    identification_summary,
    read_identification,
    write_identification,
)

ARRAYS = ["fir", "arx_a", "arx_b", "A", "B", "C", "D", "control_hz", "physics_hz"]


def _identified():
    """(plant, identification, linearisation) as the testbed gives them, two sensors and two actuators."""
    rng = np.random.default_rng(3)
    ident = types.SimpleNamespace(
        path=ControlPath(fir=rng.normal(size=(2, 2, 8))),
        arx=ARXModel(a=rng.normal(size=(3, 2, 2)), b=rng.normal(size=(4, 2, 2))),
        fir_fit_db=np.array([-20.123, -31.987]),
        arx_fit_db=np.array([-12.555, -9.004]),
        control_hz=10000.0,
    )
    plant = types.SimpleNamespace(error_names=["foot0:z", "foot1:z"], dt=5e-5)
    lin = {
        "A": rng.normal(size=(4, 4)),
        "B": rng.normal(size=(4, 2)),
        "C": rng.normal(size=(2, 4)),
        "D": np.zeros((2, 2)),
        "max_abs_eig": 0.999,
        "fit_db": [-40.1234, -50.5678],
        "modes": [{"freq_hz": 100.5, "zeta": 0.05}],
    }
    return plant, ident, lin


def test_write_then_read_gives_the_documented_arrays_and_summary(tmp_path):
    plant, ident, lin = _identified()
    npz, js = write_identification(tmp_path, "bench", plant, ident, lin)
    assert (npz, js) == (tmp_path / NPZ_NAME, tmp_path / JSON_NAME)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([NPZ_NAME, JSON_NAME])  # no temporary left
    with zipfile.ZipFile(npz) as z:
        assert [n.removesuffix(".npy") for n in z.namelist()] == ARRAYS
    arrays, summary = read_identification(tmp_path)
    np.testing.assert_array_equal(arrays["fir"], ident.path.fir)
    np.testing.assert_array_equal(arrays["arx_b"], ident.arx.b)
    np.testing.assert_array_equal(arrays["C"], lin["C"])
    assert float(arrays["physics_hz"]) == 20000.0 and float(arrays["control_hz"]) == 10000.0
    assert summary == json.loads(json.dumps(identification_summary("bench", plant, ident, lin)))
    assert summary["fir_taps"] == 8 and summary["arx_orders"] == [3, 4]
    assert summary["fir_fit_db"] == {"foot0:z": -20.12, "foot1:z": -31.99}
    assert summary["linearization"]["stable"] is True
    assert summary["linearization"]["fit_db"] == {"foot0:z": -40.12, "foot1:z": -50.57}
