"""Interactive 3D viewer (viser): ``mslms view SCENE``.

:mod:`.convert` (pure MuJoCo -> viser conversion), :mod:`.live` (the simulation thread), :mod:`.replay` (a
saved run played back), :mod:`.scene_nodes` (the model's nodes and their poses), :mod:`.panel` (GUI controls,
live plots, status), :mod:`.panel_data` (what the panel shows, computed without viser), :mod:`.app` (the
viewer's composition, the drawing loop, server start and port checks).  Nothing here is imported by
``import mslms``; viser is imported by :mod:`.app` and :mod:`.panel` only.
"""
