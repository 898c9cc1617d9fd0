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
import time
from pathlib import Path

import numpy as np

from marl_robobo.experiments.evaluation import evaluate
from marl_robobo.experiments.policies import TablePolicy
from marl_robobo.learning import QTable
from marl_robobo.robot.controller import TableController
from marl_robobo.robot.deploy import Deployment, Limits, StaleData
from marl_robobo.robot.fake import FakeRobobo, Faults, free_robot_id
from marl_robobo.robot.real import RealRobobo, RobotLinkError


def deployed(table: QTable, scenario: str, profile: str, steps: int, speed: float, seed: int, faults=Faults()):
    robot_id = free_robot_id()
    with FakeRobobo(scenario, profile, robot_id=robot_id, speed=speed, seed=seed, faults=faults) as fake:
        response = fake.world.scenario.ir.response
        robot = RealRobobo("127.0.0.1", robot_id, timeout=10.0, camera=False).connect()
        run = Deployment(TableController(table, response=response, seed=seed), robot, limits=Limits(clock=speed, reconnects=0))
        try:
            run.run(steps)
        except (RobotLinkError, StaleData):
            pass
        finally:
            robot.close()
        time.sleep(0.5)
        return run, fake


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
    latencies = []
    for scenario in args.maps:
        run, fake = deployed(table, scenario, args.profile, args.steps, args.speed, 0)
        env = evaluate(TablePolicy(table), "obstacle_avoidance", scenario, args.env_episodes, args.steps, 1000,
                       {**table.metadata.get("env", {}), "reality": args.profile})  # fmt: skip
        latencies += run.latencies
        summary = run.summary
        print(f"{scenario:>14} {run.steps:>6} {1000 * fake.crashes / max(run.steps, 1):>22.2f} "
              f"{env.crashes_per_1000_steps.mean():>17.2f} {summary['latency_ms_p50']:>15.2f} {summary['latency_ms_p99']:>8.2f}"
              f"   {summary['stopped_by']}")  # fmt: skip
    ms = np.array(latencies) * 1000
    print(f"control loop latency over {len(ms)} steps: p50 {np.percentile(ms, 50):.2f} ms, p90 {np.percentile(ms, 90):.2f} ms, "
          f"p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms")  # fmt: skip
    stops = []
    for seed in range(3):
        _, fake = deployed(table, args.maps[0], args.profile, 10_000, 1.0, seed, Faults(drop_after=2.0))
        stops.append(fake.stopped_at - fake.dropped_at if fake.stopped_at and fake.dropped_at else np.nan)
    print("link dropped at 2 s (real time): wheels still after " + ", ".join(f"{s * 1000:.0f} ms" for s in stops)
          + " (the last timed move is two control periods, 400 ms)")


if __name__ == "__main__":
    main()
