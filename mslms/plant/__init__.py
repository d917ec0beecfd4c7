"""Plants the controllers act on: the MuJoCo testbed (names resolved once)."""

from .mujoco_plant import MujocoPlant, PlantError

__all__ = ["MujocoPlant", "PlantError"]
