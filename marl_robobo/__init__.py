"""marl_robobo: learning Robobo behaviours in simulation and carrying them to real robots."""

import gymnasium as _gym

__version__ = "0.1.0"

for _name, _entry in (
    ("marl_robobo/ObstacleAvoidance-v0", "marl_robobo.envs.single_agent:ObstacleAvoidanceEnv"),
    ("marl_robobo/Foraging-v0", "marl_robobo.envs.single_agent:ForagingEnv"),
):
    if _name not in _gym.registry:
        _gym.register(id=_name, entry_point=_entry)
