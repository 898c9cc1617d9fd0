"""Reality profiles: each perturbation alone does what its name says, nominal changes nothing,
same seed gives the same draws, and bad profiles are refused with the file and the key."""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from marl_robobo.envs import ForagingEnv, ObstacleAvoidanceEnv
from marl_robobo.sim import IR_NAMES, BlobDetector, ScenarioError, World, load_scenario
from marl_robobo.sim.geometry import IR_SENSORS
from marl_robobo.sim.reality import (
    NOMINAL,
    ActuationReality,
    CameraReality,
    IRReality,
    RealityEpisode,
    RealityProfile,
    RealityRanges,
    builtin_profiles,
    load_reality,
    parse_reality,
)  # fmt: skip
from marl_robobo.sim.sensors import ir_readings, max_reading

FRONT_C = IR_NAMES.index("FrontC")


def profile(**sections) -> RealityProfile:
    records = {"actuation": ActuationReality, "ir": IRReality, "camera": CameraReality}
    return RealityProfile(name="test", **{k: records[k](**v) for k, v in sections.items()})


def lone_robot(make_scenario, reality=NOMINAL, x=0.4, y=1.0, heading=0.0, seed=0):
    sc = make_scenario(robots=f'[[robots]]\nname = "r"\nstart = {{ x = {x}, y = {y}, heading_deg = {heading} }}')
    world = World(sc, seed=seed, reality=reality)
    world.reset()
    return world


def drive(world, left, right, steps):
    world.set_wheels(0, left, right)
    for _ in range(steps):
        world.step()
    return world.poses[0].copy()


# --------------------------------------------------------------------------- nominal


def test_nominal_profile_runs_bit_for_bit_as_the_plain_simulator():
    plain, nominal = World(load_scenario("foraging"), seed=4), World(load_scenario("foraging"), seed=4, reality=load_reality("nominal"))
    plain.reset(), nominal.reset()
    commands = np.random.default_rng(0).integers(-100, 101, size=(300, 2))
    for left, right in commands:
        for world in (plain, nominal):
            world.set_wheels(0, left, right)
            world.step()
        assert np.array_equal(plain.poses, nominal.poses)
        assert np.array_equal(plain.ir().readings, nominal.ir().readings)
    assert np.array_equal(plain.camera_frames(), nominal.camera_frames())
    assert plain.rng.random() == nominal.rng.random()  # nominal drew nothing more


def test_nominal_env_trajectory_is_unchanged():
    runs = []
    for reality in (None, "nominal"):
        env = ObstacleAvoidanceEnv("oa_obstacles", reality=reality)
        env.reset(seed=7)
        runs.append([env.step(k % 6)[0] for k in range(200)] + [tuple(env.world.poses[0])])
    assert runs[0] == runs[1]


def test_builtin_profiles_load_and_only_nominal_is_nominal():
    assert set(builtin_profiles()) >= {"nominal", "robobo_hardware", "stress"}
    assert [load_reality(n).is_nominal for n in ("nominal", "robobo_hardware", "stress")] == [True, False, False]


# --------------------------------------------------------------------------- one channel each

#: A value away from the default for every field of a profile. A field added to a section
#: without one here fails the test below.
LONE_VALUES = {
    "actuation": {"left_gain": 0.8, "right_gain": 0.8, "dead_zone": 15.0, "saturation": 50.0, "force_std": 1.0,
                  "torque_std": 0.05, "latency": 2 / 30, "period_jitter": 0.04, "blocking_early": 0.1},
    "ir": {"response": "hardware", "gain": 0.5, "gain_spread": 0.2, "offset": 3.0, "offset_spread": 3.0,
           "noise_near": 0.01, "noise_far": 0.05, "noise_abs": 2.0, "band": 15.0, "status_period": 0.4,
           "dead": ("FrontC",), "stuck": ("FrontR",), "dead_probability": 1.0, "integer": True},
    "camera": {"hue_shift": 10.0, "saturation_gain": 0.5, "exposure_gain": 0.7, "blur": 1.0, "pixel_noise": 5.0,
               "jpeg_quality": 50, "frame_delay": 1, "drop_probability": 0.5, "tilt_offset_deg": 5.0},
}  # fmt: skip
RECORDS = {"actuation": ActuationReality, "ir": IRReality, "camera": CameraReality}
#: Fields that say how another works, and change nothing alone: each is tested with it below.
QUALIFIERS = {("ir", "band_scope")}
FIELDS = [(section, f.name) for section, record in RECORDS.items() for f in dataclasses.fields(record)
          if (section, f.name) not in QUALIFIERS]  # fmt: skip
