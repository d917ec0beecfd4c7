"""The files ``mslms identify`` writes: the identified models and the linearisation check, and their reader.

``identification.npz`` (compressed NumPy arrays):

==============  ==================  =================================================================
key             shape               what
==============  ==================  =================================================================
``fir``         (L, M, taps)        the FIR control path at the control rate (``PathIdentification.path``)
``arx_a``       (na, L, L)          the ARX model's error lags (``PathIdentification.arx``)
``arx_b``       (nb, L, M)          its input lags
``A``, ``B``,   (nx, nx), (nx, M),  the MuJoCo linearisation at the physics rate, drive -> error sensors
``C``, ``D``    (L, nx), (L, M)     (:func:`mslms.testbed.identify.linearization_check`)
``control_hz``  ()                  the control rate, Hz
``physics_hz``  ()                  the physics rate, Hz
==============  ==================  =================================================================

``identification.json``: ``scene`` (name), ``control_hz``, ``fir_taps``, ``arx_orders`` ([na, nb]),
``fir_fit_db`` and ``arx_fit_db`` (held-out fit per error sensor, dB, 2 decimals) and ``linearization``
(``max_abs_eig``, ``stable``, ``fit_db`` per sensor, ``modes``: ``freq_hz`` and ``zeta`` of each).

NumPy only: reading the files back loads neither MuJoCo nor numba.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.atomic import atomic_path, write_json

NPZ_NAME = "identification.npz"
JSON_NAME = "identification.json"


def identification_arrays(plant, ident, lin: dict) -> dict[str, np.ndarray | float]:
    """The arrays of ``identification.npz``, in the file's order.

    Parameters
    ----------
    plant : MujocoPlant
        The plant identified (its time step ``dt`` gives the physics rate).
    ident : PathIdentification
    lin : dict
        :func:`mslms.testbed.identify.linearization_check` of the plant (``A``, ``B``, ``C``, ``D``, ...).
    """
    return {
        "fir": ident.path.fir,
        "arx_a": ident.arx.a,
        "arx_b": ident.arx.b,
        "A": lin["A"],
        "B": lin["B"],
        "C": lin["C"],
        "D": lin["D"],
        "control_hz": ident.control_hz,
        "physics_hz": 1.0 / plant.dt,
    }


def identification_summary(scene_name: str, plant, ident, lin: dict) -> dict:
    """``identification.json``: the models' sizes and held-out fit, and the linearisation check (JSON-ready;
    the parameters as :func:`identification_arrays`')."""

    def per_sensor(db) -> dict[str, float]:
        return dict(zip(plant.error_names, np.round(db, 2).tolist(), strict=True))

    return {
        "scene": scene_name,
        "control_hz": ident.control_hz,
        "fir_taps": ident.path.n_taps,
        "arx_orders": [int(ident.arx.a.shape[0]), int(ident.arx.b.shape[0])],
        "fir_fit_db": per_sensor(ident.fir_fit_db),
        "arx_fit_db": per_sensor(ident.arx_fit_db),
        "linearization": {
            "max_abs_eig": lin["max_abs_eig"],
            "stable": lin["max_abs_eig"] < 1.0,
            "fit_db": per_sensor(lin["fit_db"]),
            "modes": lin["modes"],
        },
    }


def write_identification(out: str | Path, scene_name: str, plant, ident, lin: dict) -> tuple[Path, Path]:
    """Write ``identification.npz`` and ``identification.json`` into folder ``out``, each atomically;
    their paths (the parameters as :func:`identification_summary`'s)."""
    out = Path(out)
    npz = out / NPZ_NAME
    with atomic_path(npz) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **identification_arrays(plant, ident, lin))
    write_json(out / JSON_NAME, identification_summary(scene_name, plant, ident, lin))
    return npz, out / JSON_NAME


def read_identification(folder: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """The arrays of ``folder/identification.npz`` (loaded into memory) and ``folder/identification.json``."""
    folder = Path(folder)
    with np.load(folder / NPZ_NAME) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads((folder / JSON_NAME).read_text())
