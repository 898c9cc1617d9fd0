"""Per-epoch metrics of the single-robot tasks, accumulated from the info of each step."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field


@dataclass
class EpochMetrics:
    """One row of the tidy metrics table."""

    steps: int = 0
    cumulative_reward: float = 0.0
    crashes: int = 0  # contacts with a wall or obstacle that began
    contact_steps: int = 0  # steps spent touching a wall or obstacle
    ir_near_max: int = 0  # the paper's crash: a reading close to the maximum
    bad_decisions: int = 0
    coverage: float = 0.0  # share of free 10 cm cells visited
    food_collected: int = 0
    steps_to_all_food: float = math.nan  # steps until the last item was eaten, if it was
    reality: dict = field(default_factory=dict)  # values drawn by domain randomization, by section.field

    def start(self, drawn: dict) -> None:
        """Take the episode's randomization draws (the env's ``drawn_reality``)."""
        self.reality = dict(drawn)

    def add(self, reward: float, info: dict, coverage: float) -> None:
        self.steps += 1
        self.cumulative_reward += reward
        self.crashes += bool(info["crash"])
        self.contact_steps += bool(info["contact"])
        self.ir_near_max += bool(info["ir_near_max"])
        self.bad_decisions += bool(info["bad_decision"])
        self.coverage = coverage
        self.food_collected += info["food_eaten"]
        if info["food_eaten"] and info["food_left"] == 0:
            self.steps_to_all_food = self.steps

    def row(self) -> dict:
        row = asdict(self)
        row.update({f"reality.{key}": value for key, value in row.pop("reality").items()})
        row["steps_per_food"] = self.steps / self.food_collected if self.food_collected else math.nan
        row["crashes_per_1000_steps"] = 1000.0 * self.crashes / self.steps if self.steps else math.nan
        return row
