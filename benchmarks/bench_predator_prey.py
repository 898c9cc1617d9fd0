"""Agent-steps per second of the predator-prey ParallelEnv, beside PettingZoo's MPE simple_tag.

Both are stepped with random actions through their parallel API. Ours is the 1 versus 1
arena with both robots learning agents, each with full sensing every step (8 IR readings, a
rendered camera frame, OpenCV blob detection). simple_tag (from ``mpe2``, a benchmark-only
extra: ``pip install mpe2``) has 3 adversaries and 1 good agent. Then the cost per robot from
2 to 16 robots. The machine is shared: the two environments are measured in short alternating
rounds, and the figures are the best round of each and the median of the rounds' ratios.

Run: ``python benchmarks/bench_predator_prey.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from marl_robobo.envs import predator_prey_v0
from marl_robobo.sim import load_scenario
from marl_robobo.sim.scenario import ArenaSpec, RobotSpec


def agent_steps_per_second(env, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(seed)
    count = 0
    start = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            env.reset()
        actions = {a: env.action_space(a).sample() for a in env.agents}
        count += len(env.step(actions)[0])
    return count / (time.perf_counter() - start)


def crowd(n: int):
    """n robots, half predators and half learning prey, in an arena that grows with n."""
    base = load_scenario("predator_prey_learning")
    side = 2.0 * max(1.0, (n / 2) ** 0.5)
    robots = tuple(
        RobotSpec(f"predator_{i}", "yellow", "predator") if i < n // 2 else RobotSpec(f"prey_{i - n // 2}", "red", "prey")
        for i in range(n)
    )
    return dataclasses.replace(base, arena=ArenaSpec(width=side, length=side), robots=robots, cylinders=())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()

    ours = predator_prey_v0.parallel_env(scenario="predator_prey_learning", max_cycles=10**9)
    try:
        from mpe2 import simple_tag_v3

        tag = simple_tag_v3.parallel_env(num_good=1, num_adversaries=3, num_obstacles=2, max_cycles=10**9)
    except ImportError:
        tag = None
        print("mpe2 is not installed (pip install mpe2): simple_tag is left out")
    # Short alternating rounds: both environments see the same machine in each round, so the
    # ratio of a round is a fair one even while the machine's speed drifts.
    rounds = []
    for _ in range(args.repeats):
        rate = agent_steps_per_second(ours, args.steps)
        rounds.append((rate, agent_steps_per_second(tag, args.steps) if tag is not None else float("nan")))
    rates = np.array(rounds)
    print(f"predator_prey_v0 1v1, full sensing: {rates[:, 0].max():10,.0f} agent-steps/s (best of {args.repeats} rounds)")
    if tag is not None:
        ratios = rates[:, 0] / rates[:, 1]
        print(f"mpe2 simple_tag 3v1:                {rates[:, 1].max():10,.0f} agent-steps/s")
        print(f"ratio of the bests:                 {rates[:, 0].max() / rates[:, 1].max():10.2f} (target >= 2)")
        print(f"ratio per round:                    {np.median(ratios):10.2f} median, {ratios.min():.2f} to {ratios.max():.2f}")

    print(f"\n{'robots':>6} {'env-steps/s':>12} {'agent-steps/s':>14} {'us per robot-step':>18}")
    for n in (2, 4, 8, 16):
        env = predator_prey_v0.parallel_env(scenario=crowd(n), max_cycles=10**9)
        steps = max(200, args.steps // n)
        rate = max(agent_steps_per_second(env, steps) for _ in range(max(2, args.repeats // 2)))
        print(f"{n:>6} {rate / n:>12,.0f} {rate:>14,.0f} {1e6 / rate:>18.1f}")


if __name__ == "__main__":
    main()
