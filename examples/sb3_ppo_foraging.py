"""PPO (Stable-Baselines3) on Foraging's normalized features, against a random policy.

The paper's reward pays for seeing food close, not for eating it, and PPO learns exactly that:
to hover in front of an item. Paying for each item eaten (``food_reward``, here 2000 per item)
is what teaches it to eat: after 600 000 steps (about 7 minutes on 2 cores) it eats all 7
items in every test episode, where a random policy eats about 1. Run:
``python examples/sb3_ppo_foraging.py``.
"""

from __future__ import annotations

import argparse

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.env_util import make_vec_env

from marl_robobo.envs import ForagingEnv

ENV = {"observation": "normalized", "food_reward": 2000.0, "max_steps": 1000}


def food_eaten(policy, episodes: int, seed: int) -> list[int]:
    """Items eaten in each of ``episodes`` greedy episodes (seeds seed, seed + 1, ...)."""
    env, eaten = ForagingEnv(**ENV), []
    for k in range(episodes):
        observation, _ = env.reset(seed=seed + k)
        total, done = 0, False
        while not done:
            observation, _, terminated, truncated, info = env.step(policy(observation))
            total += info["food_eaten"]
            done = terminated or truncated
        eaten.append(total)
    return eaten


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=600_000)
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    envs = make_vec_env(ForagingEnv, n_envs=args.envs, seed=args.seed, env_kwargs=ENV)
    model = PPO("MlpPolicy", envs, n_steps=256, batch_size=512, learning_rate=3e-4, ent_coef=0.01, seed=args.seed, verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default logger leaves an empty folder in /tmp
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    rng = np.random.default_rng(args.seed)
    learned = food_eaten(lambda o: int(model.predict(o, deterministic=True)[0]), args.episodes, 1000)
    random = food_eaten(lambda o: int(rng.integers(6)), args.episodes, 1000)
    print(f"PPO after {args.timesteps} steps: {np.mean(learned):.2f} of 7 items per 1000-step episode "
          f"(random policy, same seeds: {np.mean(random):.2f})")  # fmt: skip


if __name__ == "__main__":
    main()
