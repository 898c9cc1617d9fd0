"""The phone camera: real rendered frames, read by the OpenCV blob detector."""

import numpy as np
import pytest

from marl_robobo.sim import BlobDetector, World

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
