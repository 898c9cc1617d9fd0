"""Tabular learning: Q-tables with labelled axes, Q-learning and SARSA, exploration schedules."""

from marl_robobo.learning.agents import (
    QLearningAgent, SarsaAgent, allowed_actions, check_epsilon, epsilon_greedy_action, greedy_action, hold_masked_below,
    random_action,
)  # fmt: skip
from marl_robobo.learning.qtable import QTable, QTableMismatch
from marl_robobo.learning.schedules import ConstantEpsilon, ExponentialEpsilon, LinearEpsilon

__all__ = [
    "ConstantEpsilon", "ExponentialEpsilon", "LinearEpsilon", "QLearningAgent", "QTable", "QTableMismatch",
    "SarsaAgent", "allowed_actions", "check_epsilon", "epsilon_greedy_action", "greedy_action", "hold_masked_below",
    "random_action",
]  # fmt: skip
