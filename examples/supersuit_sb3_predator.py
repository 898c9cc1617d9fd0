"""PPO (Stable-Baselines3) on the predator, through SuperSuit's PettingZoo-to-vector-env
conversion, against a random predator on the same seeds.

Stable-Baselines3's ``seed=`` calls ``env.seed()``, which SuperSuit's vector env does not have
(``AttributeError: 'ConcatVecEnv' object has no attribute 'seed'``), and so does its
``reset(seed=...)``. Leave ``seed`` out of ``PPO(...)``, seed the model with
``set_random_seed``, and seed the environments once through SuperSuit's own vector env
(``envs.venv.reset(seed=...)``): the later unseeded resets go on from those generators.
After 300 000 steps (about 5 minutes on 2 cores) it catches the wanderer in each of 20 test
episodes, where a random predator does in half. Run: ``python examples/supersuit_sb3_predator.py``.
"""

from __future__ import annotations

import argparse

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import set_random_seed

from marl_robobo.envs import predator_prey_v0

# The scripted wanderer prey. The predator is paid 2000 a capture on top of the paper's state
# rewards, and nothing else: with the Q-learning protocols' terms instead (1000 a capture, -20
# touching a wall, -10 in an object state) PPO learned to keep away from everything, the prey
# included (no capture in 20 episodes after 300 000 steps); with these it catches it in all 20.
ENV = {"scenario": "predator_prey", "observation": "normalized", "capture_reward": 2000.0,
       "max_cycles": 500}  # fmt: skip


def capture_rate(policy, episodes: int, seed: int) -> float:
    """Share of ``episodes`` (seeds seed, seed + 1, ...) in which the predator caught the prey."""
    env, caught = predator_prey_v0.parallel_env(**ENV), 0
    for k in range(episodes):
        observations, _ = env.reset(seed=seed + k)
        while env.agents:
            observations, *_ = env.step({a: policy(observations[a]) for a in env.agents})
        caught += env.captured > 0
    return caught / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=300_000)
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    envs = ss.pettingzoo_env_to_vec_env_v1(predator_prey_v0.parallel_env(**ENV))
    envs = ss.concat_vec_envs_v1(envs, args.envs, num_cpus=0, base_class="stable_baselines3")
    envs.venv.reset(seed=args.seed)
    set_random_seed(args.seed)
    model = PPO("MlpPolicy", envs, n_steps=256, batch_size=512, learning_rate=3e-4, ent_coef=0.01, verbose=0)
    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3's default logger leaves an empty folder in /tmp
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    rng = np.random.default_rng(args.seed)
    learned = capture_rate(lambda o: int(model.predict(o, deterministic=True)[0]), args.episodes, 1000)
    random = capture_rate(lambda o: int(rng.integers(6)), args.episodes, 1000)
    print(f"PPO predator after {args.timesteps} steps: captures in {learned:.0%} of {args.episodes} episodes "
          f"(random predator, same seeds: {random:.0%})")  # fmt: skip


if __name__ == "__main__":
    main()
