"""Frames of one episode of a policy, for GIFs: a single-robot task or predator-prey."""

from __future__ import annotations

import numpy as np

from marl_robobo.experiments.policies import chase_drivers
from marl_robobo.experiments.protocols import ENVS


def render_episode(
    policy, task: str, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False,
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames (top-down view and camera) of one episode of a single-robot policy."""
    from tqdm import tqdm

    env = ENVS[task](scenario=scenario, max_steps=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    policy.check(env)
    rng = np.random.default_rng(seed)
    state, info = env.reset(seed=seed)
    frames = [env.render()]
    for _ in tqdm(range(steps), desc=f"render {task}", unit="step", leave=False, disable=not progress):
        state, _, terminated, truncated, info = env.step(policy.act(state, info, rng))
        frames.append(env.render())
        if terminated or truncated:
            break
    return frames


def render_chase(
    tables: dict, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False, policy: str = "learned",
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames of one predator-prey episode: agents with a table act greedily on it, the
    others uniformly at random; with ``policy="braitenberg"``, the predators follow the
    Braitenberg baseline."""
    from tqdm import tqdm

    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.learning import greedy_action

    env = parallel_env(scenario=scenario, max_cycles=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    rng = np.random.default_rng(seed)
    drivers = chase_drivers(env, policy)
    observations, infos = env.reset(seed=seed)
    frames = [env.render()]
    for _ in tqdm(range(steps), desc="render predator_prey", unit="step", leave=False, disable=not progress):
        if not env.agents:
            break
        actions = {}
        for a in env.agents:
            if a in drivers:
                actions[a] = drivers[a].act(int(observations[a]), infos[a], rng)
            elif a in tables:
                actions[a] = greedy_action(tables[a].values[int(observations[a])], rng)
            else:
                actions[a] = int(rng.integers(len(env.task.actions)))
        observations, _, _, _, infos = env.step(actions)
        frames.append(env.render())
    return frames
