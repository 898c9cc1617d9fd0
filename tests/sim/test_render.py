"""Rendering: top-down frames at any size, the camera panel, GIF and MP4 files."""

import imageio.v3 as iio
import numpy as np
import pytest

from marl_robobo.sim import World, load_scenario
from marl_robobo.sim.render import compose, save_video, top_down


@pytest.fixture
def world():
    w = World(load_scenario("predator_prey"), seed=0)
    w.reset()
    return w


@pytest.mark.parametrize("size", [120, 400])
def test_top_down_frame_size(world, size):
    img = top_down(world, size)
    assert img.dtype == np.uint8 and img.ndim == 3 and max(img.shape[:2]) >= size


def test_robots_are_drawn_in_their_colours(world):
    img = top_down(world, 400)  # BGR
    red = (img[:, :, 2] > 180) & (img[:, :, 1] < 80) & (img[:, :, 0] < 80)
    assert red.sum() > 200  # the red prey


def test_compose_puts_every_camera_frame_beside_the_map(world):
    frame = compose(world, 300)
    view = top_down(world, 300)
    assert frame.shape[0] == view.shape[0] and frame.shape[1] > view.shape[1]


def test_a_robot_taken_out_has_an_empty_camera_panel(world):
    width = top_down(world, 300).shape[1]
    before = compose(world, 300)[:, width:]
    world.take_out(1)  # the prey
    after = compose(world, 300)[:, width:]
    half = after.shape[0] // 2
    assert np.array_equal(after[:half], before[:half])  # the predator's panel as it was
    prey_panel = after[half + 20 : -2, 2:-2]  # below its label
    assert (prey_panel == 30).all() and not (before[half + 20 : -2, 2:-2] == 30).all()


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_save_video(world, tmp_path, suffix):
    frames = []
    for _ in range(5):
        world.set_wheels(0, 50, 30)
        world.step()
        frames.append(compose(world, 160))
    path = save_video(frames, tmp_path / f"run{suffix}")
    assert path.stat().st_size > 1000
    if suffix == ".gif":
        assert iio.imread(path).shape[0] == 5


def test_save_video_rejects_unknown_formats(world, tmp_path):
    with pytest.raises(ValueError, match="unsupported"):
        save_video([compose(world, 100)], tmp_path / "run.avi")
