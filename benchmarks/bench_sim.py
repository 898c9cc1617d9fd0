"""Robot-steps per second of the simulator with full sensing, one robot and several.

A robot-step is one control step of one robot: its wheel commands held for the control step
through every physics substep, then its eight IR readings, its camera frame rendered, and
OpenCV blob detection on that frame. Run: ``python benchmarks/bench_sim.py``.

With ``--profiles nominal robobo_hardware`` it measures the world under each reality profile,
their repeats interleaved (the machine is shared: a slow spell then hits both alike), and
prints each profile's rate as a share of the first's.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.reality import load_reality
from marl_robobo.sim.scenario import RobotSpec


def scenario_with(n_robots: int):
    base = load_scenario("foraging")
    robots = tuple(RobotSpec(name=f"robot_{i}", colour="red" if i % 2 else "black") for i in range(n_robots))
    return dataclasses.replace(base, robots=robots)


def timed_steps(world: World, steps: int, detector: BlobDetector, rng: np.random.Generator, parts: dict) -> float:
    commands = rng.integers(-100, 101, size=(steps, len(world.robots), 2)).tolist()
    start = time.perf_counter()
    for k in range(steps):
        t0 = time.perf_counter()
        for i, (left, right) in enumerate(commands[k]):
            world.set_wheels(i, left, right)
        world.step()
        t1 = time.perf_counter()
        world.ir()
        t2 = time.perf_counter()
        frames = world.camera_frames()
        t3 = time.perf_counter()
        for frame in frames:
            detector.detect(frame)
        t4 = time.perf_counter()
        parts["physics"] += t1 - t0
        parts["ir"] += t2 - t1
        parts["camera"] += t3 - t2
        parts["vision"] += t4 - t3
        if world.food_left == 0:
            world.reset()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--colours", nargs="+", default=["green"], help="blob colours detected in every frame")
    parser.add_argument("--profiles", nargs="+", default=["nominal"], help="reality profiles to measure, interleaved")
    args = parser.parse_args()
    detector = BlobDetector(tuple(args.colours))
    print(f"foraging arena, blob colours: {', '.join(args.colours)}; {args.repeats} x {args.steps} control steps per row")
    print(f"{'profile':>16} {'robots':>6} {'best steps/s':>14} {'median':>14} {'us/robot-step':>14} {'of first':>9}"
          "   where the time goes (share)")  # fmt: skip
    for n in args.robots:
        worlds, parts, rates = {}, {}, {}
        for name in args.profiles:
            worlds[name] = World(scenario_with(n), seed=0, reality=load_reality(name))
            worlds[name].reset()
            parts[name] = {k: 0.0 for k in ("physics", "ir", "camera", "vision")}
            rates[name] = []
            timed_steps(worlds[name], 50, detector, np.random.default_rng(0), dict(parts[name]))  # compile, warm caches
        rngs = {name: np.random.default_rng(0) for name in args.profiles}
        # The machine is shared: report the best of several repeats, and their median.
        for _ in range(args.repeats):
            for name in args.profiles:
                elapsed = timed_steps(worlds[name], args.steps, detector, rngs[name], parts[name])
                rates[name].append(args.steps * n / elapsed)
        first = float(np.median(rates[args.profiles[0]]))
        for name in args.profiles:
            total = sum(parts[name].values())
            shares = ", ".join(f"{k} {v / total:.0%}" for k, v in parts[name].items())
            best, median = max(rates[name]), float(np.median(rates[name]))
            print(f"{name:>16} {n:>6} {best:>14,.0f} {median:>14,.0f} {1e6 / best:>14.1f} {median / first:>9.0%}   {shares}")

if __name__ == "__main__":
    main()
