"""Coverage: the share of the arena's free 10 cm cells a robot has visited."""

from __future__ import annotations

import numpy as np

from marl_robobo.sim import geometry
from marl_robobo.sim.scenario import Scenario

CELL = 0.10  # m


class Coverage:
    """Counts the free cells visited by a robot's axle centre."""

    def __init__(self, scenario: Scenario, cell: float = CELL):
        self.cell = cell
        nx = int(np.ceil(scenario.arena.width / cell))
        ny = int(np.ceil(scenario.arena.length / cell))
        centres = np.stack(np.meshgrid((np.arange(nx) + 0.5) * cell, (np.arange(ny) + 0.5) * cell, indexing="ij"), axis=-1)
        points = centres.reshape(-1, 2)
        free = np.ones(len(points), dtype=bool)
        for shape in geometry.obstacle_outlines(scenario):
            free &= geometry.outside(points, shape)
        self.free = free.reshape(nx, ny)
        self.visited = np.zeros_like(self.free)

    def reset(self) -> None:
        self.visited[:] = False

    def visit(self, x: float, y: float) -> int:
        """Mark the cell under (x, y); returns 1 if it is a free cell not visited before."""
        i = min(max(int(x / self.cell), 0), self.free.shape[0] - 1)
        j = min(max(int(y / self.cell), 0), self.free.shape[1] - 1)
        if self.visited[i, j] or not self.free[i, j]:
            return 0
        self.visited[i, j] = True
        return 1

    @property
    def share(self) -> float:
        return float(self.visited.sum() / self.free.sum())
