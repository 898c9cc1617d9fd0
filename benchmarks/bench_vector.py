"""Environment steps per second of Foraging batched: one env in this process, marl_robobo's
native vector env on 1..k workers, and Gymnasium's Sync and Async vector envs (SuperSuit's
vector env for a Gymnasium environment, ``gym_vec_env_v0``, is Gymnasium's own); then the
predator's side of predator-prey: one env, the native ``ChaseVectorEnv`` and SuperSuit's
PettingZoo vector env (``pettingzoo_env_to_vec_env_v1`` and ``concat_vec_envs_v1``, in this
process and on k processes), one learning predator per world against the scripted wanderer.

Run: ``python benchmarks/bench_vector.py`` (``--workers 2`` on a 2-core machine). Every
vectorizer steps the same number of environments with random actions; the figures are
env-steps (one step of one environment) per wall second, the median and the best of the
repeats, the cost per step in microseconds of wall time, and the median ratio to one env
measured in the same repeat. The target: the native env on k workers reaches >= 0.8 x k times
the single env's rate.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import marl_robobo  # noqa: F401  (registers the environments)
from marl_robobo.envs import ForagingEnv, predator_prey_v0
from marl_robobo.vector import ChaseVectorEnv, RoboboVectorEnv

CHASE = {"observation": "normalized"}


def single_rate(steps: int) -> float:
    env = ForagingEnv(observation="normalized")
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, steps).tolist()
    start = time.perf_counter()
    for a in actions:
        *_, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def single_chase_rate(steps: int) -> float:
    env = predator_prey_v0.parallel_env(**CHASE)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 6, steps).tolist()
    start = time.perf_counter()
    for a in actions:
        env.step({"predator_0": a})
        if not env.agents:
            env.reset()
    return steps / (time.perf_counter() - start)


class _Chase:
    """The native chase vector env with the predator's actions as one array, as SuperSuit takes them."""

    def __init__(self, num_envs: int, workers: int):
        self.envs, self.num_envs = ChaseVectorEnv(num_envs, workers, **CHASE), num_envs

    def reset(self, seed=None):
        return self.envs.reset(seed=seed)

    def step(self, actions):
        return self.envs.step({"predator_0": actions})

    def close(self):
        self.envs.close()


def supersuit_chase(num_envs: int, cpus: int):
    import supersuit as ss

    return ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(predator_prey_v0.parallel_env(**CHASE)), num_envs, num_cpus=cpus)


def vector_rate(envs, steps: int) -> float:
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    batches = max(1, steps // envs.num_envs)
    actions = [rng.integers(0, 6, envs.num_envs) for _ in range(batches)]
    envs.step(actions[0])  # start-up outside the clock
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    return batches * envs.num_envs / (time.perf_counter() - start)


def gym_envs(kind: str, n: int):
    fns = [lambda: ForagingEnv(observation="normalized") for _ in range(n)]
    return gym.vector.SyncVectorEnv(fns) if kind == "sync" else gym.vector.AsyncVectorEnv(fns)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000, help="env-steps per measurement")
    parser.add_argument("--envs", type=int, default=16, help="environments per vectorizer")
    parser.add_argument("--workers", type=int, default=2, help="the most worker processes")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"{args.envs} environments per vectorizer, random actions; {args.repeats} repeats, every vectorizer measured in "
          "each beside one env in process (the machine is shared: a slow spell hits them alike)")  # fmt: skip
    rows = [(f"marl_robobo.vector, {w} worker{'s' if w > 1 else ''}", lambda w=w: RoboboVectorEnv("foraging", args.envs, w, observation="normalized"))
            for w in range(1, args.workers + 1)]  # fmt: skip
    rows += [("gymnasium SyncVectorEnv", lambda: gym_envs("sync", args.envs)),
             (f"gymnasium AsyncVectorEnv ({args.envs} procs)", lambda: gym_envs("async", args.envs)),
             (f"gymnasium AsyncVectorEnv ({args.workers} procs)", lambda: gym_envs("async", args.workers))]  # fmt: skip
    measure("Foraging, normalized features", single_rate, rows, args)
    rows = [(f"marl_robobo ChaseVectorEnv, {w} worker{'s' if w > 1 else ''}", lambda w=w: _Chase(args.envs, w))
            for w in range(1, args.workers + 1)]  # fmt: skip
    rows += [("supersuit, in process", lambda: supersuit_chase(args.envs, 0)),
             (f"supersuit, {args.workers} procs", lambda: supersuit_chase(args.envs, args.workers))]  # fmt: skip
    measure("Predator-prey, the predator's normalized features (the wanderer scripted)", single_chase_rate, rows, args)


def measure(title: str, single, rows, args) -> None:
    """Each repeat measures one env in process, then every vectorizer; the ratio is the median
    of each repeat's vectorizer rate over that repeat's one-env rate."""
    made = [(label, make()) for label, make in rows]
    one, rates = [], {label: [] for label, _ in made}
    for _ in range(args.repeats):
        one.append(single(args.steps))
        for label, envs in made:
            rates[label].append(vector_rate(envs, args.steps))
    for _, envs in made:
        envs.close()
    print(f"\n{title}")
    print(f"{'vectorizer':<38} {'median steps/s':>14} {'best':>9} {'us/step':>9} {'x one env':>10}")
    print(f"{'one env, in process':<38} {np.median(one):>14,.0f} {max(one):>9,.0f} {1e6 / np.median(one):>9.1f} {1.0:>10.2f}")
    for label, values in rates.items():
        ratio = np.median(np.asarray(values) / np.asarray(one))
        print(f"{label:<38} {np.median(values):>14,.0f} {max(values):>9,.0f} {1e6 / np.median(values):>9.1f} {ratio:>10.2f}")


if __name__ == "__main__":
    main()
