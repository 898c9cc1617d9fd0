"""Gymnasium and PettingZoo environments over the simulator.

Importing :mod:`marl_robobo` registers ``marl_robobo/ObstacleAvoidance-v0`` and
``marl_robobo/Foraging-v0`` with Gymnasium.
"""

from marl_robobo.envs import predator_prey_v0
from marl_robobo.envs.single_agent import ForagingEnv, ObstacleAvoidanceEnv, RoboboTaskEnv

__all__ = ["ForagingEnv", "ObstacleAvoidanceEnv", "RoboboTaskEnv", "predator_prey_v0"]
