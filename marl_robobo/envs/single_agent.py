"""Obstacle avoidance and foraging as Gymnasium environments over the simulator."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from marl_robobo.envs.common import (
    check_last_seen_steps,
    check_modes,
    check_search_steps,
    close_viewer,
    controller_record,
    draw_reality,
    feature_observation,
    feature_space,
    feature_space_high,
    ir_states,
    reality_options,
    show_frame,
)  # fmt: skip
from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.reality import load_reality
from marl_robobo.sim.render import compose
from marl_robobo.sim.robot import wheel_speed
from marl_robobo.sim.scenario import Scenario
from marl_robobo.tasks.actions import MOVE_ACTIONS, wheel_commands, with_reverse_speed
from marl_robobo.tasks.coverage import Coverage
from marl_robobo.tasks.perception import BlobStates
from marl_robobo.tasks.single import Foraging, ObstacleAvoidance, StepFacts, remember_action


class RoboboTaskEnv(gym.Env):
    """One Robobo of a scenario, run on a task's state, action and reward tables."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 5}

    def __init__(
        self,
        task,
        scenario: str | Scenario,
        observation: str = "discrete",
        max_steps: int | None = 1000,
        render_mode: str | None = None,
        render_size: int = 360,
        reality=None,
        reality_ranges=None,
    ):
        self.task = task
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        if len(self.scenario.robots) != 1:
            raise ValueError(f"{self.scenario.source}: {task.name} is a one-robot task, and the scenario has "
                             f"{len(self.scenario.robots)} robots (predator_prey is the task for several)")  # fmt: skip
        self._state, self._done, self._viewer, self.drawn_reality = None, False, None, {}
        check_modes(observation, render_mode, self.metadata["render_modes"])
        if max_steps is not None and max_steps < 1:
            raise ValueError(f"max_steps must be >= 1 (or None: no limit of its own), got {max_steps}")
        self.observation_mode, self.max_steps = observation, max_steps
        self.render_mode, self.render_size = render_mode, render_size
        self.reality, self.reality_ranges = reality_options(reality, reality_ranges)
        self.world = World(self.scenario, reality=self.reality)
        self.detector = BlobDetector((task.colour,)) if task.needs_camera else None
        self.action_space = spaces.Discrete(len(task.actions))
        if observation == "discrete":
            self.observation_space = spaces.Discrete(len(task.states))
        else:
            self._feature_high = feature_space_high(self.scenario, task.needs_camera)
            self.observation_space = feature_space(observation, self._feature_high)
        self.coverage = Coverage(self.scenario)
        physics = self.scenario.physics
        # The farthest one step can drive: both wheels at full speed for the control step.
        self._max_forward = wheel_speed(100, self.scenario.drive) * physics.substeps * physics.dt
        self._memory: dict = {}

    # ------------------------------------------------------------------ sensing

    def _sense(self) -> tuple[np.ndarray, Any, int]:
        readings = self.world.ir().readings[0]
        blob = self.world.blobs(0, self.detector)[self.task.colour] if self.detector else None
        return readings, blob, self.task.state(readings, blob, self._memory)

    def _observation(self, readings: np.ndarray, blob, state: int):
        if self.observation_mode == "discrete":
            return np.int64(state)  # as Discrete.sample() and PettingZoo's environments give it
        return feature_observation(self.observation_mode, readings, blob, self.detector is not None, self._feature_high)

    def _info(self, readings, blob, state: int, terms: dict[str, float], **events) -> dict:
        info = {"state": int(state), "ir": readings.astype(np.float64), "sees_target": blob is not None,
                "blob_x": blob.x if blob else 0.0, "blob_y": blob.cy / blob.frame_height if blob else 0.0,
                "blob_area": blob.area_fraction if blob else 0.0}  # fmt: skip
        info.update({f"reward_{name}": float(value) for name, value in terms.items()})
        info.update(events)
        if self.task.action_mask is not None:
            info["action_mask"] = self.task.action_mask[state].astype(np.int8)
        self._terms, self._blob = terms, blob
        return info

    def describe(self) -> dict:
        """The readable side of the last step: the state's name, the target blob (a
        :class:`~marl_robobo.sim.vision.Blob` or None), the reward terms by name and the
        episode's randomization draws (``{}`` without ranges)."""
        if self._state is None:
            raise ResetNeeded("call reset() before describe()")
        return {"state_name": self.task.states[self._state], "blob": self._blob, "reward_terms": dict(self._terms),
                "reality": dict(self.drawn_reality), "map": self.world.scenario.name}  # fmt: skip

    # ------------------------------------------------------------------ API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.task, drawn = draw_reality(self.world, self.task, self.reality, self.reality_ranges, self.np_random)
        self.world.reset(rng=self.np_random)
        if self.scenario.generator is not None:  # a fresh procedural map: its own free cells
            self.coverage = Coverage(self.world.scenario)
        self._memory = {}
        self._steps = 0
        self._touching = False
        self.coverage.reset()
        x, y, _ = self.world.poses[0]
        self.coverage.visit(x, y)
        readings, blob, state = self._sense()
        self._state, self._done, self.drawn_reality = state, False, drawn
        zero = dict.fromkeys(self.task.reward_terms(state, StepFacts(0.0, self._max_forward, False, 0, 0)), 0.0)
        info = self._info(readings, blob, state, zero, crash=False, contact=False, ir_near_max=self.task.ir.near_maximum(readings),
                          bad_decision=False, new_cells=0, food_eaten=0, food_left=self.world.food_left)  # fmt: skip
        return self._observation(readings, blob, state), info

    def step(self, action):
        if self._state is None:
            raise ResetNeeded("call reset() before step()")
        if self._done:
            raise ResetNeeded("the episode has ended (terminated or truncated); call reset() before stepping again")
        # A plain int in range is checked here: Space.contains costs a tenth of a step.
        if not (type(action) is int and 0 <= action < self.action_space.n) and (
            isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action)
        ):
            raise ValueError(f"action must be an integer in 0..{self.action_space.n - 1}, got {action!r}")
        act = self.task.actions[int(action)]
        x0, y0, heading = self.world.poses[0]
        self.world.set_wheels(0, *wheel_commands(act, self.np_random))
        events = self.world.step()
        self._steps += 1
        remember_action(self._memory, act)
        x, y, _ = self.world.poses[0]
        forward = (x - x0) * math.cos(heading) + (y - y0) * math.sin(heading)
        readings, blob, state = self._sense()
        touching = events.touched_solid(0)
        eaten = len(events.food_eaten)
        new_cells = self.coverage.visit(x, y)
        terms = self.task.reward_terms(state, StepFacts(forward, self._max_forward, touching, eaten, new_cells))
        info = self._info(
            readings,
            blob,
            state,
            terms,
            crash=touching and not self._touching,
            contact=touching,
            ir_near_max=self.task.ir.near_maximum(readings),
            bad_decision=self.task.bad_decision(self._state, act),
            new_cells=new_cells,
            food_eaten=eaten,
            food_left=self.world.food_left,
        )
        self._touching, self._state = touching, state
        terminated = self.scenario.food.count > 0 and self.world.food_left == 0
        truncated = self.max_steps is not None and self._steps >= self.max_steps
        self._done = terminated or truncated
        return self._observation(readings, blob, state), float(sum(terms.values())), terminated, truncated, info

    def render(self):
        if self._state is None:
            raise ResetNeeded("call reset() before render()")
        if self.render_mode == "rgb_array":
            return compose(self.world, self.render_size)
        if self.render_mode == "human":
            self._viewer = show_frame(compose(self.world, self.render_size), self._viewer, type(self).__name__)
        return None

    def close(self):
        self._viewer = close_viewer(getattr(self, "_viewer", None))

    def controller_record(self) -> dict:
        """Each action's wheel commands and the perception settings, for the table's file."""
        task = self.task
        target = {"priority": task.priority, "last_seen_steps": task.last_seen_steps, "search_steps": task.search_steps} if task.needs_camera else None
        return controller_record(task.actions, task.ir, getattr(task, "blobs", None), self.detector, target)


