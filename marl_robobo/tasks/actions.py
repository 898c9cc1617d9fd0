"""The paper's action tables: each action a pair of wheel commands held for one control step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Action:
    name: str
    left: int  # wheel command, -100..100
    right: int
    spin: int = 0  # +1 / -1: turn in place counter-clockwise / clockwise half of the time, else forwards


#: Tasks 1 and 2: forwards, forward arcs, backward arcs, backwards. "Back-left" reverses
#: towards the robot's back-left (the heading turns clockwise while backing).
MOVE_ACTIONS: tuple[Action, ...] = (
    Action("forwards", 60, 60),
    Action("up_left", 20, 60),
    Action("up_right", 60, 20),
    Action("back_left", -20, -60),
    Action("back_right", -60, -20),
    Action("backwards", -60, -60),
)

#: Task 3: forwards, forward arcs, backwards, and two actions that turn in place (clockwise
#: or counter-clockwise) or go forwards, 50 % each, drawn from the environment's generator.
CHASE_ACTIONS: tuple[Action, ...] = (
    Action("forwards", 60, 60),
    Action("up_left", 20, 60),
    Action("up_right", 60, 20),
    Action("backwards", -60, -60),
    Action("turn_cw_or_forwards", 60, 60, spin=-1),
    Action("turn_ccw_or_forwards", 60, 60, spin=+1),
)


def with_reverse_speed(actions: tuple[Action, ...], speed: int) -> tuple[Action, ...]:
    """The table with the straight ``backwards`` action at wheel command ``-speed``."""
    if not 0 < speed <= 100:
        raise ValueError(f"reverse speed must be a wheel command in 1..100, got {speed}")
    return tuple(Action(a.name, -speed, -speed, a.spin) if a.name == "backwards" else a for a in actions)


def turn_of(action: Action) -> int:
    """Which way ``action`` turns the heading: +1 counter-clockwise (the front swings left), -1
    clockwise, 0 straight. Backing on an arc turns too: ``back_left`` clockwise."""
    return (action.right > action.left) - (action.right < action.left)


def wheel_commands(action: Action, rng: np.random.Generator, turn_speed: int = 40) -> tuple[int, int]:
    """The wheel commands of one step of ``action``; a spin action draws its coin from ``rng``."""
    if action.spin and rng.random() < 0.5:
        return (-turn_speed, turn_speed) if action.spin > 0 else (turn_speed, -turn_speed)
    return action.left, action.right
