"""Misuse of the environments is an error that says what to do, never a silent step or an
AttributeError. A new case is one line."""

import numpy as np
import pytest
from gymnasium.error import ResetNeeded

from marl_robobo.envs import ForagingEnv, ObstacleAvoidanceEnv, predator_prey_v0
from marl_robobo.sim import parse_scenario


def fresh_single():
    return ForagingEnv(max_steps=3)


def reset_single():
    env = fresh_single()
    env.reset(seed=0)
    return env


def ended_single():
    env = reset_single()
    for _ in range(3):
        env.step(0)
    return env


def fresh_chase():
    return predator_prey_v0.parallel_env(max_cycles=3)


def reset_chase():
    env = fresh_chase()
    env.reset(seed=0)
    return env


def ended_chase():
    env = reset_chase()
    while env.agents:
        env.step({a: 0 for a in env.agents})
    return env


FACING = """
name = "facing"
[arena]
width = 2.0
length = 2.0
[[robots]]
name = "predator_0"
colour = "yellow"
role = "predator"
start = { x = 0.5, y = 1.0, heading_deg = 0 }
[[robots]]
name = "prey_0"
colour = "red"
role = "prey"
start = { x = 0.9, y = 1.0, heading_deg = 180 }
[[robots]]
name = "prey_1"
colour = "red"
role = "prey"
controller = "stationary"
start = { x = 1.6, y = 1.6, heading_deg = 0 }
"""


def captured_chase():
    """A learning prey caught while another prey is still free: predator and prey drive into
    each other."""
    env = predator_prey_v0.parallel_env(scenario=parse_scenario(FACING, "facing.toml"), max_cycles=50)
    env.reset(seed=0)
    for _ in range(20):
        if "prey_0" not in env.agents:
            break
        env.step({a: 0 for a in env.agents})  # both forwards
    return env


# (case, make the env, misuse it, error type, what the message says)
CASES = [
    ("step before reset", fresh_single, lambda e: e.step(0), ResetNeeded, "call reset() before step()"),
    ("render before reset", fresh_single, lambda e: e.render(), ResetNeeded, "call reset() before render()"),
    ("step after the end", ended_single, lambda e: e.step(0), ResetNeeded, "the episode has ended"),
    ("a boolean action", reset_single, lambda e: e.step(True), ValueError, "an integer in 0..5, got True"),
    ("a numpy boolean action", reset_single, lambda e: e.step(np.bool_(False)), ValueError, "an integer in 0..5"),
    ("an action out of range", reset_single, lambda e: e.step(6), ValueError, "an integer in 0..5, got 6"),
    ("a string action", reset_single, lambda e: e.step("forwards"), ValueError, "got 'forwards'"),
    ("chase step before reset", fresh_chase, lambda e: e.step({"predator_0": 0}), ResetNeeded, "call reset() before step()"),
    ("chase render before reset", fresh_chase, lambda e: e.render(), ResetNeeded, "call reset() before render()"),
    ("chase step after the end", ended_chase, lambda e: e.step({}), ResetNeeded, "the episode has ended"),
    ("a list of actions", reset_chase, lambda e: e.step([0]), TypeError, "actions must be a dict of agent name to action, got list"),
    ("an unknown agent", reset_chase, lambda e: e.step({"predator_0": 0, "predator_9": 1}), ValueError, "'predator_9', which is not an agent"),
    ("a missing agent", reset_chase, lambda e: e.step({}), ValueError, "no action for agent(s) ['predator_0']"),
    ("a boolean chase action", reset_chase, lambda e: e.step({"predator_0": True}), ValueError, "got True"),
]


@pytest.mark.parametrize("case, make, misuse, error, message", CASES, ids=[c[0] for c in CASES])
def test_misuse_is_a_clear_error(case, make, misuse, error, message):
    env = make()
    with pytest.raises(error) as raised:
        misuse(env)
    assert message in str(raised.value)


def test_an_action_for_a_captured_prey_is_refused():
    env = captured_chase()
    assert "prey_0" not in env.agents and env.agents, "the learning prey should be caught while the predator goes on"
    with pytest.raises(ValueError, match="'prey_0', which is done"):
        env.step({"predator_0": 0, "prey_0": 0})


def test_stepping_after_the_end_does_not_move_the_world():
    env = ended_chase()
    poses = env.world.poses.copy()
    with pytest.raises(ResetNeeded):
        env.step({})
    assert np.array_equal(env.world.poses, poses)


def test_a_one_robot_task_refuses_a_scenario_of_several():
    with pytest.raises(ValueError, match="obstacle_avoidance is a one-robot task, and the scenario has 2 robots"):
        ObstacleAvoidanceEnv(scenario="predator_prey")