class ObstacleAvoidanceEnv(RoboboTaskEnv):
    """Task 1 of the paper: explore an arena without touching anything, from the IR sensors.

    ## Description
    One Robobo drives in a walled arena (the paper's maps: ``oa_walls``, ``oa_obstacles``,
    ``oa_maze``, or any scenario file) and is rewarded for keeping every IR sensor clear.

    ## Action Space
    ``Discrete(6)``, each a pair of wheel commands held for one control step (0.2 s):

    | # | action     | left, right |
    |---|------------|-------------|
    | 0 | forwards   | 60, 60      |
    | 1 | up_left    | 20, 60      |
    | 2 | up_right   | 60, 20      |
    | 3 | back_left  | -20, -60    |
    | 4 | back_right | -60, -20    |
    | 5 | backwards  | -60, -60 (``reverse_speed``) |

    ## Observation Space
    ``discrete`` (default): ``Discrete(7)``, the paper's states, with the reward of each:

    | # | state                      | reward |
    |---|----------------------------|--------|
    | 0 | object_front               | -1     |
    | 1 | object_left                | -1     |
    | 2 | object_right               | -1     |
    | 3 | object_back_left           | -1     |
    | 4 | object_back_right          | -1     |
    | 5 | object_back_left_and_right | -1     |
    | 6 | nothing                    | +1     |

    How readings make states (:class:`marl_robobo.tasks.perception.IRStates`): a sensor
    detects when its reading exceeds ``threshold`` (20 by default, about 11 cm for the
    simulated 3-ray response). Front is FrontC, left FrontL and FrontLL, right FrontR and
    FrontRR, back-left BackL, back-right BackR, and BackC counts as both back sensors. Front
    wins, then the side with the stronger reading (both sides at once count as front), then
    both back sensors, back-left, back-right. With ``ir_priority="stronger"`` the back states
    win instead whenever a back sensor reads higher than every front one.
    ``side_memory`` adds two free-space states (7 and 8) and ``split_back`` one after them: with
    both back sensors lit, state 5 (``object_back_both_left_nearer``) when the left one reads
    at least as high, ``object_back_both_right_nearer`` when the right one is higher; then
    ``turn_memory`` two for each state with an obstacle behind (``<state>_turning_left``,
    ``_turning_right``).

    ``features``: ``Box(0, max_reading, (8,), float32)``, the eight IR readings in the order
    BackL, BackR, FrontL, FrontR, FrontC, FrontRR, BackC, FrontLL. ``normalized``: the same
    divided by the largest reading, ``Box(0, 1)``, for networks.

    ## Rewards
    The state's reward above (named term ``state``). With ``progress_reward=w`` a second
    term ``progress`` pays, in free space only, ``w`` times the distance driven forwards in
    the step over the most a step can drive. ``collision_reward`` (term ``collision``) is
    added in every step the body touches a wall or an obstacle; ``coverage_reward`` (term
    ``coverage``) per free cell first entered, driving forwards.

    ## Starting State
    The scenario's start pose, or a random free pose when it has none.

    ## Episode End
    Never terminates; truncates after ``max_steps`` steps (1000, an epoch of the paper).

    ## Info
    The same keys at reset and at every step, each a number or an array of numbers (so that
    vector envs and tensor-based libraries read them): ``state``, ``ir`` (the eight readings),
    ``reward_<term>`` for each reward term (0 at reset), the camera's target (``sees_target``,
    ``blob_x``, ``blob_y``, ``blob_area``: the centroid and area as shares of the frame, 0 when
    none is seen), and the metric events of the
    step: ``crash`` (a contact with a wall or obstacle began), ``contact``, ``ir_near_max`` (a
    reading near the maximum: the paper's crash), ``bad_decision`` (turning towards the side of
    an obstacle), ``new_cells`` (free 10 cm cells visited for the first time this episode),
    ``food_eaten`` and ``food_left``; with a mask (``mask_reverse_behind``, ``keep_turning``, ``mask_bad_decisions``), ``action_mask`` too (1 for
    each action the state allows, 0 for a masked one). The readable extras (the state's name, the blob, the
    reward terms by name, the randomization's draws) are in ``describe()``.

    ## Time limit
    ``max_steps`` truncates (1000 by default); ``gym.make("marl_robobo/ObstacleAvoidance-v0")``
    leaves it to Gymnasium's ``TimeLimit`` instead (``max_episode_steps``, 1000 by default).

    ## Arguments
    ``scenario`` (name or path, default ``"oa_walls"``), ``observation`` (``"discrete"``,
    ``"features"`` or ``"normalized"``), ``max_steps``, ``ir_threshold``, ``ir_priority`` (``"front"`` or
    ``"stronger"``), ``progress_reward``,
    ``collision_reward`` and ``coverage_reward`` (see :class:`~marl_robobo.tasks.single.ObstacleAvoidance`),
    ``reverse_speed`` (the wheel command of ``backwards``, 60), ``side_memory`` (steps an
    obstacle that left the side sensors is remembered, adding two states; 0, the paper's 7
    states), ``split_back`` (the state with both back sensors told apart by the nearer side,
    one state more: see :class:`~marl_robobo.tasks.single.ObstacleAvoidance`; off),
    ``turn_memory`` (the states with an obstacle behind told apart by the way the last action
    turned the robot, two more for each: see the same; off),
    ``mask_reverse_behind`` (no reversing action in the states with an obstacle behind,
    for the policies read from a table and the refinement's climbs: see
    :class:`~marl_robobo.tasks.single.ObstacleAvoidance`; off), ``keep_turning`` (with
    ``turn_memory``: in a turning state, only the actions that turn the same way again; off),
    ``mask_bad_decisions`` (no action that turns towards the side of an obstacle; off),
    ``render_mode`` (``"rgb_array"``),
    ``reality`` (a reality profile: a name in ``scenarios/reality/``, a path or a
    :class:`~marl_robobo.sim.reality.RealityProfile`; nominal by default) and ``reality_ranges``
    (domain randomization, ``{section: {field: [low, high]}}``: one draw per episode from the
    env's generator, in ``describe()["reality"]`` and ``drawn_reality``). ``render_mode``
    ``"rgb_array"`` returns the top-down view with the camera frame; ``"human"`` shows it in a
    Matplotlib window. ``render_size`` is the arena's longer side in pixels: the frame adds
    the walls' margin and, beside the arena, the camera frame at the arena's height (360 gives
    396 x 924 on a square arena). ``ir_threshold`` is in
    simulated-response units, a distance, and keeps it under a profile's hardware IR curve.
    """

    def __init__(
        self,
        scenario: str | Scenario = "oa_walls",
        observation: str = "discrete",
        max_steps: int = 1000,
        ir_threshold: float | None = None,
        ir_priority: str = "front",
        progress_reward: float = 0.0,
        collision_reward: float = 0.0,
        coverage_reward: float = 0.0,
        reverse_speed: int = 60,
        side_memory: int = 0,
        split_back: bool = False,
        turn_memory: bool = False,
        mask_reverse_behind: bool = False,
        keep_turning: bool = False,
        mask_bad_decisions: bool = False,
        render_mode: str | None = None,
        reality=None,
        **kwargs,
    ):
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        flags = {"split_back": split_back, "turn_memory": turn_memory, "mask_reverse_behind": mask_reverse_behind,
                 "keep_turning": keep_turning, "mask_bad_decisions": mask_bad_decisions}  # fmt: skip
        for name, value in flags.items():
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} must be true or false, got {value!r}")
        if isinstance(side_memory, bool) or not isinstance(side_memory, int) or not 0 <= side_memory <= 50:
            raise ValueError(f"side_memory must be a whole number of steps, 0 (the paper's 7 states) to 50, got {side_memory!r}")
        reality = load_reality(reality)
        task = ObstacleAvoidance(
            ir=ir_states(reality.scenario_for(sc), ir_threshold, ir_priority),
            progress_reward=progress_reward,
            collision_reward=collision_reward,
            coverage_reward=coverage_reward,
            side_memory=side_memory,
            split_back=bool(split_back),
            turn_memory=bool(turn_memory),
            mask_reverse_behind=bool(mask_reverse_behind),
            keep_turning=bool(keep_turning),
            mask_bad_decisions=bool(mask_bad_decisions),
            actions=with_reverse_speed(MOVE_ACTIONS, int(reverse_speed)),
        )
        super().__init__(task, sc, observation, max_steps, render_mode, reality=reality, **kwargs)