# Slow turns both ways (one under a 15-unit dead zone), a push into the red cylinder (past a
# saturation of 50), a stop and a reverse: the IR readings and the frames change at every step.
SWEEP = [(10, -10), (10, -10), (-20, 20), (-20, 20), (-20, 20), (60, 70), (0, 0), (-60, -60), (25, -25), (25, -25)]


def sweep(make_scenario, reality=NOMINAL):
    """Per step of SWEEP: the pose, the IR readings and the frame the world gives, and the
    readings and frame that the nominal sensing gives at that pose."""
    sc = make_scenario(
        '[[cylinders]]\nx = 1.16\ny = 1.03\nradius = 0.03\ncolour = "red"\n'
        '[[cylinders]]\nx = 1.35\ny = 0.9\nradius = 0.05\ncolour = "green"',
        robots='[[robots]]\nname = "r"\nstart = { x = 1.0, y = 1.0, heading_deg = 0 }',
    )
    world = World(sc, seed=2, reality=reality)
    world.reset()
    seen = []
    for left, right in SWEEP:
        world.set_wheels(0, left, right)
        world.step()
        at_pose = ir_readings(world.poses, world.scene, world.scenario.ir)[0][0], world.camera.render(world.poses, world.scene)[0]
        seen.append((world.poses[0].copy(), world.ir().readings[0].copy(), world.camera_frames()[0].copy(), *at_pose))
    return seen


@pytest.mark.parametrize("section, name", FIELDS, ids=[f"{s}.{n}" for s, n in FIELDS])
def test_each_perturbation_alone_changes_its_own_channel_and_nothing_else(make_scenario, section, name):
    plain = sweep(make_scenario)
    lone = sweep(make_scenario, profile(**{section: {name: LONE_VALUES[section][name]}}))
    same = [[np.array_equal(a, b) for a, b in zip(p[:3], q[:3])] for p, q in zip(plain, lone)]  # pose, IR, frame
    poses, readings, frames = (all(step[k] for step in same) for k in range(3))
    if section == "actuation":
        # The robot moves otherwise, and its readings and frames are the nominal ones of where it is.
        assert not poses
        assert all(np.array_equal(ir, ir_at) and np.array_equal(frame, frame_at) for _, ir, frame, ir_at, frame_at in lone)
    elif section == "ir":
        assert poses and frames and not readings
    else:
        assert poses and readings and not frames


# --------------------------------------------------------------------------- actuation


def test_a_weaker_left_wheel_curves_left_on_equal_commands(make_scenario):
    heading = drive(lone_robot(make_scenario, profile(actuation={"left_gain": 0.8})), 60, 60, 10)[2]
    assert math.degrees(heading) > 5.0  # counter-clockwise: to the left
    assert abs(drive(lone_robot(make_scenario), 60, 60, 10)[2]) < 1e-9


def test_the_dead_zone_stops_a_wheel_and_nothing_else(make_scenario):
    dead = profile(actuation={"dead_zone": 15.0})
    start = lone_robot(make_scenario, dead).poses[0].copy()
    assert np.allclose(drive(lone_robot(make_scenario, dead), 10, 10, 5), start)
    # Above the dead zone the robot drives as it does nominally.
    assert np.allclose(drive(lone_robot(make_scenario, dead), 40, 40, 5), drive(lone_robot(make_scenario), 40, 40, 5))


def test_saturation_caps_the_command(make_scenario):
    capped = drive(lone_robot(make_scenario, profile(actuation={"saturation": 50.0})), 100, 100, 5)
    assert np.allclose(capped, drive(lone_robot(make_scenario), 50, 50, 5))


