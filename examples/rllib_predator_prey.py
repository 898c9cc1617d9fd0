"""Multi-agent PPO (RLlib) with one policy per role: a learning predator against a learning
prey, both trained at once, each scored against a random player on the same seeds.

RLlib pins an older Gymnasium (``ray[rllib]`` 2.61 asks for ``gymnasium==1.2.2``), so give it a
virtual environment of its own: ``pip install '.[rllib]'`` there. The env goes in through
RLlib's own PettingZoo wrapper, ``ParallelPettingZooEnv``; ``policy_mapping_fn`` sends
``predator_*`` agents to the ``predator`` module and ``prey_*`` to ``prey``. Eight envs step
side by side in this process, their inference batched: 2.6 times the rate of one env on a
separate env-runner here. After 160 000 agent steps (40 iterations, about 7 minutes on 2 cores)
the predator catches the learned prey in all 20 test episodes, where a random predator does in
half; the prey has not learned to escape by then (a random prey is caught in 18 of 20). Run:
``python examples/rllib_predator_prey.py`` (see ``--help`` for the budget).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env
from tqdm import trange

from marl_robobo.envs import predator_prey_v0

# A learning prey (the scenario's prey_0) and predator; the predator is paid 2000 a capture on
# top of the paper's state rewards, as in the SuperSuit example, and the prey its own table.
ENV = {"scenario": "predator_prey_learning", "observation": "normalized", "capture_reward": 2000.0,
       "max_cycles": 500}  # fmt: skip


def role(agent_id: str, *args, **kwargs) -> str:
    return "predator" if agent_id.startswith("predator") else "prey"


def greedy(module):
    """A policy from a trained RLModule: the action of the largest logit."""

    def act(observation: np.ndarray) -> int:
        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.as_tensor(observation[None], dtype=torch.float32)})
        return int(out[Columns.ACTION_DIST_INPUTS][0].argmax())

    return act


def capture_rate(predator, prey, episodes: int, seed: int) -> float:
    """Share of ``episodes`` (seeds seed, seed + 1, ...) that end in a capture."""
    env, caught = predator_prey_v0.parallel_env(**ENV), 0
    for k in range(episodes):
        observations, _ = env.reset(seed=seed + k)
        while env.agents:
            actions = {a: (predator if role(a) == "predator" else prey)(observations[a]) for a in env.agents}
            observations, *_ = env.step(actions)
        caught += env.captured > 0
    return caught / episodes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--iterations", type=int, default=40, help="PPO iterations of --batch agent steps")
    parser.add_argument("--batch", type=int, default=4000, help="agent steps (both roles) per iteration")
    parser.add_argument("--envs", type=int, default=8, help="environments stepped side by side (their inference batched)")
    parser.add_argument("--runners", type=int, default=0, help="env-runner processes (0: sample in this one)")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    register_env("marl_robobo_predator_prey", lambda config: ParallelPettingZooEnv(predator_prey_v0.parallel_env(**config)))
    config = (
        PPOConfig()
        .environment("marl_robobo_predator_prey", env_config=ENV)
        .multi_agent(policies={"predator", "prey"}, policy_mapping_fn=role)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"predator": RLModuleSpec(), "prey": RLModuleSpec()}))
        .env_runners(num_env_runners=args.runners, num_envs_per_env_runner=args.envs)
        .training(train_batch_size_per_learner=args.batch, minibatch_size=min(512, args.batch), num_epochs=6, lr=3e-4,
                  entropy_coeff=0.01)  # fmt: skip
        .debugging(seed=args.seed)
    )
    algo = config.build_algo()
    try:
        progress = trange(args.iterations, desc="PPO iterations")
        for _ in progress:
            runners = algo.train()["env_runners"]
            if "episode_len_mean" in runners:  # once an episode has ended: shorter is an earlier capture
                progress.set_postfix(episode_steps=f"{runners['episode_len_mean']:.0f}")
        predator, prey = greedy(algo.get_module("predator")), greedy(algo.get_module("prey"))
    finally:
        algo.stop()
    rng = np.random.default_rng(args.seed)
    random = lambda observation: int(rng.integers(6))  # noqa: E731
    steps = args.iterations * args.batch
    learned = capture_rate(predator, prey, args.episodes, 1000)
    random_predator = capture_rate(random, prey, args.episodes, 1000)
    random_prey = capture_rate(predator, random, args.episodes, 1000)
    print(f"RLlib PPO after {steps} agent steps: the learned predator catches the learned prey in {learned:.0%} of "
          f"{args.episodes} episodes (a random predator, same seeds: {random_predator:.0%}); it catches a random prey "
          f"in {random_prey:.0%}")  # fmt: skip


if __name__ == "__main__":
    main()
