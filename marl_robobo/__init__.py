"""marl_robobo: learning Robobo behaviours in simulation and carrying them to real robots."""

__version__ = "0.1.0"
