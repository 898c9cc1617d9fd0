"""Scripted Robobo controllers that read only what a real robot has: IR readings and a blob.

:class:`Wanderer` is the course framework's scripted prey: forward, a random turn now and
then, and a turn away from whatever the front sensors feel. Its five difficulty levels are
the framework's (speed, turn speed, turn probability per step). :class:`Evasive` turns away
from a predator it sees or feels; :class:`Stationary` stands still, for debugging.
Every controller's ``act(readings, blob, rng)`` gives the wheel commands of one step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_robobo.sim.geometry import IR_NAMES

FRONT_LEFT = [IR_NAMES.index(n) for n in ("FrontL", "FrontLL")]
FRONT_RIGHT = [IR_NAMES.index(n) for n in ("FrontR", "FrontRR")]
FRONT_CENTRE = IR_NAMES.index("FrontC")
BACK = [IR_NAMES.index(n) for n in ("BackL", "BackR", "BackC")]

#: (wheel speed, turn speed, turn probability) of the course framework's five levels.
WANDERER_LEVELS: dict[int, tuple[int, int, float]] = {
    1: (5, 5, 0.02),
    2: (10, 10, 0.03),
    3: (20, 10, 0.06),
    4: (40, 20, 0.08),
    5: (70, 30, 0.1),
}


@dataclass
class Wanderer:
    """Go forward, turn at random with a small probability, turn away from obstacles ahead."""

    speed: int = 20
    turn_speed: int = 10
    turn_probability: float = 0.06
    obstacle_threshold: float = 20.0  # IR reading above which something is ahead (simulated-response units, ~11 cm)
    turn_steps: int = 4  # control steps a random turn lasts

    @classmethod
    def level(cls, difficulty: int, **kwargs) -> "Wanderer":
        if difficulty not in WANDERER_LEVELS:
            raise ValueError(f"difficulty must be one of {sorted(WANDERER_LEVELS)}, got {difficulty}")
        speed, turn, prob = WANDERER_LEVELS[difficulty]
        return cls(speed=speed, turn_speed=turn, turn_probability=prob, **kwargs)

    def __post_init__(self) -> None:
        self._turning = 0
        self._direction = 1

    def act(self, readings: np.ndarray, blob, rng: np.random.Generator) -> tuple[int, int]:
        """Wheel commands (left, right) for one control step, from the eight IR readings."""
        left = max(readings[i] for i in FRONT_LEFT)
        right = max(readings[i] for i in FRONT_RIGHT)
        centre = readings[FRONT_CENTRE]
        if max(left, right, centre) > self.obstacle_threshold:
            self._turning = 0
            away = -1 if left >= right else 1  # -1: turn right (clockwise), away from the left
            spin = max(self.turn_speed, self.speed)
            return (spin, -spin) if away < 0 else (-spin, spin)
        if self._turning == 0 and rng.random() < self.turn_probability:
            self._turning = self.turn_steps
            self._direction = 1 if rng.random() < 0.5 else -1
        if self._turning:
            self._turning -= 1
            return (-self.turn_speed, self.turn_speed) if self._direction > 0 else (self.turn_speed, -self.turn_speed)
        return self.speed, self.speed


@dataclass
class Evasive(Wanderer):
    """A wanderer that flees: a predator in view makes it turn away from the predator's side
    at full turn speed; something felt behind makes it speed forwards."""

    speed: int = 40
    turn_speed: int = 40
    turn_probability: float = 0.05
    flee_speed: int = 70

    def act(self, readings: np.ndarray, blob, rng: np.random.Generator) -> tuple[int, int]:
        if blob is not None:
            self._turning = 0
            turn = self.turn_speed
            return (-turn, turn) if blob.x > 0.5 else (turn, -turn)  # predator on the right: turn left
        behind = max(readings[i] for i in BACK)
        if behind > self.obstacle_threshold and max(readings[i] for i in (*FRONT_LEFT, *FRONT_RIGHT, FRONT_CENTRE)) <= self.obstacle_threshold:
            return self.flee_speed, self.flee_speed
        return super().act(readings, blob, rng)


@dataclass
class Stationary:
    """Does not move."""

    def act(self, readings: np.ndarray, blob, rng: np.random.Generator) -> tuple[int, int]:
        return 0, 0


def scripted(controller: str, difficulty: int = 3):
    """The scripted controller a scenario names for a prey."""
    if controller == "wanderer":
        return Wanderer.level(difficulty)
    if controller == "evasive":
        return Evasive()
    if controller == "stationary":
        return Stationary()
    raise ValueError(f"no scripted controller named {controller!r}")
