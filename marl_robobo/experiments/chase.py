"""One epoch of predator-prey with a Q-table per learning agent, its per-agent metrics, and
who learns in an epoch of a co-training schedule."""

from __future__ import annotations

import math

import numpy as np


def learning_sides(protocol, epoch: int) -> set[str]:
    """The roles whose agents learn in an epoch of a co-training schedule."""
    co = protocol.cotraining
    if co.schedule == "simultaneous":
        return {"predator", "prey"}
    first, second = co.first, "prey" if co.first == "predator" else "predator"
    return {first if (epoch // co.period) % 2 == 0 else second}


def run_chase_epoch(
    env, learners: dict, epsilon: float, seed: int, learning_sides: set[str], random_sides: frozenset[str] = frozenset(),
    drivers: dict | None = None,
) -> list[dict]:  # fmt: skip
    """Run one episode of the parallel env; the agents of ``learning_sides`` learn with
    ``epsilon``, the others act greedily on frozen tables, or uniformly at random if their
    role is in ``random_sides`` (a random baseline), or by a policy of ``drivers`` (agent:
    a policy with ``act(state, info, rng)``, such as the Braitenberg baseline). Returns one
    metrics row per agent."""
    drivers = drivers or {}
    observations, infos = env.reset(seed=seed)
    for learner in learners.values():
        learner.begin_episode()
    role = {a: a.split("_")[0] for a in env.possible_agents}
    learns = {a: role[a] in learning_sides for a in env.possible_agents}
    eps = {a: epsilon if learns[a] else 1.0 if role[a] in random_sides else 0.0 for a in env.possible_agents}
    stats = {a: {"cumulative_reward": 0.0, "seen_steps": 0, "seen_close_steps": 0, "longest_seen_run": 0,
                 "captures": 0, "steps_to_first_capture": math.nan, "steps": 0} for a in env.possible_agents}  # fmt: skip
    runs = {a: 0 for a in env.possible_agents}
    rngs = {a: np.random.default_rng([seed, k]) for k, a in enumerate(drivers)}

    def act(agent: str, state: int) -> int:
        if agent in drivers:
            return drivers[agent].act(state, infos[agent], rngs[agent])
        return learners[agent].act(state, eps[agent])

    actions = {a: act(a, int(observations[a])) for a in env.agents}
    step = 0
    while env.agents:
        next_obs, rewards, terminations, truncations, infos = env.step(actions)
        step += 1
        next_actions = {}
        for agent in next_obs:
            learner, s, a = learners[agent], int(observations[agent]), actions[agent]
            s2, done = int(next_obs[agent]), terminations[agent]
            a2 = act(agent, s2)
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
    drawn = {f"reality.{key}": value for key, value in env.drawn_reality.items()}
    return [
        {"agent": a, "role": role[a], "learning": learns[a], **stats[a], "prey_captured": captured, "prey_total": len(env.prey), **drawn}
        for a in env.possible_agents
    ]
