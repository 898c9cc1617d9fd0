"""A table deployed on the fake Robobo against the same table in the environment.

For each map, the table runs ``--steps`` control steps through the whole robot path (the fake
Robobo serving the robot's protocol from a world under ``--profile``, robobopy, the adapter,
the deploy loop with its limits) and the same number of steps in the environment under the
same profile. For an obstacle-avoidance table it prints crashes per 1000 steps of both, the
control loop's latency (from reading the data to the command sent) and, on a link dropped on
purpose, the time from the drop to the wheels standing still. A foraging table runs
``--episodes`` episodes (seeds: food placements) in the foraging arena for each way its frames
can come: the simulated camera's own, a phone's (``--frame-size`` at ``--fov``, a true pinhole
tilted as the profile tilts the camera, given ``--camera-fov`` and ``--camera-tilt``), and a
level phone (the camera's tilt taken off it), taken for tilted as the table's camera and given
its own tilt; it prints the food eaten and the median steps to all of it (an episode that
leaves food counts its whole budget) beside the environment's. A predator's table (a
predator-prey run folder's ``predator_0``) runs ``--episodes`` episodes in ``predator_prey``
against the scripted prey, on the fake robot and in the environment; it prints how many end in
a capture and the median steps to it (an episode without one counts its whole budget; one on
the fake robot ends at its capture, as the environment's does). A co-training run folder's
pair (``predator_0`` and ``prey_0``) runs in ``predator_prey_learning``: in the environment,
and on the fake robot as each side, the other driven by its table inside the fake. Run:
``python benchmarks/bench_deploy.py RUN_OR_TABLE``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from marl_robobo.experiments.evaluation import evaluate, evaluate_chase
from marl_robobo.experiments.measures import episode_measures
from marl_robobo.experiments.policies import TablePolicy
from marl_robobo.learning import QTable
from marl_robobo.robot.deploy import Limits, deploy
from marl_robobo.robot.fake import Faults
from marl_robobo.sim import load_scenario
from marl_robobo.sim.reality import load_reality, with_values


def deployed(table: QTable, scenario: str, profile, steps: int, speed: float, seed: int, faults=Faults(), **options) -> dict:
    return deploy(table, f"sim:{scenario}", steps, profile=profile, speed=speed, seed=seed, faults=faults,
                  limits=Limits(clock=speed, reconnects=0), **options)  # fmt: skip


def foraging(table: QTable, args) -> None:
    """Steps to all food, deployed through each way of sending frames, beside the environment's."""
    profile = load_reality(args.profile)
    camera_tilt = load_scenario("foraging").camera.tilt_deg
    tilt = camera_tilt + profile.camera.tilt_offset_deg  # the fake phone's
    level = with_values(profile, {"camera.tilt_offset_deg": -camera_tilt})
    phone = {"frame_size": tuple(args.frame_size), "camera_fov": args.fov}
    setups = {
        "the simulated camera's frames": (profile, {}),
        f"{args.frame_size[0]}x{args.frame_size[1]} phone at {args.fov:g} deg, {tilt:g} down": (profile, {**phone, "camera_tilt": tilt}),
        "a level phone, taken as tilted as the table's": (level, phone),
        "a level phone, --camera-tilt 0": (level, {**phone, "camera_tilt": 0.0}),
    }
    env = evaluate(TablePolicy(table), "foraging", "foraging", args.episodes, args.steps, 1000,
                   {**table.metadata.get("env", {}), "reality": profile})  # fmt: skip
    env_steps = env.steps_to_all_food.fillna(args.steps)
    print(f"{'frames':>52} {'food eaten':>11} {'steps to all food, median':>26} {'latency p50 ms':>15} {'p99 ms':>8}")
    print(f"{'(the environment, ' + args.profile + ')':>52} {env.food_collected.mean():>11.2f} {env_steps.median():>26.0f}")
    for label, (reality, camera) in setups.items():
        runs = [deployed(table, "foraging", reality, args.steps, args.speed, seed, **camera) for seed in range(args.episodes)]
        eaten = np.mean([r["simulated_food_eaten"] for r in runs])
        steps = np.median([args.steps if r["steps_to_all_food"] is None else r["steps_to_all_food"] for r in runs])
        stops = sorted({r["stopped_by"] for r in runs if r["outcome"] != "finished"})
        print(f"{label:>52} {eaten:>11.2f} {steps:>26.0f} {np.median([r['latency_ms_p50'] for r in runs]):>15.2f} "
              f"{max(r['latency_ms_p99'] for r in runs):>8.2f}" + (f"   stopped by {', '.join(stops)}" if stops else ""))  # fmt: skip