def test_latency_delays_a_command_by_its_substeps(make_scenario):
    world = lone_robot(make_scenario)
    dt, substeps = world.scenario.physics.dt, world.scenario.physics.substeps
    late = lone_robot(make_scenario, profile(actuation={"latency": 2 * dt}))
    late_pose = drive(late, 60, 60, 1)
    world.set_wheels(0, 60, 60)
    world.step(duration=(substeps - 2) * dt)  # the same command, for the substeps left after the delay
    assert late_pose == pytest.approx(world.poses[0], abs=1e-9)
    # The next step's command is late too: the first command goes on for two substeps.
    late.set_wheels(0, 0, 0)
    late.step()
    assert late.poses[0, 0] > late_pose[0] + 0.005
    # A command held over several steps stays in force, however the latency split the steps.
    held = lone_robot(make_scenario, profile(actuation={"latency": 2 * dt, "period_jitter": 3 * dt}))
    held.set_wheels(0, 60, 60)
    for _ in range(10):
        held.step()
    assert held.robots[0].commands == (60, 60) and held.poses[0, 0] > 0.4 + 0.3


def test_a_blocking_move_that_ends_early_shortens_the_step(make_scenario):
    world = lone_robot(make_scenario, profile(actuation={"blocking_early": 0.1}))
    nominal = lone_robot(make_scenario)
    short, full = drive(world, 60, 60, 1)[0] - 0.4, drive(nominal, 60, 60, 1)[0] - 0.4
    assert world.time == pytest.approx(nominal.time - 3 * nominal.scenario.physics.dt)
    assert 0.3 * full < short < 0.7 * full


def test_disturbance_forces_move_a_driving_robot_reproducibly(make_scenario):
    pushed = profile(actuation={"force_std": 1.0, "torque_std": 0.05})
    a, b = (drive(lone_robot(make_scenario, pushed, seed=3), 40, 40, 20) for _ in range(2))
    assert np.array_equal(a, b)
    assert not np.allclose(a, drive(lone_robot(make_scenario), 40, 40, 20), atol=1e-4)


def test_a_robot_at_rest_is_held_by_its_motors_and_not_pushed(make_scenario):
    pushed = profile(actuation={"force_std": 1.0, "torque_std": 0.05, "dead_zone": 15.0})
    for left, right in ((0, 0), (10, -10)):  # stopped, and stalled in the dead zone
        world = lone_robot(make_scenario, pushed, seed=3)
        start = world.poses[0].copy()
        assert np.array_equal(drive(world, left, right, 20), start)
    # Every robot draws its pushes at rest too: one robot's rest changes no other's pushes.
    two = '[[robots]]\nname = "a"\nstart = { x = 0.4, y = 0.4 }\n[[robots]]\nname = "b"\nstart = { x = 0.4, y = 1.6 }'
    worlds = [World(make_scenario(robots=two), seed=3, reality=pushed) for _ in range(2)]
    for world, a_command in zip(worlds, ((0, 0), (40, 40))):
        world.reset()
        world.set_wheels(0, *a_command)
        world.set_wheels(1, 40, 40)
        for _ in range(20):
            world.step()
    assert np.array_equal(worlds[0].poses[1], worlds[1].poses[1])
    assert not np.allclose(worlds[0].poses[0], worlds[1].poses[0])
    assert worlds[0].rng.random() == worlds[1].rng.random()


def test_period_jitter_varies_the_step_length(make_scenario):
    world = lone_robot(make_scenario, profile(actuation={"period_jitter": 0.04}))
    lengths = set()
    for _ in range(30):
        before = world.time
        world.step()
        lengths.add(round((world.time - before) / world.scenario.physics.dt))
    assert lengths == {5, 6, 7}


# --------------------------------------------------------------------------- IR


def facing_wall(make_scenario, gap, reality=NOMINAL):
    return lone_robot(make_scenario, reality, x=2.0 - gap - IR_SENSORS[FRONT_C].x)


def test_the_band_holds_a_reading_until_it_moves_by_more_than_it():
    episode = RealityEpisode(profile(ir={"band": 15.0}), 1, np.random.default_rng(0), 1000.0, 0.2)
    reported = []
    for value in (100.0, 110.0, 114.0, 116.0, 104.0, 100.0):
        readings = np.full((1, 8), value)
        reported.append(episode.ir(readings, np.full((1, 8), 0.05), 0.0)[0, 0])
    assert reported == [100.0, 100.0, 100.0, 116.0, 116.0, 100.0]


