"""The phone camera: real rendered frames, read by the OpenCV blob detector."""

import dataclasses
import math

import cv2
import numpy as np
import pytest

from marl_robobo.sim import BlobDetector, World, load_scenario
from marl_robobo.sim.camera import Camera, CameraMismatch, PhoneCamera, TiltMismatch, match_camera
from marl_robobo.tasks.perception import BlobStates

GREEN = BlobDetector(("green",))


def view(make_scenario, body: str, camera: str = "") -> dict:
    sc = make_scenario(
        body + camera, robots='[[robots]]\nname = "r"\nstart = { x = 0.4, y = 1.0, heading_deg = 0.0 }'
    )
    world = World(sc, seed=0)
    world.reset()
    return world


def green_cylinder(x, y, r=0.05):
    return f'[[cylinders]]\nx = {x}\ny = {y}\nradius = {r}\ncolour = "green"\n'


def test_frame_is_a_bgr_image_of_the_configured_size(make_scenario):
    world = view(make_scenario, "", "[camera]\nwidth = 80\nheight = 60\n")
    frame = world.camera_frame(0)
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8
    assert frame[0].mean() != frame[-1].mean()  # sky above, floor below


def test_green_object_ahead_is_seen_at_the_centre(make_scenario):
    blob = GREEN.detect(view(make_scenario, green_cylinder(1.2, 1.0)).camera_frame(0))["green"]
    assert blob is not None and blob.x == pytest.approx(0.5, abs=0.05)


def test_green_object_to_the_left_is_seen_left(make_scenario):
    blob = GREEN.detect(view(make_scenario, green_cylinder(1.2, 1.3)).camera_frame(0))["green"]
    assert blob is not None and blob.x < 0.35
    blob = GREEN.detect(view(make_scenario, green_cylinder(1.2, 0.7)).camera_frame(0))["green"]
    assert blob is not None and blob.x > 0.65


def test_object_behind_an_obstacle_is_hidden(make_scenario):
    wall = "[[boxes]]\nx = 0.8\ny = 1.0\nwidth = 0.05\nlength = 0.5\n"
    assert GREEN.detect(view(make_scenario, wall + green_cylinder(1.4, 1.0)).camera_frame(0))["green"] is None
    # ...and the same object, with the box beside the line of sight, is seen.
    aside = "[[boxes]]\nx = 0.8\ny = 1.6\nwidth = 0.05\nlength = 0.5\n"
    assert GREEN.detect(view(make_scenario, aside + green_cylinder(1.4, 1.0)).camera_frame(0))["green"] is not None


def test_nearer_object_gives_a_larger_blob(make_scenario):
    areas = [GREEN.detect(view(make_scenario, green_cylinder(x, 1.0)).camera_frame(0))["green"].area for x in (1.8, 1.2, 0.8)]
    assert areas[0] < areas[1] < areas[2]


def test_food_on_the_floor_is_seen_with_the_camera_tilted_down(make_scenario):
    food = "[food]\ncount = 1\n"
    sc = make_scenario(food + "[camera]\ntilt_deg = 10\n", robots='[[robots]]\nname = "r"\nstart = { x = 0.3, y = 1.0 }')
    world = World(sc, seed=0)
    for seed in range(40):
        world.reset(seed)
        fx, fy = world.food_positions[0]
        blob = GREEN.detect(world.camera_frame(0))["green"]
        ahead = fx > 0.6 and abs(np.arctan2(fy - 1.0, fx - 0.3)) < np.radians(20)
        if ahead:
            assert blob is not None, (fx, fy)
        if blob is not None:  # left of the robot's heading is the left of the image
            assert (blob.x < 0.5) == (fy > 1.0) or abs(fy - 1.0) < 0.05


def test_red_robot_is_seen_by_another(make_scenario):
    robots = (
        '[[robots]]\nname = "a"\nstart = { x = 0.4, y = 1.0 }\n'
        '[[robots]]\nname = "b"\ncolour = "red"\nstart = { x = 1.4, y = 1.0, heading_deg = 90 }\n'
    )
    world = World(make_scenario(robots=robots), seed=0)
    world.reset()
    blobs = BlobDetector(("red",)).detect(world.camera_frame("a"))
    assert blobs["red"] is not None and blobs["red"].x == pytest.approx(0.5, abs=0.05)
    assert BlobDetector(("red",)).detect(world.camera_frame("b"))["red"] is None  # it does not see itself


