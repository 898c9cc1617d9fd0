"""A table deployed on the fake Robobo against the same table in the environment.

For each map, the table runs ``--steps`` control steps through the whole robot path (the fake
Robobo serving the robot's protocol from a world under ``--profile``, robobopy, the adapter,
the deploy loop with its limits) and the same number of steps in the environment under the
same profile. It prints crashes per 1000 steps of both, the control loop's latency (from
reading the data to the command sent) and, on a link dropped on purpose, the time from the
drop to the wheels standing still. Run: ``python benchmarks/bench_deploy.py RUN_OR_TABLE``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from marl_robobo.experiments.evaluation import evaluate
from marl_robobo.experiments.policies import TablePolicy
from marl_robobo.learning import QTable
from marl_robobo.robot.deploy import Limits, deploy
from marl_robobo.robot.fake import Faults


def deployed(table: QTable, scenario: str, profile: str, steps: int, speed: float, seed: int, faults=Faults()) -> dict:
    return deploy(table, f"sim:{scenario}", steps, profile=profile, speed=speed, seed=seed, faults=faults,
                  limits=Limits(clock=speed, reconnects=0))  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", type=Path, help="a q_table.json or a run folder")
    parser.add_argument("--maps", nargs="+", default=["oa_walls", "oa_obstacles", "oa_maze", "oa_rooms"])
    parser.add_argument("--profile", default="robobo_hardware")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--speed", type=float, default=5.0, help="the fake robot's simulated seconds per wall second")
    parser.add_argument("--env-episodes", type=int, default=5, help="episodes of --steps in the environment")
    args = parser.parse_args()
    path = args.table / "q_table.json" if args.table.is_dir() else args.table
    table = QTable.load(path)
    print(f"{path}: {args.steps} steps per map under {args.profile}; the fake robot at {args.speed:g}x real time")
    print(f"{'map':>14} {'steps':>6} {'deployed crashes/1000':>22} {'env crashes/1000':>17} {'latency p50 ms':>15} {'p99 ms':>8}"
          "   stopped by")  # fmt: skip
    for scenario in args.maps:
        summary = deployed(table, scenario, args.profile, args.steps, args.speed, 0)
        env = evaluate(TablePolicy(table), "obstacle_avoidance", scenario, args.env_episodes, args.steps, 1000,
                       {**table.metadata.get("env", {}), "reality": args.profile})  # fmt: skip
        print(f"{scenario:>14} {summary['steps']:>6} {summary['crashes_per_1000_steps']:>22.2f} "
              f"{env.crashes_per_1000_steps.mean():>17.2f} {summary['latency_ms_p50']:>15.2f} {summary['latency_ms_p99']:>8.2f}"
              f"   {summary['stopped_by']}")  # fmt: skip
    stops = [deployed(table, args.maps[0], args.profile, 10_000, 1.0, seed, Faults(drop_after=2.0)).get("link_lost_to_wheels_still_s",
                      np.nan) for seed in range(3)]  # fmt: skip
    print("link dropped at 2 s (real time): wheels still after " + ", ".join(f"{s * 1000:.0f} ms" for s in stops)
          + " (the last timed move is two control periods, 400 ms)")


if __name__ == "__main__":
    main()
