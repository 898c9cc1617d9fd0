"""What JPEG does to the blob states, at the simulator's frame size and at a phone's.

A reality profile's ``jpeg_quality`` compresses the simulator's rendered frame (64 x 48 by
default). A real Robobo's phone compresses its own, far larger frames (480 x 640 on hardware),
and the controller finds blobs in those. JPEG works on 8 x 8 blocks, with colour kept at half
the resolution, so the same quality disturbs a small frame's blobs far more. This script
renders views of the foraging arena with food in sight, at the scenario's frame size and at
``--scale`` times it, compresses each at every ``--qualities`` value and prints how often the
blob state changes (seen or not, left, centre or right, near or far: what the foraging and
predator-prey states read), and how far the blob's centroid and area move. The renderings are
flat-shaded: a real frame's texture gives JPEG more to disturb.
Run: ``python benchmarks/bench_jpeg.py``.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.reality import jpeg_round_trip
from marl_robobo.tasks.perception import BlobStates


def blob_state(blob, states: BlobStates):
    return None if blob is None else (states.side(blob), states.close(blob))


def views(world: World, n: int, rng: np.random.Generator):
    """``n`` robot poses, each facing a food item from 0.15 to 1.5 m, up to 0.6 rad off."""
    arena = world.scenario.arena
    while n:
        fx, fy = world.food_positions[rng.integers(len(world.food_positions))]
        distance, off, bearing = rng.uniform(0.15, 1.5), rng.uniform(-0.6, 0.6), rng.uniform(-math.pi, math.pi)
        x, y = fx + distance * math.cos(bearing), fy + distance * math.sin(bearing)
        if 0.1 < x < arena.width - 0.1 and 0.1 < y < arena.length - 0.1:
            n -= 1
            yield np.array([[x, y, bearing + math.pi + off]])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=400, help="views with the food in the small frame")
    parser.add_argument("--qualities", type=int, nargs="+", default=[95, 60, 40, 30])
    parser.add_argument("--scale", type=int, default=10, help="the large frame's size, times the scenario's")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if args.scale < 2 or args.views < 1:
        parser.error("--scale must be at least 2 and --views at least 1")
    scenario = load_scenario("foraging")
    world = World(scenario, seed=args.seed)
    world.reset()
    spec = scenario.camera
    large = world.camera.resized(spec.width * args.scale, spec.height * args.scale)
    cameras = {spec.width: world.camera, large.spec.width: large}
    detector, states = BlobDetector((scenario.food.colour,)), BlobStates()
    changed = {(w, q): 0 for w in cameras for q in args.qualities}
    moved = {(w, q): [] for w in cameras for q in args.qualities}
    grown = {(w, q): [] for w in cameras for q in args.qualities}
    seen = 0
    for pose in views(world, 20 * args.views, np.random.default_rng(args.seed)):
        world.scene.place_robots(pose)
        frames = {w: camera.render(pose, world.scene)[0] for w, camera in cameras.items()}
        if detector.detect(frames[spec.width])[scenario.food.colour] is None:
            continue
        for width, frame in frames.items():
            blob = detector.detect(frame)[scenario.food.colour]
            for q in args.qualities:
                after = detector.detect(jpeg_round_trip(frame, q))[scenario.food.colour]
                changed[width, q] += blob_state(after, states) != blob_state(blob, states)
                if blob is not None and after is not None:
                    moved[width, q].append(abs(after.x - blob.x))
                    grown[width, q].append(abs(after.area / blob.area - 1.0))
        seen += 1
        if seen == args.views:
            break
    print(f"{seen} views of the foraging arena with food in sight (seed {args.seed}), flat-shaded")
    print(f"{'frame':>10} {'quality':>7} {'state changed':>14} {'centroid moved (share of width)':>34} {'area changed':>22}")
    print(f"{'':>10} {'':>7} {'':>14} {'median':>16} {'95th pct':>17} {'median':>11} {'95th pct':>10}")
    for width, camera in cameras.items():
        for q in args.qualities:
            dx, da = moved[width, q], grown[width, q]
            print(f"{f'{width} x {camera.spec.height}':>10} {q:>7} {changed[width, q] / seen:>14.1%} {np.median(dx):>16.4f} "
                  f"{np.percentile(dx, 95):>17.4f} {np.median(da):>11.1%} {np.percentile(da, 95):>10.1%}")  # fmt: skip


if __name__ == "__main__":
    main()
