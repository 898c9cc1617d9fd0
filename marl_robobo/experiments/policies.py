"""Policies that drive a single-robot task: a learned table's greedy policy and the baselines.

Policies see what a real robot's controller would: the discrete state and the step's info
(IR readings, the blob). The baselines are a uniformly random policy and a hand-written
Braitenberg-style controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_robobo.envs.single_agent import RoboboTaskEnv
from marl_robobo.learning import QTable, greedy_action


class TablePolicy:
    """The greedy policy of a Q-table (random among tied values)."""

    def __init__(self, table: QTable):
        self.table = table
        self.name = "learned"

    def check(self, env: RoboboTaskEnv) -> None:
        self.table.check_fits(env.task.name, env.task.states, [a.name for a in env.task.actions])

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        return greedy_action(self.table.values[state], rng)


class RandomPolicy:
    name = "random"

    def check(self, env: RoboboTaskEnv) -> None:
        self.n = env.action_space.n

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        return int(rng.integers(self.n))


@dataclass
class BraitenbergPolicy:
    """Steer away from the stronger side's IR and towards a seen blob; else drive on.

    It reacts from ``reach`` times as far as the task's IR threshold (a reading that much
    lower). Blocked ahead, it reverses along an arc that swings its front away from the
    stronger side, for up to ``escape_steps`` steps while the front stays blocked. For
    foraging without a blob in view it arcs left, searching.
    """

    name: str = "braitenberg"
    escape_steps: int = 5
    reach: float = 0.5

    def check(self, env: RoboboTaskEnv) -> None:
        self.ir = env.task.ir
        self.actions = [a.name for a in env.task.actions]
        self.search = env.task.needs_camera
        self._escape, self._escape_action = 0, "back_left"

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        readings, t = info["ir"], self.ir.threshold * self.reach
        left, right = self.ir.strongest(readings, "left"), self.ir.strongest(readings, "right")
        blocked = self.ir.strongest(readings, "front") > t or (left > t and right > t)
        if info["sees_target"]:
            x = info["blob_x"]
            name = "up_left" if x < 1 / 3 else "up_right" if x > 2 / 3 else "forwards"
        elif blocked:
            if not self._escape:  # back_left swings the front right, away from the left
                self._escape, self._escape_action = self.escape_steps, "back_left" if left > right else "back_right"
            self._escape -= 1
            name = self._escape_action
        elif left > t or right > t:
            name = "up_right" if left > right else "up_left"
        else:
            name = "up_left" if self.search else "forwards"
        if not blocked:
            self._escape = 0
        return self.actions.index(name)
