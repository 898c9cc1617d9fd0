"""Task 3 of the paper: a predator Robobo chasing a red prey Robobo.

The predator's 12 states and rewards are the paper's; a learning prey gets the mirror table
of its own (the predator seen far or close, left, centre or right; obstacles; nothing) and
the mirror rewards: a reward for every step it survives, penalties when a predator sees it
close and when it is captured. A capture is contact between a predator and a prey.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_robobo.sim.vision import Blob
from marl_robobo.tasks.actions import CHASE_ACTIONS, Action
from marl_robobo.tasks.perception import BlobStates, IRStates, target_state, target_states

PREDATOR_STATES: tuple[str, ...] = target_states("prey")
PREDATOR_REWARDS: tuple[float, ...] = (5, 5, 5, 10, 20, 10, -10, -10, -10, -10, -10, -10)
PREY_STATES: tuple[str, ...] = target_states("predator")
SEEN = range(0, 6)  # state indices in which the target is in view
SEEN_CLOSE = range(3, 6)
OBSTACLE = range(6, 9)  # object front, left, right


@dataclass(frozen=True)
class PreyRewards:
    """The named reward terms of a learning prey."""

    survive: float = 1.0  # every step it is not captured
    seen_close: float = -5.0  # for each predator that sees it close
    captured: float = -50.0


@dataclass(frozen=True)
class Chase:
    """The predator's and the learning prey's tables, and optional terms for the predator.

    The paper's table pays -10 alike for searching open floor, shuttling in front of a wall
    and pushing against one, and pays for keeping the prey in view, which a capture ends.
    Named terms, all 0 in the paper, change that: ``capture_reward`` per prey captured,
    ``collision_reward`` in every step the body touches a wall or an obstacle, and
    ``obstacle_reward`` in every step spent in an object state.
    """

    ir: IRStates = IRStates()
    blobs: BlobStates = BlobStates()
    prey_rewards: PreyRewards = PreyRewards()
    capture_reward: float = 0.0
    collision_reward: float = 0.0
    obstacle_reward: float = 0.0
    last_seen_steps: int | None = None  # steps "last seen" lasts after the target leaves view (None: until the next sighting)
    name: str = "predator_prey"
    predator_states: tuple[str, ...] = PREDATOR_STATES
    prey_states: tuple[str, ...] = PREY_STATES
    predator_rewards: tuple[float, ...] = PREDATOR_REWARDS
    actions: tuple[Action, ...] = CHASE_ACTIONS
    prey_colour: str = "red"
    predator_colour: str = "yellow"

    def role(self, role: str) -> "ChaseRole":
        """The chase as one robot of ``role`` (``"predator"`` or ``"prey"``) senses and acts in it."""
        return ChaseRole(self, role)

    def predator_terms(self, state: int, captures: int, touching: bool = False) -> dict[str, float]:
        terms = {"state": float(self.predator_rewards[state])}
        if self.capture_reward:
            terms["capture"] = self.capture_reward * captures
        if self.collision_reward:
            terms["collision"] = self.collision_reward * touching
        if self.obstacle_reward:
            terms["obstacle"] = self.obstacle_reward if state in OBSTACLE else 0.0
        return terms

    def prey_terms(self, seen_close_by: int, captured: bool) -> dict[str, float]:
        r = self.prey_rewards
        return {
            "survive": 0.0 if captured else r.survive,
            "seen_close": r.seen_close * seen_close_by,
            "captured": r.captured if captured else 0.0,
        }


@dataclass(frozen=True)
class ChaseRole:
    """One robot's side of the chase, from what that robot alone senses: its table's name,
    states and actions, the colour it looks for (a predator the prey's, a prey the
    predator's) and its state from its own readings and target blob, as a single-robot task
    has them; the environment and the robot controller both take a robot's state from here."""

    chase: Chase
    role: str  # "predator" or "prey"
    needs_camera: bool = True
    action_mask = None  # every action may be taken in every state

    def __post_init__(self):
        if self.role not in ("predator", "prey"):
            raise ValueError(f"a chase role is 'predator' or 'prey', got {self.role!r}")

    @property
    def name(self) -> str:
        return f"{self.chase.name}.{self.role}"

    @property
    def states(self) -> tuple[str, ...]:
        return self.chase.predator_states if self.role == "predator" else self.chase.prey_states

    @property
    def actions(self) -> tuple[Action, ...]:
        return self.chase.actions

    @property
    def colour(self) -> str:
        return self.chase.prey_colour if self.role == "predator" else self.chase.predator_colour

    def state(self, readings: np.ndarray, blob: Blob | None, memory: dict) -> int:
        return target_state(self.chase.ir, self.chase.blobs, readings, blob, memory, last_seen_steps=self.chase.last_seen_steps)
