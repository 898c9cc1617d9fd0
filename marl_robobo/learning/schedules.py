"""Exploration schedules: epsilon as a function of the epoch."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class LinearEpsilon:
    """The paper's schedule: ``start``, lowered by ``step`` after every epoch, never below ``end``."""

    start: float = 1.0
    end: float = 0.1
    step: float = 0.1

    def __call__(self, epoch: int) -> float:
        return max(self.end, round(self.start - self.step * epoch, 12))


@dataclass(frozen=True)
class ExponentialEpsilon:
    """``start * decay ** epoch``, never below ``end``."""

    start: float = 1.0
    end: float = 0.05
    decay: float = 0.8

    def __call__(self, epoch: int) -> float:
        return max(self.end, self.start * self.decay**epoch)


@dataclass(frozen=True)
class ConstantEpsilon:
    value: float = 0.1

    def __call__(self, epoch: int) -> float:
        return self.value


def make_schedule(kind: str, **params):
    """A schedule by name: ``linear``, ``exponential`` or ``constant``."""
    kinds = {"linear": LinearEpsilon, "exponential": ExponentialEpsilon, "constant": ConstantEpsilon}
    if kind not in kinds:
        raise ValueError(f"unknown epsilon schedule {kind!r}; choose one of {sorted(kinds)}")
    schedule = kinds[kind](**params)
    for epoch in range(3):
        eps = schedule(epoch)
        if not (0.0 <= eps <= 1.0 and math.isfinite(eps)):
            raise ValueError(f"{schedule} gives epsilon {eps} at epoch {epoch}; it must lie in [0, 1]")
    return schedule
