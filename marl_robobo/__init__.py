"""marl_robobo: learning Robobo behaviours in simulation and carrying them to real robots."""

import gymnasium as _gym

__version__ = "0.1.0"

# Gymnasium's TimeLimit owns truncation of the registered ids (``max_episode_steps``, an epoch
# of the paper by default); the environment keeps no limit of its own there.
for _name, _entry in (
    ("marl_robobo/ObstacleAvoidance-v0", "marl_robobo.envs.single_agent:ObstacleAvoidanceEnv"),
    ("marl_robobo/Foraging-v0", "marl_robobo.envs.single_agent:ForagingEnv"),
):
    if _name not in _gym.registry:
        _gym.register(id=_name, entry_point=_entry, max_episode_steps=1000, kwargs={"max_steps": None})