def test_a_status_scope_band_refreshes_every_reading_when_one_moves_past_it():
    """As the robot reports: a status goes out when any reading moved by more than the band,
    and it carries all eight; with the sensor scope each reading waits for its own move."""
    moves = [(0.0, 0.0), (10.0, 0.0), (10.0, 20.0), (14.0, 20.0), (14.0, 40.0)]  # (sensor 0, sensor 1) above 100
    for scope, expected in (("status", [100.0, 100.0, 110.0, 110.0, 114.0]), ("sensor", [100.0, 100.0, 100.0, 100.0, 100.0])):
        episode = RealityEpisode(profile(ir={"band": 15.0, "band_scope": scope}), 2, np.random.default_rng(0), 1000.0, 0.2)
        reported = []
        for first, second in moves:
            readings = np.full((2, 8), 100.0)
            readings[0, :2] = 100.0 + first, 100.0 + second  # robot 1 keeps still: its readings stay as they were
            held = episode.ir(readings, np.full((2, 8), 0.05), 0.0)
            assert (held[1] == 100.0).all()
            reported.append(held[0, 0])
        assert reported == expected, scope
    with pytest.raises(ScenarioError, match=r"^robot\.toml: ir\.band_scope: expected one of"):
        parse_reality('name = "robot"\n[ir]\nband = 15.0\nband_scope = "robot"\n', "robot.toml")


def test_the_band_holds_readings_in_the_world(make_scenario):
    world = facing_wall(make_scenario, 0.12, profile(ir={"band": 15.0}))
    first = world.ir().readings[0, FRONT_C]
    world.set_wheels(0, 10, 10)
    held = []
    while world.poses[0, 0] < 2.0 - 0.06 - IR_SENSORS[FRONT_C].x:
        world.step()
        held.append(world.ir().readings[0, FRONT_C])
    changes = np.flatnonzero(np.diff([first, *held]))
    assert len(changes) >= 2  # it does update, in jumps of more than 15
    assert all(abs(b - a) > 15 for a, b in zip([first, *held][:-1], [first, *held][1:]) if a != b)


def test_a_status_period_longer_than_a_step_reports_stale_readings(make_scenario):
    world = facing_wall(make_scenario, 0.15, profile(ir={"status_period": 0.4}))
    world.set_wheels(0, 20, 20)
    readings = []
    for _ in range(6):
        world.step()
        readings.append(world.ir().readings[0, FRONT_C])
    # Statuses at 0.4 s and 0.8 s: the readings of the steps between them are the last status's.
    assert readings[1] == readings[2] and readings[3] == readings[4] and readings[0] < readings[1] < readings[3]


def test_gain_offset_dead_and_stuck_sensors(make_scenario):
    nominal = facing_wall(make_scenario, 0.05).ir().readings[0]
    gained = facing_wall(make_scenario, 0.05, profile(ir={"gain": 0.5, "offset": 3.0})).ir().readings[0]
    assert gained == pytest.approx(0.5 * nominal + 3.0)
    world = facing_wall(make_scenario, 0.15, profile(ir={"dead": ["FrontC"], "stuck": ["BackC"]}))
    first = world.ir().readings[0].copy()
    drive(world, 30, 30, 3)
    assert first[FRONT_C] == 0.0 and world.ir().readings[0, FRONT_C] == 0.0
    assert world.ir().readings[0, IR_NAMES.index("BackC")] == first[IR_NAMES.index("BackC")]


def test_noise_grows_with_distance_and_readings_stay_within_the_largest(make_scenario):
    noisy = profile(ir={"noise_near": 0.005, "noise_far": 0.05})
    spread = {}
    for gap in (0.02, 0.15):
        world = facing_wall(make_scenario, gap, noisy)
        values = []
        for _ in range(200):
            world._invalidate()
            values.append(world.ir().readings[0, FRONT_C])
        spread[gap] = np.std(values) / np.mean(values)
    assert spread[0.02] < 0.01 < spread[0.15]
    loud = facing_wall(make_scenario, 0.0105, profile(ir={"noise_abs": 200.0}))
    for _ in range(50):
        loud._invalidate()
        assert loud.ir().readings.max() <= max_reading(loud.scenario.ir)
        assert loud.ir().readings.min() >= 0.0


def test_scenario_noise_is_clipped_to_the_largest_reading(make_scenario):
    sc = make_scenario("[ir]\nnoise_std = 300.0", robots='[[robots]]\nname = "r"\nstart = { x = 1.8997, y = 1.0 }')
    world = World(sc, seed=0)
    world.reset()
    assert world.ir().readings.max() <= max_reading(sc.ir)


