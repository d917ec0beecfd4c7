"""Decentralised control: one SISO controller per actuator/sensor pair, behind the multichannel contract."""

from __future__ import annotations

import numpy as np

from .base import Controller
from .online import OnlinePath


class Decentralized:
    """One SISO controller per actuator/sensor pair (strut m drives on foot sensor m only)."""

    def __init__(self, controllers: list[Controller]):
        self.controllers = controllers
        self.name = controllers[0].name
        self.n_act = self.n_err = len(controllers)
        self.n_refs = controllers[0].n_refs
        # online identification is a multichannel controller's (scenes refuse it with this structure)
        self.online = OnlinePath()
        self._y = np.zeros(1)

    def update(self, e, r, out):
        y = self._y
        for m, c in enumerate(self.controllers):
            c.update(e[m : m + 1], r, out=y)
            out[m] = y[0]
        return out

    def reset(self):
        for c in self.controllers:
            c.reset()

    def warm_up(self) -> None:
        for c in self.controllers:
            c.warm_up()

    def arm_watchdog(self, mean_square: float, per_sensor=None) -> None:
        for m, c in enumerate(self.controllers):
            c.arm_watchdog(mean_square, None if per_sensor is None else [per_sensor[m]])

    def sensor_health(self) -> list[dict]:
        return [h for c in self.controllers for h in c.sensor_health()]

    def actuator_health(self) -> list[dict]:
        return []  # actuator supervision needs the online model of a multichannel controller

    def supervise_actuators(self) -> list[tuple[int, str]]:
        return []

    @property
    def weights(self) -> np.ndarray:
        return np.concatenate([c.weights for c in self.controllers], axis=0)

    @property
    def divergence(self):
        ds = [c.divergence for c in self.controllers if c.divergence is not None]
        return min(ds, key=lambda d: d.index) if ds else None

    def describe(self) -> dict:
        return self.controllers[0].describe() | {"structure": "decentralized", "n_act": self.n_act, "n_err": self.n_err}
