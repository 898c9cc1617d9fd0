"""The robot-facing interface that simulated and real Robobos share.

It follows the course framework's IRobobo: wheel commands held for a duration, the eight IR
readings, the front camera frame. Code written against it (a controller running a learned
Q-table, say) runs unchanged in the simulator and on a real robot.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class IRobobo(ABC):
    """One Robobo, simulated or real."""

    @abstractmethod
    def move(self, left: int, right: int, millis: int) -> None:
        """Drive the wheels at commands -100..100 for ``millis`` milliseconds, then return."""

    @abstractmethod
    def read_irs(self) -> list[float]:
        """The eight IR readings in the order BackL, BackR, FrontL, FrontR, FrontC, FrontRR, BackC, FrontLL."""

    @abstractmethod
    def read_image_front(self) -> np.ndarray:
        """The phone's front camera frame, a BGR uint8 image."""

    @abstractmethod
    def read_wheels(self) -> tuple[float, float]:
        """Left and right wheel rim speeds in m/s."""

    def stop(self) -> None:
        """Stop both wheels."""
        self.move(0, 0, 0)