@pytest.mark.parametrize("response", ["simulation", "hardware"])
def test_a_threshold_keeps_its_distance_on_either_response_curve(make_scenario, response):
    reality = profile(ir={"response": response})
    env_for = lambda gap: ObstacleAvoidanceEnv(  # noqa: E731
        make_scenario(robots=f'[[robots]]\nname = "r"\nstart = {{ x = {2.0 - gap - IR_SENSORS[FRONT_C].x}, y = 1.0 }}'),
        ir_threshold=16.0, reality=reality,
    )
    # 16 in simulated-response units is about 12.5 cm.
    near, far = env_for(0.10), env_for(0.15)
    near.reset(seed=0)
    far.reset(seed=0)
    assert (near.describe()["state_name"], far.describe()["state_name"]) == ("object_front", "nothing")


# --------------------------------------------------------------------------- camera


def green_blob(frame):
    return BlobDetector(("green",)).detect(frame)["green"]


def facing_food(make_scenario, reality=NOMINAL):
    sc = make_scenario("[food]\ncount = 1\nradius = 0.06\nheight = 0.1\nclearance = 0.0",
                       robots='[[robots]]\nname = "r"')  # fmt: skip
    world = World(sc, seed=1, reality=reality)
    world.reset()
    fx, fy = world.food_positions[0]
    # Stand the robot 0.5 m from the item, facing it (a random free pose was drawn; move it).
    body = world.robots[0].body
    angle = math.atan2(1.0 - fy, 1.0 - fx)
    body.position = fx + 0.5 * math.cos(angle), fy + 0.5 * math.sin(angle)
    body.angle = angle + math.pi
    world.space.reindex_shapes_for_body(body)
    world._invalidate()
    return world


def test_hue_shift_moves_green_out_of_its_band(make_scenario):
    assert green_blob(facing_food(make_scenario).camera_frames()[0]) is not None
    shifted = facing_food(make_scenario, profile(camera={"hue_shift": 35.0}))
    assert green_blob(shifted.camera_frames()[0]) is None


@pytest.mark.parametrize("camera", [{"hue_shift": 3.0, "saturation_gain": 0.85, "exposure_gain": 0.9},
                                    {"hue_shift": -20.0, "saturation_gain": 1.3, "exposure_gain": 1.4}])  # fmt: skip
def test_colours_rendered_shifted_match_opencvs_hsv_change_of_each_pixel(camera):
    # The world renders its surfaces in the profile's colours; OpenCV's HSV conversion of the
    # nominal frame, shifted and scaled pixel by pixel, must give the same frame up to its
    # own 8-bit rounding.
    cam = CameraReality(**camera)
    levels = np.arange(256.0)
    hue = np.where(levels < 180, np.mod(levels + round(cam.hue_shift), 180), levels)
    lut = np.stack((hue, levels * cam.saturation_gain, levels * cam.exposure_gain), axis=-1)
    lut = np.clip(lut, 0, 255).astype(np.uint8).reshape(256, 1, 3)
    plain, shifted = World(load_scenario("foraging"), seed=3), World(load_scenario("foraging"), seed=3, reality=profile(camera=camera))
    worst = 0
    for world in (plain, shifted):
        world.reset()
    for _ in range(20):
        for world in (plain, shifted):
            world.set_wheels(0, 40, 60)
            world.step()
        expected = cv2.cvtColor(cv2.LUT(cv2.cvtColor(plain.camera_frames()[0], cv2.COLOR_BGR2HSV), lut), cv2.COLOR_HSV2BGR)
        worst = max(worst, int(np.abs(expected.astype(int) - shifted.camera_frames()[0].astype(int)).max()))
    assert np.abs(plain.camera_frames()[0].astype(int) - shifted.camera_frames()[0].astype(int)).max() > 10  # a real change
    assert worst <= 2


def test_jpeg_blurs_the_blob_a_little(make_scenario):
    plain = facing_food(make_scenario).camera_frames()[0]
    jpeg = facing_food(make_scenario, profile(camera={"jpeg_quality": 20})).camera_frames()[0]
    assert not np.array_equal(plain, jpeg)
    a, b = green_blob(plain), green_blob(jpeg)
    assert b is not None and abs(a.cx - b.cx) < 2.0 and 0.6 < b.area / a.area < 1.4