class ForagingEnv(RoboboTaskEnv):
    """Task 2 of the paper: find and eat the green food with the camera, avoiding obstacles.

    ## Description
    One Robobo in an arena with food items (the ``foraging`` scenario: 7 items, re-placed at
    random at every reset, always fully inside the arena and clear of everything). Touching
    an item eats it.

    ## Action Space
    ``Discrete(6)``, as in :class:`ObstacleAvoidanceEnv`: forwards, up_left, up_right,
    back_left, back_right, backwards.

    ## Observation Space
    ``discrete`` (default): ``Discrete(12)``, the paper's states, with their rewards:

    | # | state                   | reward | # | state                   | reward |
    |---|-------------------------|--------|---|-------------------------|--------|
    | 0 | target_far_left         | 5      | 6 | object_front            | -10    |
    | 1 | target_far_centre       | 5      | 7 | object_left             | -10    |
    | 2 | target_far_right        | 5      | 8 | object_right            | -10    |
    | 3 | target_close_left       | 10     | 9 | nothing_last_seen_left  | -1     |
    | 4 | target_close_centre     | 10     | 10| nothing_last_seen_right | -1     |
    | 5 | target_close_right      | 10     | 11| nothing                 | -5     |

    The target is the largest green blob OpenCV finds in the camera frame: close when it
    fills at least 2 % of the frame, left or right in the outer thirds of the image. A
    visible target wins over an obstacle (the paper's table); with
    ``target_priority="obstacle_ahead"`` an obstacle close ahead (front, front-left or
    front-right) wins over it, so that food seen beyond a wall does not hide the wall. Obstacles come from the IR sensors as in
    task 1 (front, left, right only). "Last seen" remembers the side of the last sighting:
    until the next one by default, so that "nothing" is only met before the first; with
    ``last_seen_steps=k``, for k steps, and then the robot is in "nothing" again, where a
    table can learn to drive off and look elsewhere (among obstacles, turning on the spot
    towards food that went out of view does not find food hidden behind them). With
    ``search_steps=k`` (longer than ``last_seen_steps``), ``Discrete(13)``: state 12,
    ``nothing_searching`` (reward -5, as "nothing"), once no food has been in view for more
    than k steps, where a table that scans on the spot in "nothing" can learn to drive on.

    ``features``: ``Box(0, high, (12,), float32)``: the eight IR readings, then whether a
    green blob is seen, its centroid x and y (shares of the frame) and its area share.

    ## Rewards
    The state's reward (term ``state``); with ``food_reward=r``, also ``r`` per item eaten
    (term ``food``). The paper has no food term.

    ## Starting State
    The scenario's start pose or a random free pose; the food at random.

    ## Episode End
    Terminates when all food is eaten; truncates after ``max_steps`` steps (1000).

    ## Info
    As in :class:`ObstacleAvoidanceEnv` (``reward_food`` with ``food_reward``).

    ## Arguments
    ``scenario`` (default ``"foraging"``), ``observation``, ``max_steps``, ``ir_threshold``,
    ``food_reward``, ``close_area``, ``target_priority``, ``last_seen_steps``, ``search_steps``, ``render_mode``, ``reality`` and
    ``reality_ranges`` (as in :class:`ObstacleAvoidanceEnv`).
    """

    def __init__(
        self,
        scenario: str | Scenario = "foraging",
        observation: str = "discrete",
        max_steps: int = 1000,
        ir_threshold: float | None = None,
        food_reward: float = 0.0,
        close_area: float = 0.02,
        target_priority: str = "target",
        last_seen_steps: int | None = None,
        search_steps: int | None = None,
        render_mode: str | None = None,
        reality=None,
        **kwargs,
    ):
        sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
        check_last_seen_steps(last_seen_steps)
        check_search_steps(search_steps, last_seen_steps)
        if sc.food.count == 0:
            raise ValueError(f"{sc.source}: a foraging scenario needs food (food.count > 0)")
        if target_priority not in ("target", "obstacle_ahead"):
            raise ValueError(f"target_priority must be 'target' (the paper's) or 'obstacle_ahead', got {target_priority!r}")
        reality = load_reality(reality)
        ir = ir_states(reality.scenario_for(sc), ir_threshold)
        task = Foraging(ir=ir, blobs=BlobStates(close_area=close_area), food_reward=food_reward, priority=target_priority,
                        last_seen_steps=last_seen_steps, search_steps=search_steps)  # fmt: skip
        super().__init__(task, sc, observation, max_steps, render_mode, reality=reality, **kwargs)
