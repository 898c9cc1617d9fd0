"""Predator-prey as a PettingZoo ParallelEnv: ``parallel_env()``, ``env()`` (AEC), ``raw_env()``.

::

    from marl_robobo.envs import predator_prey_v0

    env = predator_prey_v0.parallel_env()
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec, parallel_to_aec_wrapper

from marl_robobo.envs.common import (
    check_last_seen_steps,
    check_modes,
    close_viewer,
    controller_record,
    draw_reality,
    feature_observation,
    feature_space,
    feature_space_high,
    ir_states,
    reality_options,
    show_frame,
    state_labels,
    world_state,
)  # fmt: skip
from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.render import compose
from marl_robobo.sim.scenario import Scenario
from marl_robobo.tasks.actions import wheel_commands
from marl_robobo.tasks.controllers import scripted
from marl_robobo.tasks.perception import BlobStates
from marl_robobo.tasks.predator_prey import SEEN, SEEN_CLOSE, Chase, ChaseRole, PreyRewards


class PredatorPreyEnv(ParallelEnv):
    """Predators chase prey in a walled arena, each robot seeing with its own camera and IRs.

    ## Agents
    ``predator_0 .. predator_{N-1}`` and the learning prey ``prey_0 ..`` of the scenario (the
    paper's 1 versus 1 by default). A scripted prey (wanderer, evasive, stationary) is driven
    by the environment: it is not an agent and needs no action.

    ## Action Space
    ``Discrete(6)``, the paper's task-3 table, for every agent:

    | # | action               | left, right                                   |
    |---|----------------------|-----------------------------------------------|
    | 0 | forwards             | 60, 60                                        |
    | 1 | up_left              | 20, 60                                        |
    | 2 | up_right             | 60, 20                                        |
    | 3 | backwards            | -60, -60                                      |
    | 4 | turn_cw_or_forwards  | 40, -40 or 60, 60 (50 % each, env generator)  |
    | 5 | turn_ccw_or_forwards | -40, 40 or 60, 60                             |

    ## Observation Space
    ``discrete`` (default): ``Discrete(12)``. A predator's states and rewards (the paper's):

    | # | state              | reward | # | state                   | reward |
    |---|--------------------|--------|---|-------------------------|--------|
    | 0 | prey_far_left      | 5      | 6 | object_front            | -10    |
    | 1 | prey_far_centre    | 5      | 7 | object_left             | -10    |
    | 2 | prey_far_right     | 5      | 8 | object_right            | -10    |
    | 3 | prey_close_left    | 10     | 9 | nothing_last_seen_left  | -10    |
    | 4 | prey_close_centre  | 20     | 10| nothing_last_seen_right | -10    |
    | 5 | prey_close_right   | 10     | 11| nothing                 | -10    |

    A prey's states mirror them with the predator as target (``predator_far_left`` ...).
    The target is the largest blob of its colour (prey red, predators yellow); close when it
    fills 2 % of the frame; IR states as in obstacle avoidance (front, left, right).
    ``features``: ``Box(0, high, (12,), float32)``: eight IR readings, then whether the target
    blob is seen, its centroid x, y and area share.

    ## Rewards
    Predator: the state's reward (term ``state``), plus ``capture_reward`` per capture (term
    ``capture``), ``collision_reward`` in every step it touches a wall or an obstacle (term
    ``collision``) and ``obstacle_reward`` in every step in an object state (term
    ``obstacle``), all 0 in the paper. Learning prey: ``survive`` each step, ``seen_close`` for
    every predator that sees it close, ``captured`` when caught (:class:`PreyRewards`).

    ## Episode End
    A prey is captured when a predator touches it (read from the physics): it terminates and
    stops, and from the next step on it is out of the arena (no robot touches it, no sensor or
    camera sees it), so that the predators chase the prey still free. When every prey is
    captured, the predators terminate too. All truncate after ``max_cycles`` steps (500, an
    epoch of the paper).

    ## State
    ``state()`` is the whole world for a centralised critic: ``Box(-1, 1, (7 n + f + p + 1,),
    float32)`` for n robots, f food items and p prey: per robot (in the scenario's order) x and
    y as shares of the arena's width and length, cos and sin of the heading, vx, vy and turn
    rate as shares of twice the top speed (clipped); each food item's presence; whether each
    prey is captured; the share of the episode gone. ``state_labels`` names the entries.

    ## Info
    Per agent, the same keys at reset and at every step, each a number or an array of numbers
    (so that tensor-based libraries read them): ``state``, ``ir`` (the eight readings),
    ``sees_target``, ``sees_target_close``, the target blob as in the single-robot envs
    (``blob_x``, ``blob_y``, ``blob_area``, shares of the frame, 0 when none is seen),
    ``captures`` (prey caught by this predator in the step), ``touching`` (whether the robot
    touched a wall or an obstacle in the step; 0 at reset) and ``reward_<term>`` for each of
    the agent's reward terms (0 at reset). The readable extras (the state's name, the target blob, the
    reward terms, the randomization's draws) are in ``describe(agent)``.

    ## Arguments
    ``scenario`` (default ``"predator_prey"``), ``observation``, ``max_cycles``,
    ``capture_reward``, ``collision_reward``, ``obstacle_reward``, ``prey_rewards``,
    ``ir_threshold``, ``close_area``, ``last_seen_steps`` (how many steps "last seen" lasts after
    the target leaves view, for every robot; by default until the next sighting, as in
    :class:`~marl_robobo.envs.ForagingEnv`), ``render_mode``, ``reality`` (a reality profile, every robot
    under it) and ``reality_ranges`` (domain randomization, one draw per episode, in
    ``describe(agent)["reality"]``), as in the single-robot environments. ``render_mode``
    ``"rgb_array"`` returns the top-down view with the camera frames; ``"human"`` shows it in a
    Matplotlib window.
    """

    metadata = {"name": "predator_prey_v0", "render_modes": ["rgb_array", "human"], "render_fps": 5, "is_parallelizable": True}

    def __init__(
        self,
        scenario: str | Scenario = "predator_prey",
        observation: str = "discrete",
        max_cycles: int = 500,
        capture_reward: float = 0.0,
        collision_reward: float = 0.0,
        obstacle_reward: float = 0.0,
        prey_rewards: PreyRewards = PreyRewards(),
        ir_threshold: float | None = None,
        close_area: float = 0.02,
        last_seen_steps: int | None = None,
        render_mode: str | None = None,
        render_size: int = 360,
        reality=None,
        reality_ranges=None,
    ):
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.reality, self.reality_ranges = reality_options(reality, reality_ranges)
        check_modes(observation, render_mode, self.metadata["render_modes"])
        roles = [r.role for r in self.scenario.robots]
        if roles.count("predator") < 1 or roles.count("prey") < 1:
            raise ValueError(f"{self.scenario.source}: predator-prey needs robots of role 'predator' and 'prey', got {roles}")
        check_last_seen_steps(last_seen_steps)
        self.task = Chase(
            ir=ir_states(self.reality.scenario_for(self.scenario), ir_threshold), blobs=BlobStates(close_area=close_area),
            prey_rewards=prey_rewards, capture_reward=capture_reward,
            collision_reward=collision_reward, obstacle_reward=obstacle_reward, last_seen_steps=last_seen_steps,
        )  # fmt: skip
        if max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1, got {max_cycles}")
        self.observation_mode, self.max_cycles = observation, max_cycles
        self.render_mode, self.render_size = render_mode, render_size
        self.world = World(self.scenario, reality=self.reality)
        # Robot index of every agent and scripted prey, named by role and order.
        self.predators: list[int] = [i for i, r in enumerate(self.scenario.robots) if r.role == "predator"]
        self.prey: list[int] = [i for i, r in enumerate(self.scenario.robots) if r.role == "prey"]
        self.robot_of: dict[str, int] = {f"predator_{k}": i for k, i in enumerate(self.predators)}
        self.scripted_prey: dict[int, str] = {}
        for k, i in enumerate(self.prey):
            spec = self.scenario.robots[i]
            if spec.controller == "learning":
                self.robot_of[f"prey_{k}"] = i
            else:
                self.scripted_prey[i] = f"prey_{k}"
        self.possible_agents = list(self.robot_of)
        self._take_task(self.task)
        detectors = {role: BlobDetector((chaser.colour,)) for role, chaser in self._roles.items()}  # each looks for the other role
        self._detector_of = [detectors[r.role] for r in self.scenario.robots]
        self._names_of = [role.states for role in self._role_of]
        n = len(self.task.actions)
        high = feature_space_high(self.scenario, with_blob=True)
        self._feature_high = high
        self._observation_spaces = {
            a: spaces.Discrete(12) if observation == "discrete" else feature_space(observation, high) for a in self.possible_agents
        }
        self._action_spaces = {a: spaces.Discrete(n) for a in self.possible_agents}
        self.state_labels = state_labels(self.scenario, tuple(f"{self.scenario.robots[i].name}.captured" for i in self.prey))
        self.state_space = spaces.Box(-1.0, 1.0, (len(self.state_labels),), dtype=np.float32)
        self._reward_keys = {a: self._reward_terms_of(a) for a in self.possible_agents}
        self._viewer = None
        self.np_random, _ = seeding.np_random(None)

    def _take_task(self, task: Chase) -> None:
        """Run the chase as ``task`` says (its IR states calibrated to this episode's response curve)."""
        self.task = task
        self._roles = {role: task.role(role) for role in ("predator", "prey")}
        self._role_of = [self._roles[r.role] for r in self.scenario.robots]

    def _reward_terms_of(self, agent: str) -> tuple[str, ...]:
        """The names of an agent's reward terms (every step gives all of them)."""
        robot = self.robot_of[agent]
        if self._role(robot) == "predator":
            return tuple(self.task.predator_terms(0, 0, False))
        return tuple(self.task.prey_terms(0, False))

    def observation_space(self, agent: str):
        return self._observation_spaces[agent]

    def action_space(self, agent: str):
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ sensing

    def _role(self, robot: int) -> str:
        return self.scenario.robots[robot].role

    def _sense_all(self) -> list[tuple]:
        """Every robot's IR readings, target blob and discrete state after a step or reset."""
        readings, frames = self.world.ir().readings, self.world.camera_frames()
        sensed = []
        for i, (role, detector) in enumerate(zip(self._role_of, self._detector_of)):
            (blob,) = detector.detect(frames[i]).values()
            sensed.append((readings[i], blob, role.state(readings[i], blob, self._memory[i])))
        return sensed

    def perception(self, role: str) -> tuple[ChaseRole, BlobDetector]:
        """How a robot of ``role`` (``"predator"`` or ``"prey"``) turns its readings and frame
        into its state: its side of the chase and its blob detector (what a robot controller
        running its table needs)."""
        if role not in self._roles:
            raise ValueError(f"a chase role is 'predator' or 'prey', got {role!r}")
        robot = (self.predators if role == "predator" else self.prey)[0]
        return self._role_of[robot], self._detector_of[robot]

    def _observation(self, agent: str, readings, blob, state: int):
        if self.observation_mode == "discrete":
            return np.int64(state)  # a NumPy scalar, as PettingZoo's checks expect
        return feature_observation(self.observation_mode, readings, blob, True, self._feature_high)

    def agent_table_labels(self, agent: str) -> tuple[str, tuple[str, ...]]:
        """The task name and state labels of an agent's Q-table."""
        role = self._role_of[self.robot_of[agent]]
        return role.name, role.states

    def controller_record(self, agent: str) -> dict:
        """An agent's action wheel commands and perception settings, for its table's file."""
        robot = self.robot_of[agent]
        target = {"priority": "target", "last_seen_steps": self.task.last_seen_steps}
        return controller_record(self.task.actions, self.task.ir, self.task.blobs, self._detector_of[robot], target)

    # ------------------------------------------------------------------ API

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        task, drawn = draw_reality(self.world, self.task, self.reality, self.reality_ranges, self.np_random)
        self._take_task(task)
        self.world.reset(rng=self.np_random)
        self.agents = list(self.possible_agents)
        self._memory = {i: {} for i in range(len(self.scenario.robots))}
        self._captured: set[int] = set()
        self._steps = 0
        self._controllers = {i: scripted(self.scenario.robots[i].controller, self.scenario.robots[i].difficulty)
                             for i in self.scripted_prey}  # fmt: skip
        self._sensed = self._sense_all()
        self.drawn_reality = drawn
        self._terms = {a: dict.fromkeys(self._reward_keys[a], 0.0) for a in self.agents}
        observations = {a: self._observation(a, *self._sensed[self.robot_of[a]]) for a in self.agents}
        infos = {a: self._agent_info(a, 0) for a in self.agents}
        return observations, infos

    def _agent_info(self, agent: str, captures: int, touching: bool = False) -> dict:
        readings, blob, state = self._sensed[self.robot_of[agent]]
        info = {"state": int(state), "ir": readings.astype(np.float64), "sees_target": state in SEEN,
                "sees_target_close": state in SEEN_CLOSE, "captures": captures, "touching": bool(touching), "blob_x": blob.x if blob else 0.0,
                "blob_y": blob.cy / blob.frame_height if blob else 0.0, "blob_area": blob.area_fraction if blob else 0.0}  # fmt: skip
        info.update({f"reward_{name}": float(value) for name, value in self._terms[agent].items()})
        return info

    def describe(self, agent: str) -> dict:
        """The readable side of an agent's last step: its state's name, the target blob it sees
        (a :class:`~marl_robobo.sim.vision.Blob` or None), its reward terms by name, and the
        episode's randomization draws (``{}`` without ranges)."""
        if not hasattr(self, "agents"):
            raise ResetNeeded("call reset() before describe()")
        if agent not in self.robot_of:
            raise KeyError(f"no agent {agent!r}; agents are {self.possible_agents}")
        robot = self.robot_of[agent]
        _, blob, state = self._sensed[robot]
        return {"state_name": self._names_of[robot][state], "blob": blob, "reward_terms": dict(self._terms.get(agent, {})),
                "reality": dict(self.drawn_reality), "map": self.world.scenario.name}  # fmt: skip

    def state(self) -> np.ndarray:
        """The world as one vector (see the class docstring's State section and ``state_labels``)."""
        if not hasattr(self, "agents"):
            raise ResetNeeded("call reset() before state()")
        return world_state(self.world, [float(i in self._captured) for i in self.prey], self._steps, self.max_cycles)

    def step(self, actions: dict):
        if not hasattr(self, "agents"):
            raise ResetNeeded("call reset() before step()")
        if not self.agents:
            raise ResetNeeded("the episode has ended (every agent is done); call reset() before stepping again")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict of agent name to action, got {type(actions).__name__} {actions!r:.60}")
        for agent in actions:
            if agent not in self.agents:
                why = "is done (captured, or its episode ended)" if agent in self.possible_agents else "is not an agent"
                raise ValueError(f"an action for {agent!r}, which {why}; the agents now are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for agent(s) {missing}; every agent in env.agents needs one")
        n_actions, robots = len(self.task.actions), self.world.robots
        for agent in self.agents:
            action = actions[agent]
            if isinstance(action, np.ndarray) and action.ndim == 0 and action.dtype.kind in "iu":
                action = action.item()  # a 0-d array, as Gymnasium accepts it
            if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)) or not 0 <= action < n_actions:
                raise ValueError(f"action of {agent} must be an integer in 0..{n_actions - 1}, got {action!r}")
            robots[self.robot_of[agent]].set_wheels(*wheel_commands(self.task.actions[int(action)], self.np_random))
        for robot, controller in self._controllers.items():
            # Scripted thresholds are in simulated-response units, like the learners' states.
            readings, blob = self._sensed[robot][:2]
            commands = (0, 0) if robot in self._captured else controller.act(self.task.ir.calibrated(readings), blob, self.np_random)
            self.world.set_wheels(robot, *commands)
        for prey in self._captured:  # caught in an earlier step: out of the game
            self.world.take_out(prey)
        events = self.world.step()
        self._steps += 1

        captures = {i: 0 for i in self.predators}
        newly = set()
        for a, b in events.robot_contacts:
            for pred, prey in ((a, b), (b, a)):
                if pred in captures and prey in self.prey and prey not in self._captured and prey not in newly:
                    captures[pred] += 1
                    newly.add(prey)
        self._captured |= newly
        for prey in newly:
            self.world.set_wheels(prey, 0, 0)
        self._sensed = self._sense_all()
        close_by = sum(self._sensed[p][2] in SEEN_CLOSE for p in self.predators)

        observations, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        all_caught = len(self._captured) == len(self.prey)
        for agent in self.agents:
            robot = self.robot_of[agent]
            if robot in captures:
                terms = self.task.predator_terms(self._sensed[robot][2], captures[robot], events.touched_solid(robot))
                terminations[agent] = all_caught
            else:
                terms = self.task.prey_terms(close_by, robot in newly)
                terminations[agent] = robot in self._captured
            observations[agent] = self._observation(agent, *self._sensed[robot])
            rewards[agent] = float(sum(terms.values()))
            truncations[agent] = self._steps >= self.max_cycles
            self._terms[agent] = terms
            infos[agent] = self._agent_info(agent, captures.get(robot, 0), events.touched_solid(robot))
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return observations, rewards, terminations, truncations, infos

    @property
    def captured(self) -> int:
        """Prey captured so far in the episode."""
        return len(self._captured)

    @property
    def captured_robots(self) -> frozenset[int]:
        """The world's indices of the prey captured so far in the episode."""
        return frozenset(self._captured)

    def render(self):
        if not hasattr(self, "agents"):
            raise ResetNeeded("call reset() before render()")
        if self.render_mode == "rgb_array":
            return compose(self.world, self.render_size)
        if self.render_mode == "human":
            self._viewer = show_frame(compose(self.world, self.render_size), self._viewer, self.metadata["name"])
        return None

    def close(self):
        self._viewer = close_viewer(self._viewer)


def parallel_env(**kwargs) -> PredatorPreyEnv:
    """The ParallelEnv."""
    return PredatorPreyEnv(**kwargs)


def raw_env(**kwargs):
    """The AEC version without PettingZoo's order-enforcing wrapper (``env()`` has it)."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC version, through ``parallel_to_aec``."""
    return parallel_to_aec(parallel_env(**kwargs))
