"""The paper's tasks as plain code: state tables, action tables, rewards and metrics.

Nothing here imports an RL API; the Gymnasium and PettingZoo environments are thin adapters
over these pieces and the simulator.
"""