def test_blur_softens_the_edges_and_keeps_the_blob_where_it_was(make_scenario):
    plain = facing_food(make_scenario).camera_frames()[0]
    blurred = facing_food(make_scenario, profile(camera={"blur": 1.0})).camera_frames()[0]
    sharpest = lambda frame: int(np.abs(np.diff(frame.astype(int), axis=1)).max())  # noqa: E731
    assert sharpest(blurred) < 0.7 * sharpest(plain)
    assert np.abs(blurred.mean(axis=(0, 1)) - plain.mean(axis=(0, 1))).max() < 1.0  # light is spread, not lost
    a, b = green_blob(plain), green_blob(blurred)
    assert abs(a.cx - b.cx) < 0.5 and abs(a.cy - b.cy) < 0.5 and 0.7 < b.area / a.area < 1.3


def test_pixel_noise_has_its_spread_and_is_fresh_in_every_frame(make_scenario):
    still = facing_food(make_scenario).camera_frames()[0].astype(int)
    world = facing_food(make_scenario, profile(camera={"pixel_noise": 5.0}))
    unsaturated = (still > 30) & (still < 225)
    noise, distinct = [], set()
    for _ in range(20):  # the robot stands still: only the noise changes the frame
        world.step()
        frame = world.camera_frames()[0]
        noise.append((frame.astype(int) - still)[unsaturated])
        distinct.add(frame.tobytes())
    noise = np.concatenate(noise)
    assert abs(noise.mean()) < 0.2 and 4.7 < noise.std() < 5.3
    assert len(distinct) >= 8


def test_a_dropped_frame_repeats_the_last_one_delivered(make_scenario):
    plain = facing_food(make_scenario)
    dropping = facing_food(make_scenario, profile(camera={"drop_probability": 0.5}))
    last, fresh, repeated = None, 0, 0
    for _ in range(30):
        for world in (plain, dropping):
            world.set_wheels(0, 15, -15)  # a slow turn: every rendered frame is new
            world.step()
        rendered, delivered = plain.camera_frames()[0], dropping.camera_frames()[0].copy()
        assert last is None or not np.array_equal(rendered, last)
        if np.array_equal(delivered, rendered):
            fresh += 1
        else:
            assert np.array_equal(delivered, last)
            repeated += 1
        last = delivered
    assert fresh >= 8 and repeated >= 8


def test_exposure_darkens_and_delay_returns_an_old_frame(make_scenario):
    plain = facing_food(make_scenario).camera_frames()[0]
    dark = facing_food(make_scenario, profile(camera={"exposure_gain": 0.5})).camera_frames()[0]
    assert dark.mean() < 0.6 * plain.mean()
    world = facing_food(make_scenario, profile(camera={"frame_delay": 2}))
    first = world.camera_frames()[0].copy()
    world.set_wheels(0, 50, -50)
    seen = []
    for _ in range(3):
        world.step()
        seen.append(world.camera_frames()[0].copy())
    assert np.array_equal(seen[0], first) and np.array_equal(seen[1], first) and not np.array_equal(seen[2], first)


def test_a_tilt_offset_moves_the_horizon(make_scenario):
    level = facing_food(make_scenario).camera.background
    tilted = facing_food(make_scenario, profile(camera={"tilt_offset_deg": 10.0})).camera.background
    assert not np.array_equal(level, tilted)


# --------------------------------------------------------------------------- randomization


RANGES = {"actuation": {"left_gain": [0.85, 1.0], "latency": [0.0, 0.06]}, "camera": {"jpeg_quality": [40, 95]}}


def test_same_seed_same_draws_and_the_draws_are_described():
    draws = []
    for seed in (5, 5, 6):
        env = ForagingEnv(reality_ranges=RANGES)
        env.reset(seed=seed)
        trajectory = [env.step(k % 6)[0] for k in range(50)]
        draws.append((env.describe()["reality"], trajectory))
    assert draws[0] == draws[1] and draws[0][0] != draws[2][0]
    drawn = draws[0][0]
    assert 0.85 <= drawn["actuation.left_gain"] <= 1.0 and isinstance(drawn["camera.jpeg_quality"], int)


