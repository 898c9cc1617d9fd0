"""The environments as the libraries people train with meet them: PettingZoo's and
Gymnasium's own checkers, unmodified, Gymnasium's time limits and TorchRL's PettingZoo wrapper."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import max_cycles_test, render_test, state_test

import marl_robobo  # noqa: F401  (registers the environments)
from marl_robobo.envs import ForagingEnv, ObstacleAvoidanceEnv, predator_prey_v0

LEARNING = "predator_prey_learning"


def test_pettingzoo_state_test():
    state_test(predator_prey_v0.env(scenario=LEARNING), predator_prey_v0.parallel_env(scenario=LEARNING))


def test_pettingzoo_max_cycles_test():
    max_cycles_test(predator_prey_v0)


def test_pettingzoo_render_test():
    render_test(predator_prey_v0.env)


def test_the_state_is_the_world_stable_in_shape():
    env = predator_prey_v0.parallel_env(scenario="predator_prey_2v2", max_cycles=40)
    env.reset(seed=0)
    assert env.state_space.shape == (7 * 4 + 2 + 1,) == (len(env.state_labels),)
    first = env.state()
    x, y, _ = env.world.poses[0]
    assert first[env.state_labels.index("predator_0.x")] == pytest.approx(x / 2.4, abs=1e-6)
    assert first[env.state_labels.index("predator_0.y")] == pytest.approx(y / 2.4, abs=1e-6)
    while env.agents:
        env.step({a: 0 for a in env.agents})
        state = env.state()
        assert state.shape == first.shape and state.dtype == np.float32 and env.state_space.contains(state)
    assert env.state()[-1] == 1.0  # the share of the episode gone


@pytest.mark.parametrize("make", [lambda: ForagingEnv(), lambda: ObstacleAvoidanceEnv(observation="features"),
                                  lambda: predator_prey_v0.parallel_env(scenario=LEARNING)])  # fmt: skip
def test_infos_are_numbers_with_the_same_keys_at_reset_and_step(make):
    env = make()
    many = hasattr(env, "possible_agents")
    _, reset_infos = env.reset(seed=0)
    step = env.step({a: 1 for a in env.agents} if many else 1)
    step_infos = step[-1]
    pairs = [(reset_infos[a], step_infos[a]) for a in env.possible_agents] if many else [(reset_infos, step_infos)]
    for at_reset, at_step in pairs:
        assert at_reset.keys() == at_step.keys()
        for info in (at_reset, at_step):
            for key, value in info.items():
                assert np.asarray(value).dtype.kind in "biuf", (key, value)
    described = env.describe(env.possible_agents[0]) if many else env.describe()
    assert isinstance(described["state_name"], str) and isinstance(described["reward_terms"], dict)


def test_gymnasium_time_limit_owns_truncation():
    env = gym.make("marl_robobo/ObstacleAvoidance-v0", max_episode_steps=1200)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        *_, truncated, _ = env.step(0)
        steps += 1
    assert steps == 1200
    assert gym.make("marl_robobo/Foraging-v0").spec.max_episode_steps == 1000
    check_env(gym.make("marl_robobo/Foraging-v0").unwrapped)


def test_torchrl_reads_the_chase_with_its_state():
    pytest.importorskip("torchrl")
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    env = PettingZooWrapper(env=predator_prey_v0.parallel_env(scenario=LEARNING, max_cycles=20), return_state=True)
    rollout = env.rollout(25)
    assert "state" in rollout.keys()
    assert rollout["state"].shape[-1] == env.observation_spec["state"].shape[-1] == 7 * 2 + 1 + 1
    assert {("predator", "info", "captures"), ("prey", "info", "reward_captured")} <= set(rollout.keys(True))
    assert rollout.batch_size[0] <= 20
