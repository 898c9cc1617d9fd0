"""One epoch of a single-robot task with a learning agent: act, learn, and count."""

from __future__ import annotations

from marl_robobo.envs.single_agent import RoboboTaskEnv
from marl_robobo.learning import QLearningAgent
from marl_robobo.tasks.metrics import EpochMetrics


def run_epoch(env: RoboboTaskEnv, agent: QLearningAgent, epsilon: float, seed: int, learn: bool = True) -> EpochMetrics:
    """One epoch (an episode of up to the env's max_steps): act, learn, and count."""
    metrics = EpochMetrics()
    state, info = env.reset(seed=seed)
    agent.begin_episode()
    metrics.start(env.drawn_reality)
    action = agent.act(state, epsilon)
    while True:
        next_state, reward, terminated, truncated, info = env.step(action)
        next_action = agent.act(next_state, epsilon)
        if learn:
            agent.update(state, action, reward, next_state, terminated, next_action)
        metrics.add(reward, info, env.coverage.share)
        if terminated or truncated:
            return metrics
        state, action = next_state, next_action
