"""A saved table's greedy policy on what a robot senses: the one controller path.

Readings and frame become a state through the environment's own perception code (the task's
``state``: IR groups, thresholds and priority, blob detection and its settings) with the
options the table was trained with, the frame first brought to the simulated camera's size,
field of view and tilt (:func:`~marl_robobo.sim.camera.match_camera`); the state's greedy action
becomes wheel commands through the same :func:`~marl_robobo.tasks.actions.wheel_commands` the
environment steps with. The simulator, the fake robot and a real Robobo all run this code.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from marl_robobo.envs.predator_prey_v0 import PredatorPreyEnv
from marl_robobo.envs.single_agent import ForagingEnv, ObstacleAvoidanceEnv
from marl_robobo.learning import QTable, allowed_actions, check_epsilon, epsilon_greedy_action
from marl_robobo.sim.camera import check_tilt, match_camera, phone_view
from marl_robobo.sim.reality import RealityProfile, load_reality
from marl_robobo.tasks.actions import wheel_commands
from marl_robobo.tasks.single import remember_action

_ENVS = {"obstacle_avoidance": ObstacleAvoidanceEnv, "foraging": ForagingEnv, "predator_prey": PredatorPreyEnv}
_TASKS = ("obstacle_avoidance", "foraging", "predator_prey.predator", "predator_prey.prey")  # what a table's task may be


class Decision(NamedTuple):
    state: int
    state_name: str
    action: str
    left: int  # wheel commands, -100..100
    right: int


class TableController:
    """The greedy policy of a table, from one robot's raw readings and BGR frame: a
    single-robot task's, or a predator's or a learning prey's of the chase (its own side of it,
    :class:`~marl_robobo.tasks.predator_prey.ChaseRole`: the other robots are the world's).

    ``response`` is the IR curve the readings come from (``"hardware"`` for a real Robobo, or
    a profile's): thresholds keep their trained distances on it. With ``epsilon``, a uniformly
    random action instead at that share of the steps (drawn from ``seed``'s generator, an int
    or a tuple of them; one the task's action mask allows, where the table was trained with
    one). ``camera_fov`` is the phone's horizontal field of view in degrees (None: the
    simulated camera's) and ``camera_tilt`` how far it looks down, in degrees (None: as the
    simulated camera does): a frame of another size, field of view or tilt is brought to what
    the simulated camera saw.
    """

    def __init__(self, table: QTable, response: str = "hardware", seed: int | tuple[int, ...] = 0, epsilon: float = 0.0,
                 camera_fov: float | None = None, camera_tilt: float | None = None):  # fmt: skip
        task_name, _, role = table.task.partition(".")
        if task_name not in _ENVS or (task_name == "predator_prey") != bool(role):
            raise ValueError(f"deploy runs tables of {', '.join(_TASKS)}; this table is for {table.task!r}")
        reality = dataclasses.replace(load_reality("nominal"), ir=dataclasses.replace(RealityProfile().ir, response=response))
        env = _ENVS[task_name](reality=reality, **table.metadata.get("env", {}))
        task, detector = env.perception(role) if role else (env.task, env.detector)
        table.check_fits(task.name, task.states, [a.name for a in task.actions])
        self.table, self.task, self.detector = table, task, detector
        self.camera, self.camera_fov = env.world.camera.spec, camera_fov
        self.camera_tilt = None if camera_tilt is None else check_tilt(camera_tilt)
        phone_view(self.camera.width, self.camera.height, self.camera, camera_fov)  # a phone too narrow: an error before the robot moves
        self.rng, self.epsilon = np.random.default_rng(seed), check_epsilon(epsilon)
        self.allowed = allowed_actions(task.action_mask)
        self.memory: dict = {}

    @property
    def needs_camera(self) -> bool:
        return self.task.needs_camera

    def decide(self, readings, frame: np.ndarray | None = None) -> Decision:
        """The state, action and wheel commands for eight readings (IR_NAMES order) and a frame."""
        blob = None
        if self.detector is not None and frame is not None:
            seen = match_camera(frame, self.camera, self.camera_fov, tilt_deg=self.camera_tilt)
            blob = self.detector.detect(seen)[self.task.colour]
        state = self.task.state(np.asarray(readings, dtype=float), blob, self.memory)
        allowed = self.allowed[state] if self.allowed is not None else None
        action = self.task.actions[epsilon_greedy_action(self.table.values[state], self.epsilon, self.rng, allowed)]
        remember_action(self.memory, action)  # as the environment does, for the next state
        left, right = wheel_commands(action, self.rng)
        return Decision(state, self.task.states[state], action.name, int(left), int(right))
