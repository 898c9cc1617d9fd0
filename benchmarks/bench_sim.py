"""Robot-steps per second of the simulator with full sensing, one robot and several.

A robot-step is one control step of one robot: its wheel commands held for the control step
through every physics substep, then its eight IR readings, its camera frame rendered, and
OpenCV blob detection on that frame. Run: ``python benchmarks/bench_sim.py``.

With ``--profiles nominal robobo_hardware`` it measures the world under each reality profile,
their repeats interleaved (the machine is shared: a slow spell then hits both alike), and
prints each profile's best rate as a share of the first's best (a slow spell of the shared
machine moves a median more than a best). With ``--alone robobo_hardware`` it
measures nominal, the profile, and each of the profile's perturbations alone (one field set as
the profile sets it, every other nominal): what each costs, and so how near the nominal rate
the profile could come were every other perturbation free.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.reality import NOMINAL, RealityProfile, load_reality, with_values
from marl_robobo.sim.scenario import RobotSpec

PARTS = ("physics", "ir", "camera", "vision")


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


def alone(profile: RealityProfile) -> dict[str, RealityProfile]:
    """Nominal, the profile, and one profile per field the profile sets: that field alone."""
    nominal = NOMINAL.values()
    changed = {key: value for key, value in profile.values().items() if value != nominal[key]}
    return {"nominal": NOMINAL, profile.name: profile, **{key: with_values(NOMINAL, {key: value}) for key, value in changed.items()}}


def measure(profiles: dict[str, RealityProfile], n: int, steps: int, repeats: int, detector: BlobDetector) -> dict:
    """Each profile's rates (robot-steps per second, one per repeat) and time per part (s)."""
    worlds, parts, rates = {}, {}, {}
    for label, profile in profiles.items():
        worlds[label] = World(scenario_with(n), seed=0, reality=profile)
        worlds[label].reset()
        parts[label] = dict.fromkeys(PARTS, 0.0)
        rates[label] = []
        timed_steps(worlds[label], 50, detector, np.random.default_rng(0), dict(parts[label]))  # compile, warm caches
    rngs = {label: np.random.default_rng(0) for label in profiles}
    # The machine is shared: report the best of several repeats, and their median.
    for _ in range(repeats):
        for label in profiles:
            elapsed = timed_steps(worlds[label], steps, detector, rngs[label], parts[label])
            rates[label].append(steps * n / elapsed)
    return {label: (rates[label], parts[label]) for label in profiles}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--colours", nargs="+", default=["green"], help="blob colours detected in every frame")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--profiles", nargs="+", default=["nominal"], help="reality profiles to measure, interleaved")
    group.add_argument("--alone", metavar="PROFILE", help="nominal, this profile, and each of its perturbations alone")
    args = parser.parse_args()
    if args.steps < 1 or args.repeats < 1 or min(args.robots) < 1:
        parser.error("--steps, --repeats and --robots must be at least 1")
    if args.alone:
        profile = load_reality(args.alone)
        profiles = alone(profile)
        if len(profiles) < 3:  # nothing beyond nominal and the profile itself
            parser.error(f"--alone: {args.alone} perturbs nothing")
    else:
        profiles = {name: load_reality(name) for name in args.profiles}
    detector = BlobDetector(tuple(args.colours))
    width = max(16, *map(len, profiles))
    print(f"foraging arena, blob colours: {', '.join(args.colours)}; {args.repeats} x {args.steps} control steps per row")
    print(f"{'profile':>{width}} {'robots':>6} {'best steps/s':>14} {'median':>14} {'us/robot-step':>14} {'of first':>9}"
          f" {'us added':>9}   where the time goes (share)")  # fmt: skip
    for n in args.robots:
        results = measure(profiles, n, args.steps, args.repeats, detector)
        first = max(results[next(iter(profiles))][0])
        for label, (rates, parts) in results.items():
            total = sum(parts.values())
            shares = ", ".join(f"{k} {v / total:.0%}" for k, v in parts.items())
            best, median = max(rates), float(np.median(rates))
            added = 1e6 / best - 1e6 / first  # time per robot-step beyond the first profile's, at their best
            print(f"{label:>{width}} {n:>6} {best:>14,.0f} {median:>14,.0f} {1e6 / best:>14.1f} {best / first:>9.0%}"
                  f" {added:>9.1f}   {shares}")  # fmt: skip


if __name__ == "__main__":
    main()
