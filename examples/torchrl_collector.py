"""A TorchRL collector on predator-prey with a learning prey: PettingZooWrapper (with the
global state for a centralised critic), one small policy network per role, frames collected
in batches as a MAPPO or QMIX trainer would take them.

Run: ``python examples/torchrl_collector.py --frames 2000``. It prints what was collected:
the batch layout, the state's width and the predator's captures.
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.collectors import Collector
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.modules import OneHotCategorical, ProbabilisticActor

from marl_robobo.envs import predator_prey_v0


def make_env(seed: int):
    env = predator_prey_v0.parallel_env(scenario="predator_prey_learning", observation="normalized", max_cycles=200)
    wrapped = PettingZooWrapper(env=env, return_state=True, categorical_actions=False)
    wrapped.set_seed(seed)
    return wrapped


def policy_for(env, group: str):
    """A two-layer network from the group's observation to its action's logits, sampled."""
    n_obs = env.observation_spec[group, "observation"].shape[-1]
    n_actions = env.full_action_spec[group, "action"].shape[-1]
    net = nn.Sequential(nn.Linear(n_obs, 64), nn.Tanh(), nn.Linear(64, n_actions))
    logits = TensorDictModule(net, in_keys=[(group, "observation")], out_keys=[(group, "logits")])
    return ProbabilisticActor(logits, in_keys={"logits": (group, "logits")}, out_keys=[(group, "action")],
                              distribution_class=OneHotCategorical, spec=env.full_action_spec[group, "action"])  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--batch", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.manual_seed(args.seed)
    env = make_env(args.seed)
    policy = TensorDictSequential(*(policy_for(env, group) for group in env.group_map))
    collector = Collector(lambda: make_env(args.seed), policy, frames_per_batch=args.batch, total_frames=args.frames)
    frames = captures = 0
    for batch in collector:
        frames += batch.numel()
        captures += int(batch["next", "predator", "info", "captures"].sum())
        # a trainer would update the policies here from batch (the state is batch["state"])
    collector.shutdown()
    print(f"collected {frames} frames in batches of {args.batch}; groups {sorted(env.group_map)}; "
          f"state width {batch['state'].shape[-1]}; predator captures {captures}")


if __name__ == "__main__":
    main()
