"""Differential drive: straight lines, turns in place, motor maps and wheel gains."""

import math

import pytest

from marl_robobo.sim import World
from marl_robobo.sim.geometry import WHEEL_RADIUS
from marl_robobo.sim.robot import wheel_speed
from marl_robobo.sim.scenario import DriveSpec


def lone_robot(make_scenario, x=0.3, y=1.0, heading=0.0, drive=""):
    sc = make_scenario(
        drive, robots=f'[[robots]]\nname = "r"\nstart = {{ x = {x}, y = {y}, heading_deg = {heading} }}'
    )
    world = World(sc, seed=0)
    world.reset()
    return world


@pytest.mark.parametrize("command", [30, 60, 100])
def test_equal_commands_drive_straight(make_scenario, command):
    world = lone_robot(make_scenario, heading=10.0)
    x0, y0, h0 = world.poses[0]
    world.set_wheels(0, command, command)
    while math.hypot(world.poses[0, 0] - x0, world.poses[0, 1] - y0) < 1.0:
        world.step()
    assert abs(math.degrees(world.poses[0, 2] - h0)) < 0.5


@pytest.mark.parametrize("command", [20, 50, 100])
def test_opposite_commands_turn_in_place(make_scenario, command):
    world = lone_robot(make_scenario, x=1.0)
    x0, y0, _ = world.poses[0]
    world.set_wheels(0, -command, command)
    turned, last = 0.0, world.poses[0, 2]
    while turned < 2 * math.pi:
        world.step()
        turned += world.poses[0, 2] - last
        last = world.poses[0, 2]
    assert math.hypot(world.poses[0, 0] - x0, world.poses[0, 1] - y0) < 0.01


def test_speed_follows_the_linear_map(make_scenario):
    world = lone_robot(make_scenario)
    world.set_wheels(0, 50, 50)
    world.step()  # accelerate
    x0 = world.poses[0, 0]
    for _ in range(5):
        world.step()
    speed = (world.poses[0, 0] - x0) / (5 * world.scenario.physics.control_step)
    assert speed == pytest.approx(0.5 * 0.39, rel=0.02)


def test_coppeliasim_motor_curve():
    drive = DriveSpec(motor_map="coppeliasim")
    top = wheel_speed(100, drive)
    assert top == pytest.approx(math.radians(689.2) * WHEEL_RADIUS, rel=1e-3)
    assert wheel_speed(-100, drive) == -top and wheel_speed(0, drive) == 0.0
    assert wheel_speed(150, drive) == top  # commands are clipped to -100..100


def test_weak_wheel_makes_the_robot_drift(make_scenario):
    world = lone_robot(make_scenario, drive="[drive]\nleft_gain = 0.8\n")
    world.set_wheels(0, 60, 60)
    for _ in range(10):
        world.step()
    assert math.degrees(world.poses[0, 2]) > 10  # the weak left wheel turns it left


def test_a_robot_driving_into_a_wall_stalls_there(make_scenario):
    world = lone_robot(make_scenario, x=1.7)
    world.set_wheels(0, 100, 100)
    for _ in range(30):
        events = world.step()
    assert "wall" in events.contacts[0]
    assert world.poses[0, 0] < 2.0 - 0.08 + 0.002  # the nose is at the wall, not through it


def test_bad_commands_are_rejected(make_scenario):
    world = lone_robot(make_scenario)
    with pytest.raises(ValueError, match="finite"):
        world.set_wheels(0, float("nan"), 0)
    with pytest.raises(KeyError, match="no robot named"):
        world.set_wheels("nobody", 0, 0)


def test_many_distinct_commands_keep_the_robot_consistent(make_scenario):
    world = lone_robot(make_scenario, x=1.0)
    robot = world.robots[0]
    for k in range(600):  # more distinct pairs than the robot remembers
        robot.set_wheels(k % 201 - 100, 50)
    assert len(robot._motions) <= 256
    robot.set_wheels(40, 40)
    assert robot.wheel_speeds == pytest.approx((0.156, 0.156))


@pytest.mark.parametrize("heading", [30.0, 45.0, 60.0])
def test_a_robot_pushing_a_wall_at_an_angle_stalls_rather_than_sliding_along_it(make_scenario, heading):
    # Frictionless contacts let simulated robots slide along walls, which real ones cannot:
    # here the wheels' grip and the wall's friction hold the robot nearly still.
    world = lone_robot(make_scenario, x=1.0, y=1.0, heading=heading)
    world.set_wheels(0, 60, 60)
    free_step = wheel_speed(60, world.scenario.drive) * world.scenario.physics.control_step
    moved_in_contact = []
    for _ in range(60):
        before = world.poses[0, :2].copy()
        if world.step().touched_solid(0):
            moved_in_contact.append(math.dist(before, world.poses[0, :2]))
    assert len(moved_in_contact) > 20
    assert max(moved_in_contact[5:]) < 0.3 * free_step
