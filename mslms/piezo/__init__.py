"""Smart-material actuators: the piezo stack's hysteresis, creep and amplifier between the drive and the force.

Pure numerics (numpy and numba, no MuJoCo): :mod:`.hysteresis` (Prandtl–Ishlinskii, its inverse, Bouc–Wen),
:mod:`.stack` (the per-physics-step stack model the closed loop applies, and its record).
"""
