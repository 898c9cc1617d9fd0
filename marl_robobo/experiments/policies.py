"""Policies that drive a single-robot task: a learned table's greedy policy and the baselines.

Policies see what a real robot's controller would: the discrete state and the step's info
(IR readings, the blob). The baselines are a uniformly random policy and a hand-written
Braitenberg-style controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_robobo.envs.single_agent import RoboboTaskEnv
from marl_robobo.learning import QTable, allowed_actions, check_epsilon, epsilon_greedy_action


class TablePolicy:
    """The greedy policy of a Q-table (random among tied values); with ``epsilon``, a uniformly
    random action instead at that share of the steps (a controller that dithers out of the
    loops a deterministic one can be caught in), named ``learned_eps<epsilon>``, one allowed by
    the task's action mask where it has one."""

    def __init__(self, table: QTable, epsilon: float = 0.0):
        self.table, self.epsilon = table, check_epsilon(epsilon)
        self.name = f"learned_eps{epsilon:g}" if epsilon else "learned"
        self.allowed = None

    def check(self, env: RoboboTaskEnv) -> None:
        self.table.check_fits(env.task.name, env.task.states, [a.name for a in env.task.actions])
        self.allowed = allowed_actions(env.task.action_mask)

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        allowed = self.allowed[state] if self.allowed is not None else None
        return epsilon_greedy_action(self.table.values[state], self.epsilon, rng, allowed)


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
    stronger side (or, with the chase's actions, backs off and then turns away on the spot),
    for up to ``escape_steps`` steps while the front stays blocked. When its task looks for a
    target (foraging, the chase) and none is in view, it arcs left, searching.

    The same controller drives a single-robot env (:meth:`check`) and a predator of the
    chase (:meth:`check_chase`); it reads only what a real robot's controller would, the
    step's info: the IR readings and the target blob.
    """

    name: str = "braitenberg"
    escape_steps: int = 5
    reach: float = 0.5

    def check(self, env: RoboboTaskEnv) -> None:
        self._prepare(env.task.ir, [a.name for a in env.task.actions], env.task.needs_camera)

    def check_chase(self, env) -> None:
        """Drive a predator of a predator-prey parallel env."""
        self._prepare(env.task.ir, [a.name for a in env.task.actions], True)

    def _prepare(self, ir, actions: list[str], search: bool) -> None:
        self.ir, self.actions, self.search = ir, actions, search
        arcs = "back_left" in actions
        # Swinging the front away from the left: an arc back-left, or a clockwise turn.
        self._away_from = {"left": "back_left" if arcs else "turn_cw_or_forwards", "right": "back_right" if arcs else "turn_ccw_or_forwards"}
        self._escape, self._escape_action = 0, self._away_from["left"]

    def act(self, state: int, info: dict, rng: np.random.Generator) -> int:
        readings, t = info["ir"], self.ir.threshold * self.reach
        left, right = self.ir.strongest(readings, "left"), self.ir.strongest(readings, "right")
        blocked = self.ir.strongest(readings, "front") > t or (left > t and right > t)
        if info["sees_target"]:
            x = info["blob_x"]
            name = "up_left" if x < 1 / 3 else "up_right" if x > 2 / 3 else "forwards"
        elif blocked:
            if not self._escape:
                self._escape, self._escape_action = self.escape_steps, self._away_from["left" if left > right else "right"]
            self._escape -= 1
            # The chase has no reversing arcs: it backs off straight, then turns on the spot.
            reversing = "back_left" not in self.actions and self._escape >= self.escape_steps // 2
            name = "backwards" if reversing else self._escape_action
        elif left > t or right > t:
            name = "up_right" if left > right else "up_left"
        else:
            name = "up_left" if self.search else "forwards"
        if not blocked:
            self._escape = 0
        return self.actions.index(name)


def chase_drivers(env, policy: str) -> dict[str, BraitenbergPolicy]:
    """The scripted predators of a chase baseline: each predator of ``env`` driven by the
    Braitenberg controller for ``policy="braitenberg"``, none otherwise."""
    if policy != "braitenberg":
        return {}
    drivers = {agent: BraitenbergPolicy() for agent in env.possible_agents if agent.startswith("predator")}
    for driver in drivers.values():
        driver.check_chase(env)
    return drivers
