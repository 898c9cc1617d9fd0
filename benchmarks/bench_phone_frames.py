"""What a phone's own frames do to the blob states, as they come and matched to the camera.

A table learns its blob states (seen or not, left, centre or right, near or far) on the
simulated camera's frames: 64 x 48 at a 60 degree horizontal field of view by default. A
Robobo's phone sends 480 x 640 portrait frames, at a field of view nobody documents (60 or 80
degrees in public models). This script renders views of the foraging arena with food in the
simulated frame, and the same views through a portrait phone camera at each ``--fovs`` value
(a true pinhole, :class:`~marl_robobo.sim.camera.PhoneCamera`, looking down as the simulated
camera does: 10 degrees in the foraging arena), and prints how often the blob state differs
from the simulated frame's: for the phone frame as it comes, matched to the camera
(:func:`~marl_robobo.sim.camera.match_camera`) as though the phone saw 60 degrees, matched with
its true field of view but cut and scaled only (the phone's keystone left in), and matched;
then what matching costs.
A second table adds pixel noise (each ``--noise`` std per simulated pixel; by default
``robobo_hardware``'s 3, and 10 and 25 for noisier phones) to the simulated frame and, scaled
as the fake robot scales it (that many times stronger as a simulated pixel spans phone pixels
across), to the phone's, and counts how often the state then differs from the clean simulated
frame's: on the noisy simulated frame, and on the noisy phone frame matched by averaging
(``INTER_AREA``, as ``match_camera`` does) or by sampling (``INTER_LINEAR``). A third table
tilts the phone otherwise than the camera (each ``--tilt-offsets`` value, degrees further
down: a phone set by eye, or robobo_hardware's 2) and counts how often the state differs when
its frames are matched as though it looked as the camera does, and with its own tilt
(``deploy --camera-tilt``, as ``measure-fov --height`` measures it). The renderings are
flat-shaded.
Run: ``python benchmarks/bench_phone_frames.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import cv2
import numpy as np
from bench_jpeg import blob_state, views

from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.camera import Camera, PhoneCamera, match_camera
from marl_robobo.sim.reality import NoiseBank, load_reality
from marl_robobo.tasks.perception import BlobStates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=400, help="views with the food in the simulated frame")
    parser.add_argument("--fovs", type=float, nargs="+", default=[60.0, 70.0, 80.0], help="the phone's horizontal field of view, degrees")
    parser.add_argument("--size", type=int, nargs=2, default=[480, 640], metavar=("WIDTH", "HEIGHT"), help="the phone's frames")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, nargs="+", default=[load_reality("robobo_hardware").camera.pixel_noise, 10.0, 25.0],
                        help="pixel noise stds per simulated pixel (0..255 scale)")  # fmt: skip
    parser.add_argument("--tilt-offsets", type=float, nargs="+", default=[-10.0, -2.0, 2.0, 10.0],
                        help="degrees the phone looks further down than the camera")  # fmt: skip
    args = parser.parse_args()
    if args.views < 1 or min(args.size) < 1:
        parser.error("--views and --size must be at least 1")
    if min(args.noise) <= 0:
        parser.error("--noise must be positive")
    scenario = load_scenario("foraging")
    world = World(scenario, seed=args.seed)
    world.reset()
    spec, colour = world.camera.spec, scenario.food.colour
    if min(args.fovs) < spec.fov_deg:
        parser.error(f"--fovs: a phone narrower than the simulated camera's {spec.fov_deg:g} degrees cannot show its view")
    width, height = args.size
    phones = {fov: PhoneCamera(world.camera, width, height, fov) for fov in args.fovs}
    detector, states = BlobDetector((colour,)), BlobStates()
    level = dataclasses.replace(spec, tilt_deg=0.0)  # matching that leaves the phone's keystone in
    ways = ("as it comes", f"matched as {spec.fov_deg:g} deg", "keystone kept", "matched")
    differ = {(fov, way): 0 for fov in phones for way in ways}
    cost = {fov: 0.0 for fov in phones}
    noise_rng = np.random.default_rng(args.seed + 1)
    simulated_noise = {std: NoiseBank(std, noise_rng) for std in args.noise}
    phone_noise = {(std, fov): NoiseBank(std * phone.focal / world.camera.focal, noise_rng) for std in args.noise for fov, phone in phones.items()}
    noisy_ways = ("simulated", "phone, averaged", "phone, sampled")
    noisy_differ = {(std, fov, way): 0 for std in args.noise for fov in phones for way in noisy_ways}
    tilted = {(offset, fov): PhoneCamera(Camera(dataclasses.replace(spec, tilt_deg=spec.tilt_deg + offset), world.camera.floor_colour),
                                         width, height, fov) for offset in args.tilt_offsets for fov in args.fovs}  # fmt: skip
    tilted_ways = ("matched as the camera's tilt", "matched with its own")
    tilted_differ = {(offset, fov, way): 0 for offset, fov in tilted for way in tilted_ways}
    seen = 0
    for pose in views(world, 20 * args.views, np.random.default_rng(args.seed)):
        world.scene.place_robots(pose)
        simulated_frame = world.camera.render(pose, world.scene)[0]
        simulated = blob_state(detector.detect(simulated_frame)[colour], states)
        if simulated is None:
            continue
        noisy_simulated = {std: blob_state(detector.detect(bank.add(simulated_frame))[colour], states) != simulated
                           for std, bank in simulated_noise.items()}  # fmt: skip
        for fov, phone in phones.items():
            frame = phone.render(pose, world.scene)[0]
            start = time.perf_counter()
            matched = match_camera(frame, spec, fov)
            cost[fov] += time.perf_counter() - start
            for way, shown in zip(ways, (frame, match_camera(frame, spec), match_camera(frame, level, fov), matched)):
                differ[fov, way] += blob_state(detector.detect(shown)[colour], states) != simulated
            for std in args.noise:
                noisy = phone_noise[std, fov].add(frame)
                noisy_differ[std, fov, "simulated"] += noisy_simulated[std]
                averaged, sampled = (match_camera(noisy, spec, fov, interpolation) for interpolation in (cv2.INTER_AREA, cv2.INTER_LINEAR))
                for way, shown in zip(noisy_ways[1:], (averaged, sampled)):
                    noisy_differ[std, fov, way] += blob_state(detector.detect(shown)[colour], states) != simulated
        for (offset, fov), phone in tilted.items():
            frame = phone.render(pose, world.scene)[0]
            for way, tilt in zip(tilted_ways, (None, spec.tilt_deg + offset)):
                shown = match_camera(frame, spec, fov, tilt_deg=tilt)
                tilted_differ[offset, fov, way] += blob_state(detector.detect(shown)[colour], states) != simulated
        seen += 1
        if seen == args.views:
            break
    print(f"{seen} views of the foraging arena with food in the simulated {spec.width} x {spec.height} frame at "
          f"{spec.fov_deg:g} deg, looking down {spec.tilt_deg:g} deg (seed {args.seed}), flat-shaded; "
          f"phone frames {width} x {height}, true pinhole")  # fmt: skip
    print(f"{'phone fov':>9}  " + "  ".join(f"{'state differs, ' + way:>34}" for way in ways) + f"  {'matching, us':>12}")
    for fov in phones:
        print(f"{fov:>9g}  " + "  ".join(f"{differ[fov, way] / seen:>34.1%}" for way in ways) + f"  {1e6 * cost[fov] / seen:>12.0f}")
    print("with pixel noise (std per simulated pixel, scaled per phone pixel), the state differs from the clean simulated frame's:")
    print(f"{'noise':>5} {'phone fov':>9}  " + "  ".join(f"{'noisy, ' + way:>24}" for way in noisy_ways))
    for std in args.noise:
        for fov in phones:
            print(f"{std:>5g} {fov:>9g}  " + "  ".join(f"{noisy_differ[std, fov, way] / seen:>24.1%}" for way in noisy_ways))
    print(f"a phone looking further down than the camera's {spec.tilt_deg:g} degrees, the state differs from the simulated frame's:")
    print(f"{'further down':>12} {'phone fov':>9}  " + "  ".join(f"{way:>30}" for way in tilted_ways))
    for offset, fov in tilted:
        print(f"{offset:>12g} {fov:>9g}  " + "  ".join(f"{tilted_differ[offset, fov, way] / seen:>30.1%}" for way in tilted_ways))


if __name__ == "__main__":
    main()
