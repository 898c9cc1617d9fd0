"""From raw sensing to the paper's discrete states: IR groups and camera blobs.

The paper names IR states ("object front", "object left", ...) without saying which sensors
make them, at what threshold, or which wins when several fire. Our decisions, all
configurable through :class:`IRStates`:

- front: FrontC; left: FrontL and FrontLL; right: FrontR and FrontRR; back-left: BackL;
  back-right: BackR; BackC alone counts as both back sensors.
- a sensor "detects" when its reading exceeds ``threshold``. Thresholds are in the units of
  the simulated 3-ray response, so each names a distance (20: about 11 cm, 8: about 18 cm).
  Under the hardware-fitted response (``response="hardware"``, a real robot's curve) the
  readings are first turned into the simulated reading at the distance they stand for, so a
  threshold keeps its distance on every profile: it is calibrated per response curve.
- priority (``priority="front"``): front, then the side whose strongest reading is higher,
  then both back sensors, back-left, back-right. Both side groups firing at once also counts
  as front: the robot is in a corridor or a corner and should not turn either way. With
  ``priority="stronger"`` the back states come first when a back sensor reads higher than
  every front one: a robot wedged between an obstacle ahead and a nearer one behind is told
  about the nearer one, rather than reversing into it.

For the camera, the largest blob of the target colour is "close" when it fills at least
``close_area`` of the frame, and "left" or "right" when its centroid lies in the outer
thirds of the image.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from marl_robobo.sim.geometry import IR_NAMES
from marl_robobo.sim.sensors import MIN_DISTANCE, SIM_EXPONENT, SIM_GAIN, simulated_equivalent
from marl_robobo.sim.vision import Blob


class Obstacle(enum.IntEnum):
    NONE = 0
    FRONT = 1
    LEFT = 2
    RIGHT = 3
    BACK_LEFT = 4
    BACK_RIGHT = 5
    BACK_BOTH = 6


class Side(enum.IntEnum):
    LEFT = 0
    CENTRE = 1
    RIGHT = 2


def sim_reading_at(distance: float, rays: int = 3) -> float:
    """The simulated IR reading of a flat surface ``distance`` m straight ahead (all rays hit)."""
    return rays * SIM_GAIN * max(distance, MIN_DISTANCE) ** -SIM_EXPONENT


def _indices(names: tuple[str, ...]) -> list[int]:
    unknown = [n for n in names if n not in IR_NAMES]
    if unknown:
        raise ValueError(f"unknown IR sensor name(s) {unknown}; the sensors are {list(IR_NAMES)}")
    return [IR_NAMES.index(n) for n in names]


@dataclass(frozen=True)
class IRStates:
    """Which IR sensors make up each direction, and the reading above which one detects."""

    threshold: float = 20.0  # simulated response: about 0.11 m for a 3-ray fan
    near_max: float = sim_reading_at(0.02)  # a reading this high is the paper's "crash"
    front: tuple[str, ...] = ("FrontC",)
    left: tuple[str, ...] = ("FrontL", "FrontLL")
    right: tuple[str, ...] = ("FrontR", "FrontRR")
    back_left: tuple[str, ...] = ("BackL",)
    back_right: tuple[str, ...] = ("BackR",)
    back_both: tuple[str, ...] = ("BackC",)
    priority: str = "front"  # or "stronger": see the module docstring
    response: str = "simulation"  # the response curve the readings come from: "simulation" or "hardware"
    _groups: dict = field(init=False, repr=False, compare=False)

    GROUPS = ("front", "left", "right", "back_left", "back_right", "back_both")
    PRIORITIES = ("front", "stronger")
    RESPONSES = ("simulation", "hardware")

    def __post_init__(self) -> None:
        if self.priority not in self.PRIORITIES:
            raise ValueError(f"IR state priority must be one of {list(self.PRIORITIES)}, got {self.priority!r}")
        if self.response not in self.RESPONSES:
            raise ValueError(f"IR response must be one of {list(self.RESPONSES)}, got {self.response!r}")
        object.__setattr__(self, "_groups", {k: _indices(getattr(self, k)) for k in self.GROUPS})

    def calibrated(self, readings: np.ndarray) -> list[float]:
        """The readings in simulated-response units, where the thresholds are set."""
        return simulated_equivalent(readings) if self.response == "hardware" else readings.tolist()

    def strongest_by_group(self, readings: np.ndarray) -> dict[str, float]:
        """The highest calibrated reading of each group's sensors (0 for an empty group).

        Plain Python on purpose: for eight numbers it is several times faster than NumPy.
        """
        values = self.calibrated(readings)
        out = {}
        for name, indices in self._groups.items():
            best = 0.0
            for i in indices:
                if values[i] > best:
                    best = values[i]
            out[name] = best
        return out

    def strongest(self, readings: np.ndarray, group: str) -> float:
        """The highest reading of one group's sensors (0 for an empty group)."""
        return self.strongest_by_group(readings)[group]

    def classify(self, readings: np.ndarray) -> Obstacle:
        """The obstacle state of eight IR readings (in IR_NAMES order)."""
        t = self.threshold
        if max(self.calibrated(readings)) <= t:  # the usual case: nothing in range
            return Obstacle.NONE
        g = self.strongest_by_group(readings)
        if self.priority == "stronger" and max(g["back_left"], g["back_right"], g["back_both"]) > max(
            g["front"], g["left"], g["right"]
        ):
            return self._back(g, t)
        left, right = g["left"], g["right"]
        if g["front"] > t or (left > t and right > t):
            return Obstacle.FRONT
        if left > t or right > t:
            return Obstacle.LEFT if left >= right else Obstacle.RIGHT
        return self._back(g, t)

    @staticmethod
    def _back(g: dict[str, float], t: float) -> Obstacle:
        back_left, back_right = g["back_left"] > t, g["back_right"] > t
        if g["back_both"] > t or (back_left and back_right):
            return Obstacle.BACK_BOTH
        if back_left:
            return Obstacle.BACK_LEFT
        if back_right:
            return Obstacle.BACK_RIGHT
        return Obstacle.NONE

    def near_maximum(self, readings: np.ndarray) -> bool:
        return max(self.calibrated(readings)) >= self.near_max


