"""Tasks 1 and 2 of the paper: obstacle avoidance and foraging, for one robot.

Each task is its state table, its reward table and its metrics; the Gymnasium environments in
:mod:`marl_robobo.envs` run them on the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from marl_robobo.sim.vision import Blob
from marl_robobo.tasks.actions import MOVE_ACTIONS, Action, turn_of
from marl_robobo.tasks.perception import BlobStates, IRStates, Obstacle, target_state, target_states

OA_STATES: tuple[str, ...] = (
    "object_front",
    "object_left",
    "object_right",
    "object_back_left",
    "object_back_right",
    "object_back_left_and_right",
    "nothing",
)
OA_REWARDS: tuple[float, ...] = (-1, -1, -1, -1, -1, -1, 1)
_OA_STATE_OF = {
    Obstacle.FRONT: 0,
    Obstacle.LEFT: 1,
    Obstacle.RIGHT: 2,
    Obstacle.BACK_LEFT: 3,
    Obstacle.BACK_RIGHT: 4,
    Obstacle.BACK_BOTH: 5,
    Obstacle.NONE: 6,
}
#: The paper's bad decision: turning towards the side where the obstacle is, instead of away.
#: With an obstacle ahead on one side, that is any move that swings the front towards it
#: (forwards on an arc to that side, or reversing with the front swinging that way); with an
#: obstacle behind on one side, reversing towards it.
_BAD_DECISIONS = {
    (1, "up_left"), (1, "back_right"), (2, "up_right"), (2, "back_left"), (3, "back_left"), (4, "back_right"),
}  # fmt: skip

#: With ``side_memory``: free space, but an obstacle was seen on that side a few steps ago. It
#: now sits beside the robot, between the front and back sensors, where no IR sensor looks.
OA_MEMORY_STATES: tuple[str, ...] = ("nothing_object_was_left", "nothing_object_was_right")
_MEMORY_BAD_DECISIONS = {(7, "up_left"), (7, "back_right"), (8, "up_right"), (8, "back_left")}

#: With ``split_back``: "object_back_left_and_right" told apart by the back side that reads
#: higher, the left (ties too) or the right. The first keeps the state's index (5), the second
#: comes after the paper's states and side memory's.
OA_SPLIT_BACK_STATES: tuple[str, str] = ("object_back_both_left_nearer", "object_back_both_right_nearer")
#: With ``turn_memory``: each state with an obstacle behind, told apart by the way the robot's
#: last action turned it (``_turning_left``: counter-clockwise, ``_turning_right``).
OA_TURNS: tuple[str, str] = ("turning_left", "turning_right")

FORAGING_STATES: tuple[str, ...] = target_states("target")
FORAGING_REWARDS: tuple[float, ...] = (5, 5, 5, 10, 10, 10, -10, -10, -10, -1, -1, -5)
#: With ``search_steps``: "nothing" for longer than that, paid as "nothing" is.
FORAGING_SEARCH_STATES: tuple[str, ...] = target_states("target", searching=True)
FORAGING_SEARCH_REWARDS: tuple[float, ...] = (*FORAGING_REWARDS, FORAGING_REWARDS[-1])


class StepFacts(NamedTuple):
    """What the optional reward terms read about a step."""

    forward: float  # m driven along the heading
    max_forward: float  # m, the most one step can drive
    contact: bool  # the body touched a wall or an obstacle
    food_eaten: int
    new_cells: int  # free 10 cm cells entered for the first time this episode


@dataclass(frozen=True)
class ObstacleAvoidance:
    """Task 1: 7 IR states, 6 move actions, -1 near anything and +1 in free space.

    ``progress_reward`` (off by default, the paper has none) adds a term that pays, in free
    space only, for the distance driven forwards in the step, as a share of the most a step
    can drive: the paper's reward pays as much for standing still, so its robot did not explore.
    ``collision_reward`` (off by default) is added in every step the body touches a wall or an
    obstacle: the paper's reward costs a contact no more than a wall 15 cm away.
    ``coverage_reward`` (off by default) pays for each free 10 cm cell entered for the first
    time in the episode, driving forwards: circling in free space, which the paper's reward
    and the progress term both pay for, earns nothing after the first lap, and neither does
    shuttling back and forth in front of a wall.

    ``side_memory`` (0 by default: the paper's 7 states) adds two states, 9 in all: for that
    many steps after an obstacle on the left (right) leaves every sensor, free space reads
    ``nothing_object_was_left`` (``_right``), reward +1 as ``nothing``. An obstacle turned away
    from then sits beside the robot, where no sensor looks, and the paper's table cannot tell
    that from open floor (see :func:`oa_task_states`).

    ``split_back`` (off by default) tells "object_back_left_and_right" apart by the back side
    that reads higher: ``object_back_both_left_nearer`` (state 5, ties too) and
    ``object_back_both_right_nearer`` (after the paper's states and side memory's). The
    paper's state does not say which side the obstacle behind lies on, and a table that turns
    one way there drives into a wall on that side again and again: with a wall on the right,
    reversing to the right away from it until both back sensors see it, then forwards to the
    right, into it. Reversing towards the nearer side is a bad decision there, as in "object
    back left" and "right".

    ``turn_memory`` (off by default) tells every state with an obstacle behind apart by the way
    the robot's last action turned it: ``<state>_turning_left`` (counter-clockwise: ``up_left``
    or ``back_right``), ``<state>_turning_right`` (``up_right`` or ``back_left``), and the
    state itself after a straight move, two more states for each, after all the others. A
    reactive table is caught between an obstacle ahead and one behind when it reverses away
    from the first on an arc, then drives forwards on the arc that turns it back (the heading
    swings one way and back again); told that it is turning, it can keep turning out.

    ``mask_reverse_behind`` (off by default) masks every reversing action (both wheels
    backwards or still) in the states that name an obstacle behind (:attr:`action_mask`): with
    the ``"stronger"`` IR priority such a state means the obstacle behind is the nearest thing
    sensed, and reversing drives into it. A policy read from a table keeps to the mask (the
    evaluation's and the robot controller's, greedy or dithering), and the refinement's climbs
    compare only the allowed actions and save a table whose masked values lie below the
    allowed ones. Q-learning itself still tries and values every action.

    ``keep_turning`` (off by default; it needs ``turn_memory``) masks, in each turning state,
    every action but those that turn the robot the same way again (in
    ``<state>_turning_left``, ``up_left`` and ``back_right``; with ``mask_reverse_behind``
    too, the forward arc alone): a robot that has just turned away from an obstacle and now
    senses one behind turns on out, where driving straight or turning back takes it into the
    obstacle it turned from. ``mask_bad_decisions`` (off by default) masks the paper's bad
    decisions (:meth:`bad_decision`: turning towards the side of an obstacle) in every
    state; a policy that keeps to it makes none, so an evaluation's ``bad_decision`` count is
    0 by construction then. Both mask as ``mask_reverse_behind`` does.
    """

    ir: IRStates = IRStates()
    progress_reward: float = 0.0
    collision_reward: float = 0.0
    coverage_reward: float = 0.0
    side_memory: int = 0
    split_back: bool = False
    turn_memory: bool = False
    mask_reverse_behind: bool = False
    keep_turning: bool = False
    mask_bad_decisions: bool = False
    name: str = "obstacle_avoidance"
    states: tuple[str, ...] = OA_STATES
    actions: tuple[Action, ...] = MOVE_ACTIONS
    state_rewards: tuple[float, ...] = OA_REWARDS
    needs_camera: bool = False

    def __post_init__(self):
        if self.keep_turning and not self.turn_memory:
            raise ValueError("keep_turning masks actions in turn_memory's turning states: it needs turn_memory = true")
        if self.states == OA_STATES and (self.side_memory or self.split_back or self.turn_memory):
            states, rewards = oa_task_states(self.side_memory, self.split_back, self.turn_memory)
            object.__setattr__(self, "states", states)
            object.__setattr__(self, "state_rewards", rewards)

    @cached_property
    def _turning(self) -> dict[tuple[int, int], int]:
        """(state, turn of the last action) to the state with turn memory, for the turning ones."""
        index = {name: i for i, name in enumerate(self.states)}
        return {(i, turn): index[f"{name}_{OA_TURNS[0 if turn > 0 else 1]}"]
                for i, name in enumerate(self.states) if f"{name}_{OA_TURNS[0]}" in index for turn in (1, -1)}  # fmt: skip

    @cached_property
    def _right_nearer(self) -> int:
        """The index of ``split_back``'s ``object_back_both_right_nearer``."""
        return self.states.index(OA_SPLIT_BACK_STATES[1])

    @cached_property
    def _base_state(self) -> dict[int, int]:
        """Each turning state's plain state (the state itself for the others)."""
        base = {i: i for i in range(len(self.states))}
        base.update({turning: state for (state, _), turning in self._turning.items()})
        return base

    def state(self, readings: np.ndarray, blob: Blob | None, memory: dict) -> int:
        """The state of eight readings; ``memory`` keeps what the options remember between
        steps (``"turn"``: the last action's, see :func:`remember_action`)."""
        obstacle = self.ir.classify(readings)
        state = self._remembered(obstacle, memory) if self.side_memory else _OA_STATE_OF[obstacle]
        if self.split_back and obstacle == Obstacle.BACK_BOTH:
            g = self.ir.strongest_by_group(readings)
            if g["back_right"] > g["back_left"]:
                state = self._right_nearer
        if self.turn_memory and obstacle >= Obstacle.BACK_LEFT:
            return self._turning.get((state, memory.get("turn", 0)), state)
        return state

    def _remembered(self, obstacle: Obstacle, memory: dict) -> int:
        """The state with side memory: free space just after an obstacle left a side sensor."""
        if obstacle in (Obstacle.LEFT, Obstacle.RIGHT):
            memory["side"], memory["age"] = obstacle, 0
        elif obstacle == Obstacle.NONE and memory.get("side") is not None:
            memory["age"] += 1
            if memory["age"] <= self.side_memory:
                return 7 if memory["side"] == Obstacle.LEFT else 8
            memory["side"] = None
        else:
            memory["side"] = None  # something else is sensed: the side is no longer the news
        return _OA_STATE_OF[obstacle]

    @cached_property
    def action_mask(self) -> np.ndarray | None:
        """States x actions, True where an action may be taken; None when nothing is masked."""
        if not (self.mask_reverse_behind or self.keep_turning or self.mask_bad_decisions):
            return None
        allowed = np.ones((len(self.states), len(self.actions)), dtype=bool)
        if self.mask_reverse_behind:
            behind = np.array([s.startswith("object_back") for s in self.states])
            reversing = np.array([a.left <= 0 and a.right <= 0 and (a.left < 0 or a.right < 0) for a in self.actions])
            allowed &= ~(behind[:, None] & reversing[None, :])
        if self.keep_turning:
            turns = np.array([turn_of(a) for a in self.actions])
            for (_, turn), state in self._turning.items():
                allowed[state] &= turns == turn
        if self.mask_bad_decisions:
            allowed &= ~np.array([[self.bad_decision(s, a) for a in self.actions] for s in range(len(self.states))])
        return allowed

    def reward_terms(self, state: int, step: StepFacts) -> dict[str, float]:
        terms = {"state": float(self.state_rewards[state])}
        if self.progress_reward:
            free = self.states[state].startswith("nothing")
            terms["progress"] = self.progress_reward * max(step.forward, 0.0) / step.max_forward if free else 0.0
        if self.collision_reward:
            terms["collision"] = self.collision_reward * step.contact
        if self.coverage_reward:
            terms["coverage"] = self.coverage_reward * step.new_cells if step.forward > 0 else 0.0
        return terms

    def bad_decision(self, state: int, action: Action) -> bool:
        state = self._base_state[state]
        if self.split_back and self.states[state] in OA_SPLIT_BACK_STATES:
            return action.name == ("back_left" if state == 5 else "back_right")
        return (state, action.name) in _BAD_DECISIONS or (state, action.name) in _MEMORY_BAD_DECISIONS


