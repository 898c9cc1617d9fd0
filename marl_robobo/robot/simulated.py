"""A simulated Robobo behind the shared :class:`~marl_robobo.robot.interface.IRobobo` interface."""

from __future__ import annotations

import numpy as np

from marl_robobo.robot.interface import IRobobo
from marl_robobo.sim.world import World


class SimRobobo(IRobobo):
    """One robot of a :class:`World`. ``move`` advances the whole world by the duration."""

    def __init__(self, world: World, robot: str | int = 0):
        self.world = world
        self.index = world.robot(robot).index

    def move(self, left: int, right: int, millis: int) -> None:
        if millis < 0:
            raise ValueError(f"millis must be >= 0, got {millis}")
        self.world.set_wheels(self.index, left, right)
        if millis:
            self.world.step(millis / 1000.0)

    def read_irs(self) -> list[float]:
        return self.world.ir().readings[self.index].tolist()

    def read_image_front(self) -> np.ndarray:
        return self.world.camera_frame(self.index).copy()

    def read_wheels(self) -> tuple[float, float]:
        return self.world.robots[self.index].wheel_speeds

    def pose(self) -> tuple[float, float, float]:
        """(x, y, heading) in m and rad: only the simulator knows this."""
        return tuple(float(v) for v in self.world.poses[self.index])
