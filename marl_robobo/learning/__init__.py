"""Tabular learning: Q-tables with labelled axes, Q-learning and SARSA, exploration schedules."""

from marl_robobo.learning.agents import QLearningAgent, SarsaAgent, greedy_action
from marl_robobo.learning.qtable import QTable, QTableMismatch
from marl_robobo.learning.schedules import ConstantEpsilon, ExponentialEpsilon, LinearEpsilon

__all__ = [
    "ConstantEpsilon", "ExponentialEpsilon", "LinearEpsilon", "QLearningAgent", "QTable", "QTableMismatch",
    "SarsaAgent", "greedy_action",
]  # fmt: skip
