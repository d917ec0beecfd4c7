"""Interactive 3D viewer (viser): ``mslms view SCENE``.

:mod:`.convert` (pure MuJoCo -> viser conversion), :mod:`.live` (the simulation thread),
:mod:`.replay` (a saved run played back), :mod:`.app` (server, GUI, drawing loop, port checks).
Nothing here is imported by ``import mslms``; viser is imported only by :mod:`.app`.
"""
