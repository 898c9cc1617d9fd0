"""Food and robot placement: always fully inside the arena, never overlapping anything."""

import math

import numpy as np

from marl_robobo.sim import geometry, load_scenario, parse_scenario
from marl_robobo.sim.placement import food_positions, robot_poses

CROWDED = """
name = "crowded"
[arena]
width = 1.6
length = 1.2
[[boxes]]
x = 0.4
y = 0.4
width = 0.3
length = 0.2
angle_deg = 25
[[cylinders]]
x = 1.1
y = 0.7
radius = 0.15
[[maze]]
x1 = 0.8
y1 = 0.0
x2 = 0.8
y2 = 0.5
[food]
count = 10
radius = 0.03
clearance = 0.01
[[robots]]
name = "a"
[[robots]]
name = "b"
"""


def test_ten_thousand_food_items_are_all_inside_and_clear():
    sc = parse_scenario(CROWDED, "crowded.toml")
    rng = np.random.default_rng(0)
    obstacles = geometry.obstacle_outlines(sc)
    r = sc.food.radius
    checked = 0
    while checked < 10_000:
        poses = robot_poses(sc, rng)
        food = food_positions(sc, rng, poses)
        for i, (x, y) in enumerate(food):
            assert r <= x <= sc.arena.width - r and r <= y <= sc.arena.length - r
            assert all(geometry.clearance(x, y, s) >= r for s in obstacles)
            assert all(geometry.point_polygon_distance(x, y, geometry.robot_outline(*p)) >= r for p in poses)
            assert all(math.hypot(x - fx, y - fy) >= 2 * r for fx, fy in np.delete(food, i, axis=0))
        checked += len(food)


def test_random_robot_poses_are_free_and_apart():
    sc = parse_scenario(CROWDED, "crowded.toml")
    rng = np.random.default_rng(1)
    for _ in range(300):
        (a, b) = robot_poses(sc, rng)
        for pose in (a, b):
            outline = geometry.robot_outline(*pose)
            assert geometry.inside_arena(outline, sc.arena.width, sc.arena.length)
            assert not geometry.hits_obstacle(outline, sc)
        assert not geometry.polygons_overlap(geometry.robot_outline(*a), geometry.robot_outline(*b))


def test_foraging_arena_places_its_seven_items():
    sc = load_scenario("foraging")
    rng = np.random.default_rng(2)
    food = food_positions(sc, rng, robot_poses(sc, rng))
    assert food.shape == (7, 2)