@dataclass(frozen=True)
class BlobStates:
    """Far or close, left, centre or right, from the largest blob of the target colour."""

    close_area: float = 0.02  # share of the frame a blob must fill to be "close"
    centre_band: tuple[float, float] = (1 / 3, 2 / 3)  # centroid x (0 left .. 1 right) of "centre"

    def side(self, blob: Blob) -> Side:
        lo, hi = self.centre_band
        return Side.LEFT if blob.x < lo else Side.RIGHT if blob.x > hi else Side.CENTRE

    def close(self, blob: Blob) -> bool:
        return blob.area_fraction >= self.close_area


def target_state(ir: IRStates, blobs: BlobStates, readings: np.ndarray, blob: Blob | None, memory: dict,
                 priority: str = "target", last_seen_steps: int | None = None, search_steps: int | None = None) -> int:  # fmt: skip
    """The 12-state table shared by foraging and predator-prey, as an index:

    0-2 target far left/centre/right, 3-5 target close left/centre/right, 6-8 object
    front/left/right, 9-10 nothing but last seen left/right, 11 nothing. A visible target wins
    over an obstacle (the paper's table, ``priority="target"``); with
    ``priority="obstacle_ahead"`` an obstacle close ahead (front, front-left or front-right)
    wins over a target in view, so that a robot pressed against a wall with food beyond it is
    told about the wall. ``memory`` keeps the side of the last sighting between steps, and how
    many steps ago it was. The paper does not say how long "last seen" lasts: by default it
    lasts until the next sighting, so "nothing" is only met before the first one; with
    ``last_seen_steps=k`` it lasts k steps, and after that the robot is in "nothing" again,
    where a table can learn to go and look elsewhere rather than turn on the spot.

    With ``search_steps=k`` a 13th state, 12 "nothing_searching", takes over from "nothing"
    once the target has been out of view for more than k steps (or was never seen in k): a
    table that scans on the spot in "nothing" can learn to drive on from there, and a reactive
    table is not left scanning forever where nothing can be seen.
    """
    if blob is not None:
        memory["last_seen"], memory["since"] = (Side.LEFT if blob.x < 0.5 else Side.RIGHT), 0
        if priority == "obstacle_ahead":
            ahead = ir.classify(readings)
            if ahead in (Obstacle.FRONT, Obstacle.LEFT, Obstacle.RIGHT):
                return 6 + (int(ahead) - 1)
        return (3 if blobs.close(blob) else 0) + int(blobs.side(blob))
    memory["since"] = memory.get("since", 0) + 1
    obstacle = ir.classify(readings)
    if obstacle in (Obstacle.FRONT, Obstacle.LEFT, Obstacle.RIGHT):
        return 6 + (int(obstacle) - 1)
    last = memory.get("last_seen")
    if last is None or (last_seen_steps is not None and memory["since"] > last_seen_steps):
        return 12 if search_steps is not None and memory["since"] > search_steps else 11
    return 9 if last == Side.LEFT else 10


def target_states(target: str, searching: bool = False) -> tuple[str, ...]:
    """The labels of :func:`target_state`, the target named ``target``; with ``searching``,
    the 13th state that ``search_steps`` adds."""
    seen = [f"{target}_{d}_{s}" for d in ("far", "close") for s in ("left", "centre", "right")]
    searched = ("nothing_searching",) if searching else ()
    return (*seen, "object_front", "object_left", "object_right", "nothing_last_seen_left", "nothing_last_seen_right", "nothing", *searched)
