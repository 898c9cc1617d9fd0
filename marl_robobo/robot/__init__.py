"""The robot-facing side: the interface simulated and real Robobos share."""

from marl_robobo.robot.interface import IRobobo
from marl_robobo.robot.simulated import SimRobobo

__all__ = ["IRobobo", "SimRobobo"]