def test_a_drawn_response_curve_recalibrates_the_states():
    env = ObstacleAvoidanceEnv("oa_walls", reality_ranges={"ir": {"response": ["simulation", "hardware"]}})
    seen = set()
    for seed in range(12):
        env.reset(seed=seed)
        response = env.drawn_reality["ir.response"]
        assert env.world.scenario.ir.response == env.task.ir.response == response
        seen.add(response)
    assert seen == {"simulation", "hardware"}


def test_a_profile_against_training_ranges():
    ranges = RealityRanges.parse({"actuation": {"left_gain": [0.9, 1.0]}})
    at = lambda v: profile(actuation={"left_gain": v})  # noqa: E731
    assert ranges.position(NOMINAL, at(0.95)) == "centre"
    assert ranges.position(NOMINAL, at(0.92)) == "inside"
    assert ranges.position(NOMINAL, at(0.8)) == "outside"
    assert ranges.position(NOMINAL, load_reality("robobo_hardware")) == "outside"
    curves = RealityRanges.parse({"ir": {"response": ["simulation", "hardware"]}})
    assert curves.position(NOMINAL, profile(ir={"response": "hardware"})) == "inside"
    assert curves.position(NOMINAL, profile(ir={"response": "scenario"})) == "outside"


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "text, key, expected",
    [
        ("[actuation]\nwobble = 1.0", "actuation.wobble", "no such key"),
        ('[actuation]\nleft_gain = "strong"', "actuation.left_gain", "a number"),
        ("[actuation]\nsaturation = 0.0", "actuation.saturation", "a value > 0"),
        ("[actuation]\nleft_gain = 3.0", "actuation.left_gain", "<= 2"),
        ("[ir]\ndead = [\"FrontX\"]", "ir.dead[0]", "an IR sensor name"),
        ('[ir]\nresponse = "magic"', "ir.response", "one of"),
        ("[camera]\njpeg_quality = 101", "camera.jpeg_quality", "<= 100"),
        ("[camera]\ndrop_probability = -0.1", "camera.drop_probability", ">= 0"),
    ],
)
def test_bad_profiles_name_the_file_and_the_key(text, key, expected):
    with pytest.raises(ScenarioError) as err:
        parse_reality(text, "bad.toml")
    assert err.value.source == "bad.toml" and err.value.key == key and expected in str(err.value)


@pytest.mark.parametrize(
    "ranges, key, expected",
    [
        ({"wheels": {"left_gain": [0.9, 1.0]}}, "ranges.wheels", "a section"),
        ({"actuation": {"colour": [0, 1]}}, "ranges.actuation.colour", "a field of the section"),
        ({"ir": {"dead": [["FrontC"]]}}, "ranges.ir.dead", "a field of the section"),
        ({"ir": {"response": ["simulation", "magic"]}}, "ranges.ir.response", "one of"),
        ({"ir": {"response": []}}, "ranges.ir.response", "a list of choices"),
        ({"actuation": {"left_gain": [1.0, 0.9]}}, "ranges.actuation.left_gain", "low <= high"),
        ({"actuation": {"left_gain": 0.9}}, "ranges.actuation.left_gain", "a [low, high] pair"),
        ({"actuation": {"left_gain": [0.9, 5.0]}}, "ranges.actuation.left_gain", "<= 2"),
    ],
)
def test_bad_ranges_name_the_key(ranges, key, expected):
    with pytest.raises(ScenarioError) as err:
        RealityRanges.parse(ranges, "p.toml")
    assert err.value.key == key and expected in str(err.value)


def test_an_env_given_bad_ranges_names_the_option_once():
    with pytest.raises(ScenarioError) as err:
        ObstacleAvoidanceEnv("oa_walls", reality_ranges="stress")
    assert str(err.value) == "env options: reality_ranges: expected a table of sections (actuation, ir, camera), got 'stress'"
    with pytest.raises(ScenarioError, match=r"^env options: reality_ranges\.ir\.band: expected low <= high"):
        ObstacleAvoidanceEnv("oa_walls", reality_ranges={"ir": {"band": [15.0, 0.0]}})


def test_unknown_profile_names_the_choices():
    with pytest.raises(KeyError, match="robobo_hardware"):
        load_reality("robobo_hardwar")


def test_a_latency_longer_than_a_step_is_refused(make_scenario):
    with pytest.raises(ValueError, match="actuation.latency"):
        lone_robot(make_scenario, profile(actuation={"latency": 0.3}))
