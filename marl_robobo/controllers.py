"""Scripted Robobo controllers that read only what a real robot has: its IR readings.

:class:`Wanderer` is the course framework's scripted prey: forward, a random turn now and
then, and a turn away from whatever the front sensors feel. Its five difficulty levels are
the framework's (speed, turn speed, turn probability per step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_robobo.sim.geometry import IR_NAMES

FRONT_LEFT = [IR_NAMES.index(n) for n in ("FrontL", "FrontLL")]
FRONT_RIGHT = [IR_NAMES.index(n) for n in ("FrontR", "FrontRR")]
FRONT_CENTRE = IR_NAMES.index("FrontC")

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
    obstacle_threshold: float = 20.0  # IR reading above which something is ahead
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

    def act(self, readings: np.ndarray, rng: np.random.Generator) -> tuple[int, int]:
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
