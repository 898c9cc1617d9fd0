"""One epoch of predator-prey with a Q-table per learning agent, and its per-agent metrics."""

from __future__ import annotations

import math

import numpy as np


def run_chase_epoch(
    env, learners: dict, epsilon: float, seed: int, learning_sides: set[str], random_sides: frozenset[str] = frozenset()
) -> list[dict]:
    """Run one episode of the parallel env; the agents of ``learning_sides`` learn with
    ``epsilon``, the others act greedily on frozen tables, or uniformly at random if their
    role is in ``random_sides`` (a random baseline). Returns one metrics row per agent."""
    observations, infos = env.reset(seed=seed)
    role = {a: a.split("_")[0] for a in env.possible_agents}
    learns = {a: role[a] in learning_sides for a in env.possible_agents}
    eps = {a: epsilon if learns[a] else 1.0 if role[a] in random_sides else 0.0 for a in env.possible_agents}
    stats = {a: {"cumulative_reward": 0.0, "seen_steps": 0, "seen_close_steps": 0, "longest_seen_run": 0,
                 "captures": 0, "steps_to_first_capture": math.nan, "steps": 0} for a in env.possible_agents}  # fmt: skip
    runs = {a: 0 for a in env.possible_agents}
    actions = {a: learners[a].act(int(observations[a]), eps[a]) for a in env.agents}
    step = 0
    while env.agents:
        next_obs, rewards, terminations, truncations, infos = env.step(actions)
        step += 1
        next_actions = {}
        for agent in next_obs:
            learner, s, a = learners[agent], int(observations[agent]), actions[agent]
            s2, done = int(next_obs[agent]), terminations[agent]
            a2 = learner.act(s2, eps[agent])
            if learns[agent]:
                learner.update(s, a, rewards[agent], s2, done, a2)
            st, info = stats[agent], infos[agent]
            st["steps"] += 1
            st["cumulative_reward"] += rewards[agent]
            runs[agent] = runs[agent] + 1 if info["sees_target"] else 0
            st["seen_steps"] += info["sees_target"]
            st["seen_close_steps"] += info["sees_target_close"]
            st["longest_seen_run"] = max(st["longest_seen_run"], runs[agent])
            st["captures"] += info["captures"]
            if info["captures"] and math.isnan(st["steps_to_first_capture"]):
                st["steps_to_first_capture"] = step
            next_actions[agent] = a2
        observations = next_obs
        actions = {a: next_actions[a] for a in env.agents}
    captured = env.captured
    return [
        {"agent": a, "role": role[a], "learning": learns[a], **stats[a], "prey_captured": captured}
        for a in env.possible_agents
    ]


def evaluate_chase(
    tables: dict, scenario, episodes: int, steps: int, seed: int = 0, env_options: dict | None = None, policy: str = "learned"
):
    """Greedy evaluation of predator-prey tables (``policy="learned"``), or of uniformly
    random predators (``policy="random"``) against the same prey (a learning prey acts on its
    table if one is given, else at random); one row per episode and agent."""
    import pandas as pd

    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.learning import QLearningAgent, QTable
    from marl_robobo.training import epoch_seed

    env = parallel_env(scenario=scenario, max_steps=steps, **(env_options or {}))
    learners = {}
    labels = [a.name for a in env.task.actions]
    for agent in env.possible_agents:
        task, states = env.agent_table_labels(agent)
        table = tables.get(agent)
        if table is None and policy == "learned":
            raise KeyError(f"no table for agent {agent!r}; tables are given for {sorted(tables)}")
        if table is None or (policy == "random" and agent.startswith("predator")):
            table = QTable(task, states, labels)
        table.check_fits(task, states, labels)
        learners[agent] = QLearningAgent(table)
    random_sides = {"predator"} if policy == "random" else set()
    random_sides |= {"prey"} if any(a.startswith("prey") and a not in tables for a in env.possible_agents) else set()
    rows = []
    for episode in range(episodes):
        for k, learner in enumerate(learners.values()):
            learner.rng = np.random.default_rng(epoch_seed(seed, episode, 10 + k))
        for row in run_chase_epoch(env, learners, 0.0, epoch_seed(seed, episode, 3), set(), frozenset(random_sides)):
            rows.append({"task": "predator_prey", "scenario": env.scenario.name, "policy": policy, "seed": seed,
                         "episode": episode, **row})  # fmt: skip
    return pd.DataFrame(rows)


def render_chase(
    tables: dict, scenario, steps: int, seed: int = 0, size: int = 360, env_options: dict | None = None,
    progress: bool = False,
) -> list[np.ndarray]:  # fmt: skip
    """RGB frames of one predator-prey episode: agents with a table act greedily on it, the
    others uniformly at random."""
    from tqdm import tqdm

    from marl_robobo.envs.predator_prey_v0 import parallel_env
    from marl_robobo.learning import greedy_action

    env = parallel_env(scenario=scenario, max_steps=steps, render_mode="rgb_array", render_size=size, **(env_options or {}))
    rng = np.random.default_rng(seed)
    observations, _ = env.reset(seed=seed)
    frames = [env.render()]
    for _ in tqdm(range(steps), desc="render predator_prey", unit="step", leave=False, disable=not progress):
        if not env.agents:
            break
        actions = {
            a: greedy_action(tables[a].values[int(observations[a])], rng) if a in tables else int(rng.integers(len(env.task.actions)))
            for a in env.agents
        }
        observations, *_ = env.step(actions)
        frames.append(env.render())
    return frames