def remember_action(memory: dict, action: Action) -> None:
    """Keep in a task's state ``memory`` what the next state reads of the action just taken:
    which way it turned the robot (:func:`~marl_robobo.tasks.actions.turn_of`, for
    ``turn_memory``). Whoever steps the robot calls it: the environment and the robot
    controller."""
    memory["turn"] = turn_of(action)


def oa_task_states(side_memory: int, split_back: bool = False, turn_memory: bool = False) -> tuple[tuple[str, ...], tuple[float, ...]]:
    """The obstacle-avoidance state labels and rewards: the paper's 7, two more with side
    memory, with ``split_back`` state 5 relabelled and one more, and with ``turn_memory`` two
    turning states for each state with an obstacle behind, in that order."""
    states, rewards = list(OA_STATES), list(OA_REWARDS)
    if side_memory:
        states, rewards = [*states, *OA_MEMORY_STATES], [*rewards, 1.0, 1.0]
    if split_back:
        states[5] = OA_SPLIT_BACK_STATES[0]
        states, rewards = [*states, OA_SPLIT_BACK_STATES[1]], [*rewards, rewards[5]]
    if turn_memory:
        behind = [(name, reward) for name, reward in zip(states, rewards) if name.startswith("object_back")]
        states += [f"{name}_{turn}" for name, _ in behind for turn in OA_TURNS]
        rewards += [reward for _, reward in behind for _ in OA_TURNS]
    return tuple(states), tuple(rewards)


