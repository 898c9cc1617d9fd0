"""Evaluation: a learned table's greedy policy, or a baseline, run by the same code; and the
greedy evaluation of finished runs beside the baselines."""

from __future__ import annotations

import numpy as np
import pandas as pd

from marl_robobo.envs.predator_prey_v0 import parallel_env
from marl_robobo.experiments.chase import run_chase_epoch
from marl_robobo.experiments.policies import BraitenbergPolicy, RandomPolicy, TablePolicy, chase_drivers
from marl_robobo.experiments.protocols import ENVS
from marl_robobo.experiments.runs import SINGLE, epoch_seed, load_tables
from marl_robobo.learning import QLearningAgent, QTable
from marl_robobo.tasks.metrics import EpochMetrics


def evaluate(
    policy, task: str, scenario: str, episodes: int, steps: int, seed: int = 0, env_options: dict | None = None
) -> pd.DataFrame:
    """Run ``policy`` for ``episodes`` episodes of up to ``steps`` steps; one metrics row each."""
    env = ENVS[task](scenario=scenario, max_steps=steps, **(env_options or {}))
    policy.check(env)
    rows = []
    for episode in range(episodes):
        rng = np.random.default_rng(epoch_seed(seed, episode, 2))
        metrics = EpochMetrics()
        state, info = env.reset(seed=epoch_seed(seed, episode, 3))
        while True:
            state, reward, terminated, truncated, info = env.step(policy.act(state, info, rng))
            metrics.add(reward, info, env.coverage.share)
            if terminated or truncated:
                break
        rows.append({"task": task, "scenario": env.scenario.name, "policy": policy.name, "seed": seed, "episode": episode, **metrics.row()})
    return pd.DataFrame(rows)


def evaluate_runs(protocol, runs, steps: int | None = None, progress: bool = True) -> pd.DataFrame:
    """Greedy evaluation of the tables of finished runs ``[(seed, run_dir), ...]`` on the
    protocol's evaluation scenarios (and a dithering one, with the evaluation's ``epsilon``),
    beside the baselines (random and Braitenberg), with the same seeds and the protocol's env
    options; one row per episode (and agent), ``run`` naming the training seed."""
    from tqdm import tqdm

    ev = protocol.evaluation
    steps = steps or ev.steps
    tables_of = {seed: load_tables(run_dir) for seed, run_dir in runs}
    frames = []
    for scenario in tqdm(ev.maps(), desc="evaluating", unit="scenario", leave=False, disable=not progress):
        for seed, tables in tables_of.items():
            if protocol.task == "predator_prey":
                for policy in ("learned", "random", "braitenberg"):
                    frame = evaluate_chase(tables, scenario, ev.episodes, steps, 1000 + seed, protocol.env, policy)
                    frames.append(frame.assign(run=seed))
                continue
            dithering = [TablePolicy(tables[SINGLE], ev.epsilon)] if ev.epsilon else []
            for policy in (TablePolicy(tables[SINGLE]), *dithering, RandomPolicy(), BraitenbergPolicy()):
                frame = evaluate(policy, protocol.task, scenario, ev.episodes, steps, 1000 + seed, protocol.env)
                frames.append(frame.assign(run=seed))
    table = pd.concat(frames, ignore_index=True)
    table.insert(1, "protocol", protocol.name)
    return table


def evaluate_chase(
    tables: dict, scenario, episodes: int, steps: int, seed: int = 0, env_options: dict | None = None, policy: str = "learned"
):
    """Greedy evaluation of predator-prey tables (``policy="learned"``), or of baseline
    predators (``"random"``: uniformly random; ``"braitenberg"``: steering to the prey's blob,
    away from obstacles) against the same prey (a learning prey acts on its table if one is
    given, else at random); one row per episode and agent."""
    if policy not in ("learned", "random", "braitenberg"):
        raise ValueError(f"expected the policy 'learned', 'random' or 'braitenberg', got {policy!r}")
    env = parallel_env(scenario=scenario, max_cycles=steps, **(env_options or {}))
    learners = {}
    labels = [a.name for a in env.task.actions]
    for agent in env.possible_agents:
        task, states = env.agent_table_labels(agent)
        table = tables.get(agent)
        if table is None and policy == "learned" and agent.startswith("predator"):
            raise KeyError(f"no table for agent {agent!r}; tables are given for {sorted(tables)}")
        if table is None or (policy != "learned" and agent.startswith("predator")):
            table = QTable(task, states, labels)
        table.check_fits(task, states, labels)
        learners[agent] = QLearningAgent(table)
    random_sides = {"predator"} if policy == "random" else set()
    random_sides |= {"prey"} if any(a.startswith("prey") and a not in tables for a in env.possible_agents) else set()
    drivers = chase_drivers(env, policy)
    rows = []
    for episode in range(episodes):
        for k, learner in enumerate(learners.values()):
            learner.rng = np.random.default_rng(epoch_seed(seed, episode, 10 + k))
        for driver in drivers.values():
            driver.check_chase(env)  # a fresh escape state every episode
        for row in run_chase_epoch(env, learners, 0.0, epoch_seed(seed, episode, 3), set(), frozenset(random_sides), drivers):
            rows.append({"task": "predator_prey", "scenario": env.scenario.name, "policy": policy, "seed": seed,
                         "episode": episode, **row})  # fmt: skip
    return pd.DataFrame(rows)


def avoidance_by_run(table: pd.DataFrame, crash_limit: float = 2.0, coverage_factor: float = 1.5) -> pd.DataFrame:
    """Per training run of an obstacle-avoidance evaluation (from :func:`evaluate_runs`): the
    learned table's crashes per 1000 steps on each map and its coverage there as a multiple
    of the random policy's (both means over episodes), then the verdict: ``safe`` (at most
    ``crash_limit`` crashes on every map) and ``explores`` (``coverage_factor`` times random's
    coverage on every map). The means over seeds hide a run that fails on one map."""
    by = table.groupby(["policy", "run", "scenario"])[["crashes_per_1000_steps", "coverage"]].mean()
    learned = by.loc["learned"]
    random_coverage = by.loc["random", "coverage"].groupby("scenario").mean()
    crashes = learned["crashes_per_1000_steps"].unstack("scenario")
    coverage = learned["coverage"].unstack("scenario") / random_coverage
    verdict = pd.DataFrame({"safe": (crashes <= crash_limit).all(axis=1), "explores": (coverage >= coverage_factor).all(axis=1)})
    return pd.concat({"crashes per 1000 steps": crashes.round(2), "coverage / random": coverage.round(2), "verdict": verdict}, axis=1)
