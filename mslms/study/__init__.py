"""Studies: parameter sweeps and Monte Carlo draws over a scene, each point a full run, executed on Dask.

- :mod:`~mslms.study.sweep`: the points of a study (grids, random draws, controllers), their stable ids, and
  the scene of each point, validated up front exactly as ``mslms run --set`` validates (no MuJoCo needed);
- :mod:`~mslms.study.executor`: the Dask side: a local cluster of single-threaded worker processes or an
  existing scheduler, the worker warm-up, and the task that runs one point on a worker;
- :mod:`~mslms.study.results`: one row per point, the per-point files, ``sweep.csv``/``sweep.json`` and the
  worst-case table; :mod:`~mslms.study.figures`: attenuation against each swept parameter, the robustness map;
- :mod:`~mslms.study.runner`: ``mslms sweep`` put together (validate, resume, execute, write).

Importing this package loads neither MuJoCo nor Dask; the executor loads Dask when a sweep runs.
"""