def test_frames_are_rendered_again_after_a_step(make_scenario):
    world = view(make_scenario, green_cylinder(1.2, 1.0))
    before = world.camera_frame(0).copy()
    world.set_wheels(0, -40, 40)
    world.step()
    assert not np.array_equal(before, world.camera_frame(0))


PHONE = (480, 640)  # a Robobo's frames: portrait


def phone_camera(world: World, fov_deg: float):
    return PhoneCamera(world.camera, *PHONE, fov_deg)


def test_a_phone_that_looks_down_draws_a_card_as_a_true_pinhole_camera_does():
    """camera_target's card (its face 0.35 m ahead of the lens, 0.10 m wide and 0.24 m high)
    seen by a phone looking down by 20 degrees: its edges where OpenCV's projectPoints puts
    them, converging towards the floor, which lies deeper along the phone's axis; the
    simulated camera keeps them vertical."""
    scenario = load_scenario("camera_target")
    world = World(dataclasses.replace(scenario, camera=dataclasses.replace(scenario.camera, tilt_deg=20.0)), seed=0)
    world.reset()
    phone = PhoneCamera(world.camera, *PHONE, 70.0)
    frame = phone.render(world.poses, world.scene)[0]
    blue = BlobDetector(("blue",))
    mask = blue.masks(frame)["blue"]
    width, height = PHONE
    k = np.array([[phone.focal, 0, width / 2], [0, phone.focal, height / 2], [0, 0, 1]])
    # The card's corners in the camera's frame before it tilts: x right, y down, z ahead.
    corners = np.array([[x, 0.12 - z, 0.35] for z in (0.24, 0.0) for x in (-0.05, 0.05)])
    (top_left, top_right, bottom_left, bottom_right) = cv2.projectPoints(corners, np.array([math.radians(20.0), 0, 0]),
                                                                         np.zeros(3), k, None)[0].reshape(-1, 2)  # fmt: skip
    for row in range(int(top_left[1]) + 5, int(bottom_left[1]) - 5, 20):
        along = (row + 0.5 - top_left[1]) / (bottom_left[1] - top_left[1])
        left = top_left[0] + along * (bottom_left[0] - top_left[0])
        right = top_right[0] + along * (bottom_right[0] - top_right[0])
        columns = np.flatnonzero(mask[row])
        assert columns[0] == pytest.approx(left, abs=1.0) and columns[-1] + 1 == pytest.approx(right, abs=1.0)
    assert top_right[0] - top_left[0] > bottom_right[0] - bottom_left[0] + 20  # the keystone: the floor lies deeper
    level = world.camera.resized(*PHONE, 70.0).render(world.poses, world.scene)[0]
    columns = [np.flatnonzero(blue.masks(level)["blue"][row]) for row in (int(top_left[1]) + 5, int(bottom_left[1]) - 5)]
    assert columns[0][0] == columns[1][0] and columns[0][-1] == columns[1][-1]


def test_a_phone_frame_matched_to_the_camera_shows_the_blob_where_and_as_large_as_the_simulated_one(make_scenario):
    world = view(make_scenario, green_cylinder(1.2, 1.15))
    seen = GREEN.detect(world.camera_frame(0))["green"]
    assert seen is not None and 0.05 < seen.x < 0.4  # ahead, to the left
    for fov in (60.0, 80.0):
        phone = phone_camera(world, fov).render(world.poses, world.scene)[0]
        matched = match_camera(phone, world.camera.spec, fov)
        assert matched.shape == world.camera_frame(0).shape
        blob = GREEN.detect(matched)["green"]
        assert abs(blob.x - seen.x) < 1 / 64 and abs(blob.cy - seen.cy) < 1.0
        assert abs(blob.area_fraction / seen.area_fraction - 1) < 0.15
        raw = GREEN.detect(phone)["green"]  # the portrait frame as it comes: the blob fills another share
        assert raw.area_fraction < 0.75 * seen.area_fraction


