"""Plants the controllers act on: the MuJoCo testbed (names resolved once)."""

from .mujoco_plant import MujocoPlant, PlantChannels, PlantError

__all__ = ["MujocoPlant", "PlantChannels", "PlantError"]
