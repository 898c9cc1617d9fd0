"""The native vector env: Gymnasium's VectorEnv API, the same run on one worker or several, the
same steps as the environments alone, and next-step autoreset."""

import numpy as np
import pytest

from marl_robobo.envs import ObstacleAvoidanceEnv
from marl_robobo.vector import ChaseVectorEnv, RoboboVectorEnv


def rollout(envs, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    out = [envs.reset(seed=seed)[0]]
    for _ in range(steps):
        out.append(envs.step(rng.integers(0, 6, envs.num_envs)))
    return out


def same(a, b) -> bool:
    flat = lambda x: [np.asarray(v) for v in (x if isinstance(x, tuple) else (x,)) if not isinstance(v, dict)]  # noqa: E731
    return all(all(np.array_equal(p, q) for p, q in zip(flat(x), flat(y))) for x, y in zip(a, b))


def test_one_worker_or_three_give_the_same_run():
    runs = []
    for workers in (1, 3):
        envs = RoboboVectorEnv("foraging", num_envs=5, workers=workers, max_steps=12, observation="normalized")
        runs.append(rollout(envs, 30))
        envs.close()
    assert same(*runs)


def test_each_sub_environment_is_the_environment_alone():
    envs = RoboboVectorEnv("obstacle_avoidance", num_envs=3, workers=2, max_steps=1000)
    observations, infos = envs.reset(seed=7)
    single = ObstacleAvoidanceEnv(max_steps=1000)
    first, _ = single.reset(seed=8)  # sub-environment 1 is seeded seed + 1
    assert observations[1] == first and infos["_state"].all()
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = rng.integers(0, 6, 3)
        observations, rewards, _, _, infos = envs.step(actions)
        observation, reward, _, _, info = single.step(int(actions[1]))
        assert observations[1] == observation and rewards[1] == reward
        assert np.array_equal(infos["ir"][1], info["ir"]) and infos["crash"][1] == info["crash"]
    envs.close()


def test_an_ended_episode_resets_in_the_next_step():
    envs = RoboboVectorEnv("foraging", num_envs=2, workers=2, max_steps=3)
    envs.reset(seed=0)
    for _ in range(2):
        *_, truncations, _ = envs.step(np.zeros(2, dtype=np.int64))
        assert not truncations.any()
    *_, truncations, _ = envs.step(np.zeros(2, dtype=np.int64))
    assert truncations.all()
    _, rewards, terminations, truncations, _ = envs.step(np.zeros(2, dtype=np.int64))  # the reset step
    assert not truncations.any() and not terminations.any() and (rewards == 0).all()
    envs.close()


def test_bad_use_is_a_clear_error():
    with pytest.raises(ValueError, match="task must be one of"):
        RoboboVectorEnv("predator_prey")
    with pytest.raises(ValueError, match="num_envs must be a whole number >= 1"):
        RoboboVectorEnv("foraging", num_envs=0)
    envs = RoboboVectorEnv("foraging", num_envs=2, workers=1)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="actions must be 2 integers"):
        envs.step([0.5, 1.5])
    envs.close()
    with pytest.raises(RuntimeError, match="closed"):
        envs.step([0, 0])


def chase_rollout(envs, steps: int):
    rng = np.random.default_rng(1)
    out = [envs.reset(seed=3)[0]]
    for _ in range(steps):
        actions = {a: rng.integers(0, 6, envs.num_envs) for a in envs.possible_agents}
        observations, rewards, terminations, truncations, infos = envs.step(actions)
        out.append((observations, rewards, terminations, envs.state(), envs.active))
    return out


def test_the_batched_chase_is_the_same_on_one_worker_or_two():
    runs = []
    for workers in (1, 2):
        envs = ChaseVectorEnv(num_envs=3, workers=workers, scenario="predator_prey_learning", max_cycles=15)
        runs.append(chase_rollout(envs, 40))
        envs.close()
    flat = lambda x: [v for item in (x if isinstance(x, tuple) else (x,)) for v in (item.values() if isinstance(item, dict) else [item])]  # noqa: E731
    assert all(all(np.array_equal(p, q) for p, q in zip(flat(x), flat(y))) for x, y in zip(*runs))


def test_each_batched_chase_is_the_parallel_env_alone():
    from marl_robobo.envs import predator_prey_v0

    envs = ChaseVectorEnv(num_envs=2, workers=2, scenario="predator_prey_learning", max_cycles=500)
    observations, _ = envs.reset(seed=10)
    single = predator_prey_v0.parallel_env(scenario="predator_prey_learning", max_cycles=500)
    alone, _ = single.reset(seed=11)  # world 1 is seeded seed + 1
    assert envs.state().shape == (2, single.state_space.shape[0])
    assert all(observations[a][1] == alone[a] for a in single.possible_agents)
    rng = np.random.default_rng(0)
    while single.agents:
        actions = {a: rng.integers(0, 6, 2) for a in envs.possible_agents}
        observations, rewards, terminations, _, infos = envs.step(actions)
        alone, alone_rewards, alone_terminations, _, alone_infos = single.step({a: int(actions[a][1]) for a in single.agents})
        assert np.array_equal(envs.state()[1], single.state())
        for agent in alone:
            assert observations[agent][1] == alone[agent] and rewards[agent][1] == alone_rewards[agent]
            assert terminations[agent][1] == alone_terminations[agent] and infos[agent]["captures"][1] == alone_infos[agent]["captures"]
        assert {a for a in envs.possible_agents if envs.active[a][1]} == set(single.agents)
    envs.close()


def test_a_finished_chase_resets_in_the_next_step():
    envs = ChaseVectorEnv(num_envs=1, workers=1, max_cycles=2)
    envs.reset(seed=0)
    act = {"predator_0": np.zeros(1, dtype=np.int64)}
    envs.step(act)
    *_, truncations, _ = envs.step(act)
    assert truncations["predator_0"].all() and not envs.active["predator_0"].any()
    _, rewards, _, truncations, _ = envs.step(act)  # the reset step
    assert not truncations["predator_0"].any() and envs.active["predator_0"].all() and (rewards["predator_0"] == 0).all()
    with pytest.raises(ValueError, match="a dict with an array of 1 actions for each of"):
        envs.step([0])
    envs.close()