@dataclass(frozen=True)
class Foraging:
    """Task 2: 12 camera and IR states, 6 move actions, rewards for seeing food close.

    A visible target wins over an obstacle (food lies by walls too); the memory keeps the side
    where food was last seen. ``food_reward`` (0 in the paper) adds a term per item eaten. With
    ``search_steps``, the states and rewards are the 13 of ``FORAGING_SEARCH_STATES`` and
    ``FORAGING_SEARCH_REWARDS``.
    """

    ir: IRStates = IRStates()
    blobs: BlobStates = BlobStates()
    food_reward: float = 0.0
    priority: str = "target"  # or "obstacle_ahead": an obstacle ahead (front, front-left or -right) outranks food in view
    last_seen_steps: int | None = None  # steps "last seen" lasts after food leaves view (None: until the next sighting)
    search_steps: int | None = None  # steps out of view after which "nothing" is "nothing_searching" (None: never)
    colour: str = "green"
    name: str = "foraging"
    states: tuple[str, ...] = FORAGING_STATES
    actions: tuple[Action, ...] = MOVE_ACTIONS
    state_rewards: tuple[float, ...] = FORAGING_REWARDS
    needs_camera: bool = True
    action_mask = None  # every action may be taken in every state

    def __post_init__(self):
        if self.search_steps is not None and self.states == FORAGING_STATES:
            object.__setattr__(self, "states", FORAGING_SEARCH_STATES)
            object.__setattr__(self, "state_rewards", FORAGING_SEARCH_REWARDS)

    def state(self, readings: np.ndarray, blob: Blob | None, memory: dict) -> int:
        return target_state(self.ir, self.blobs, readings, blob, memory, self.priority, self.last_seen_steps, self.search_steps)

    def reward_terms(self, state: int, step: StepFacts) -> dict[str, float]:
        terms = {"state": float(self.state_rewards[state])}
        if self.food_reward:
            terms["food"] = self.food_reward * step.food_eaten
        return terms

    def bad_decision(self, state: int, action: Action) -> bool:
        return False