def chase(tables: dict[str, QTable], args) -> None:
    """Captures and steps to the capture, deployed as each side that has a table (a lone
    predator against the scripted prey; a co-trained pair each against the other's table),
    beside the environment's."""
    scenario = "predator_prey_learning" if "prey_0" in tables else "predator_prey"
    options = {**tables["predator_0"].metadata.get("env", {}), "reality": args.profile}
    env = episode_measures("predator_prey", evaluate_chase(tables, scenario, args.episodes, args.steps, 1000, options), args.steps)
    print(f"{'':>28} {'captures':>9} {'steps to the capture, median':>29} {'latency p50 ms':>15} {'p99 ms':>8}")
    print(f"{'environment':>28} {int(env.capture_rate.sum()):>4} of {len(env):<2} {env.time_to_capture.median():>29.0f}")
    for agent, table in tables.items():
        opponents = {name: other for name, other in tables.items() if name != agent}
        runs = [deployed(table, scenario, args.profile, args.steps, args.speed, seed, agent=agent, opponents=opponents,
                         until_capture=True) for seed in range(args.episodes)]  # fmt: skip
        steps = [args.steps if r["steps_to_capture"] is None else r["steps_to_capture"] for r in runs]
        print(f"{'fake robot as ' + agent:>28} {sum(r['steps_to_capture'] is not None for r in runs):>4} of {len(runs):<2} "
              f"{np.median(steps):>29.0f} {np.median([r['latency_ms_p50'] for r in runs]):>15.2f} "
              f"{max(r['latency_ms_p99'] for r in runs):>8.2f}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("table", type=Path, help="a q_table.json or a run folder")
    parser.add_argument("--maps", nargs="+", default=["oa_walls", "oa_obstacles", "oa_maze", "oa_rooms"])
    parser.add_argument("--profile", default="robobo_hardware")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--speed", type=float, default=5.0, help="the fake robot's simulated seconds per wall second")
    parser.add_argument("--env-episodes", type=int, default=5, help="episodes of --steps in the environment")
    parser.add_argument("--episodes", type=int, default=5, help="foraging: episodes per way of sending frames; the chase: episodes")
    parser.add_argument("--frame-size", type=int, nargs=2, default=[480, 640], metavar=("WIDTH", "HEIGHT"),
                        help="foraging: the phone's frames")  # fmt: skip
    parser.add_argument("--fov", type=float, default=80.0, help="foraging: the phone's horizontal field of view, degrees")
    args = parser.parse_args()
    path = args.table
    if path.is_dir():
        found = [p for p in (path / "q_table.json", path / "q_table_predator_0.json") if p.is_file()]
        if not found:
            parser.error(f"{path}: no q_table.json, nor a predator's q_table_predator_0.json")
        path = found[0]
    table = QTable.load(path)
    if table.task == "predator_prey.predator":
        tables = {"predator_0": table}
        if (path.parent / "q_table_prey_0.json").is_file() and path.name == "q_table_predator_0.json":
            tables["prey_0"] = QTable.load(path.parent / "q_table_prey_0.json")
        against = "each other" if len(tables) > 1 else "the scripted prey"
        print(f"{path.parent if len(tables) > 1 else path}: {args.episodes} episodes of {args.steps} steps against {against} "
              f"under {args.profile}; the fake robot at {args.speed:g}x real time")  # fmt: skip
        chase(tables, args)
        return
    if table.task == "foraging":
        print(f"{path}: {args.episodes} episodes of {args.steps} steps per way of sending frames under {args.profile}; "
              f"the fake robot at {args.speed:g}x real time")  # fmt: skip
        foraging(table, args)
        return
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