def test_matched_phone_frames_give_the_simulated_blob_states_and_raw_ones_do_not():
    """Random drives through the foraging arena: the blob state the tables learn on (none, or
    far or close and left, centre or right) from the simulated frame, from a 480 x 640 portrait
    phone frame matched to it, and from that frame as it comes."""
    world = World(load_scenario("foraging"), seed=1)
    states, rng = BlobStates(), np.random.default_rng(0)

    def state(frame):
        blob = GREEN.detect(frame)["green"]
        return None if blob is None else (states.close(blob), states.side(blob))

    phones = {fov: phone_camera(world, fov) for fov in (60.0, 80.0)}
    agree = {(fov, how): 0 for fov in phones for how in ("matched", "raw")}
    views = 0
    for episode in range(3):
        world.reset(seed=episode)
        for _ in range(120):
            world.set_wheels(0, *rng.integers(-100, 101, 2))
            world.step()
            simulated = state(world.camera_frame(0))
            views += 1
            for fov, camera in phones.items():
                phone = camera.render(world.poses, world.scene)[0]
                agree[fov, "matched"] += state(match_camera(phone, world.camera.spec, fov)) == simulated
                agree[fov, "raw"] += state(phone) == simulated
    share = {key: n / views for key, n in agree.items()}
    assert min(share[fov, "matched"] for fov in phones) >= 0.95, share
    assert share[80.0, "raw"] < share[80.0, "matched"] - 0.1, share


@pytest.mark.parametrize("phone_tilt", [0.0, 20.0])
def test_a_phone_tilted_otherwise_than_the_camera_is_turned_to_the_cameras_view(phone_tilt):
    """Random drives through the foraging arena, whose camera looks 10 degrees down, seen by a
    phone that looks down by another tilt (a true pinhole, 480 x 640 at 80 degrees): matched
    with its own tilt, the frame is the simulated one but for a pixel's blur at edges; taken
    for a phone tilted as the camera, its view lies 10 degrees too high or too low."""
    world = World(load_scenario("foraging"), seed=1)
    spec = world.camera.spec
    phone = PhoneCamera(Camera(dataclasses.replace(spec, tilt_deg=phone_tilt), world.camera.floor_colour), *PHONE, 80.0)
    rng = np.random.default_rng(0)
    own, as_camera = [], []
    for episode in range(2):
        world.reset(seed=episode)
        for _ in range(40):
            world.set_wheels(0, *rng.integers(-100, 101, 2))
            world.step()
            simulated, frame = world.camera_frame(0).astype(float), phone.render(world.poses, world.scene)[0]
            own.append(np.abs(match_camera(frame, spec, 80.0, tilt_deg=phone_tilt) - simulated).mean())
            as_camera.append(np.abs(match_camera(frame, spec, 80.0) - simulated).mean())
    assert np.mean(own) < 1.5 and max(own) < 4.0, (np.mean(own), max(own))
    assert np.mean(as_camera) > 10 * np.mean(own), (np.mean(as_camera), np.mean(own))


def test_a_phone_tilted_so_that_it_misses_the_cameras_view_is_refused():
    spec = load_scenario("foraging").camera  # 64 x 48 at 60 degrees, looking 10 degrees down
    landscape = np.zeros((480, 640, 3), np.uint8)  # at 60 degrees, no higher a view than the camera's
    match_camera(landscape, spec, 60.0, tilt_deg=10.0)
    with pytest.raises(TiltMismatch, match="a phone looking 0 degrees down misses the bottom 125 px of what the table's "
                                           "camera, looking 10 degrees down, saw in a 480 px high frame"):  # fmt: skip
        match_camera(landscape, spec, 60.0, tilt_deg=0.0)
    portrait = np.zeros((640, 480, 3), np.uint8)  # higher: it sees the camera's view a few degrees off
    match_camera(portrait, spec, 60.0, tilt_deg=4.0)
    with pytest.raises(TiltMismatch, match="misses the top"):
        match_camera(portrait, spec, 60.0, tilt_deg=40.0)
    with pytest.raises(TiltMismatch, match="between -90 and 90"):
        match_camera(portrait, spec, 60.0, tilt_deg=90.0)


def test_match_camera_keeps_a_matching_frame_and_refuses_a_phone_that_sees_less(make_scenario):
    world = view(make_scenario, green_cylinder(1.2, 1.0))
    frame, spec = world.camera_frame(0), world.camera.spec
    assert match_camera(frame, spec) is frame
    with pytest.raises(CameraMismatch, match="a 50 degree horizontal field of view sees less than the simulated camera at 60 degrees"):
        match_camera(np.zeros((640, 480, 3), np.uint8), spec, 50.0)
    with pytest.raises(CameraMismatch, match="sees 36.0 degrees vertically, less than the simulated 64 x 48 camera.s 46.8"):  # wide enough, a 16:9 landscape too low
        match_camera(np.zeros((360, 640, 3), np.uint8), spec, 60.0)
    with pytest.raises(CameraMismatch, match="between 0 and 180"):
        match_camera(frame, spec, 180.0)
    with pytest.raises(ValueError, match="BGR uint8 frame"):
        match_camera(frame[..., 0], spec)
