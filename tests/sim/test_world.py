"""World invariants: robots stay inside, food is eaten on contact, one seed gives one run."""

import copy
import dataclasses
import pickle

import numpy as np
import pytest

from marl_robobo.sim import World, geometry, load_scenario
from marl_robobo.sim.geometry import robot_outline
from marl_robobo.sim.scenario import RobotSpec


def test_robots_never_leave_the_arena_under_100k_random_steps():
    base = load_scenario("oa_maze")
    sc = dataclasses.replace(
        base, robots=tuple(RobotSpec(name=f"r{i}") for i in range(4)), cylinders=load_scenario("oa_obstacles").cylinders[1:]
    )
    world = World(sc, seed=11)
    world.reset()
    rng = np.random.default_rng(0)
    walls = np.array([geometry.spec_outline(w) for w in sc.maze])  # (P, 4, 2) corners, counter-clockwise
    edges = np.roll(walls, -1, axis=1) - walls
    normals = np.stack((edges[..., 1], -edges[..., 0]), axis=-1)  # outward
    offsets = (normals * walls).sum(-1)
    cylinders = np.array([(c.x, c.y, c.radius) for c in sc.cylinders])
    # Contact is resolved at the physics substeps, so a corner may dent a wall by at most its
    # travel in one substep (a corner of a robot spinning at full speed is the fastest point).
    dent = 2 * 0.39 * geometry.ROBOT_RADIUS / geometry.WHEEL_SEPARATION * sc.physics.dt
    worst = 0.0
    steps = 25_000  # x 4 robots = 100k robot-steps
    for k in range(steps):
        if k % 40 == 0:  # hold a random command for a while, often at full speed
            commands = rng.choice([-100, -60, 0, 60, 100], size=(4, 2))
        for i in range(4):
            world.set_wheels(i, *commands[i])
        world.step()
        centres = world.poses[:, :2]
        inside_wall = (np.einsum("pkd,nd->npk", normals, centres) - offsets < 0).all(-1)
        inside_cylinder = np.hypot(*(centres[:, None] - cylinders[None, :, :2]).transpose(2, 0, 1)) < cylinders[:, 2]
        assert not inside_wall.any() and not inside_cylinder.any(), f"a robot passed into an obstacle at step {k}"
        if k % 5 == 0:
            for x, y, h in world.poses:
                corners = robot_outline(x, y, h)
                worst = max(worst, -corners.min(), corners[:, 0].max() - 2.0, corners[:, 1].max() - 2.0)
    assert worst < dent < sc.maze[0].thickness / 2


def test_contacts_are_recorded_per_robot(make_scenario):
    robots = (
        '[[robots]]\nname = "a"\nstart = { x = 0.9, y = 1.0 }\n'
        '[[robots]]\nname = "b"\nstart = { x = 1.3, y = 1.0, heading_deg = 180 }\n'
    )
    world = World(make_scenario(robots=robots), seed=0)
    world.reset()
    world.set_wheels("a", 60, 60)
    world.set_wheels("b", 60, 60)
    pairs, touched = set(), [set(), set()]
    for _ in range(10):
        events = world.step()
        pairs |= events.robot_contacts
        for i in range(2):
            touched[i] |= events.contacts[i]
    assert pairs == {(0, 1)} and touched == [{"robot"}, {"robot"}]


def test_food_is_eaten_on_contact_and_disappears(make_scenario):
    sc = make_scenario("[food]\ncount = 1\n", robots='[[robots]]\nname = "r"\nstart = { x = 0.3, y = 1.0 }')
    world = World(sc, seed=0)
    world.reset()
    world.food_positions[0] = (0.0, 0.0)  # not used: place the food by a seed whose item lies ahead
    for seed in range(100):
        world.reset(seed)
        fx, fy = world.food_positions[0]
        if fx > 0.8 and abs(fy - 1.0) < 0.03:
            break
    else:
        pytest.fail("no seed put the food ahead of the robot")
    world.set_wheels(0, 80, 80)
    eaten = []
    for _ in range(40):
        eaten += world.step().food_eaten
    assert eaten == [(0, 0)] and world.food_left == 0
    assert not world.food_active[0]


def run(seed, steps=200):
    world = World(load_scenario("predator_prey"), seed=seed)
    world.reset()
    rng = np.random.default_rng(seed)
    trace = []
    for _ in range(steps):
        for i in range(2):
            world.set_wheels(i, *rng.integers(-100, 101, 2))
        world.step()
        trace.append((world.poses.copy(), world.ir().readings.copy(), world.camera_frames().copy()))
    return trace


def test_same_seed_same_stream_bit_for_bit():
    a, b = run(4), run(4)
    for (pa, ia, fa), (pb, ib, fb) in zip(a, b):
        assert np.array_equal(pa, pb) and np.array_equal(ia, ib) and np.array_equal(fa, fb)
    c = run(5)
    assert not np.array_equal(a[-1][0], c[-1][0])


def test_reset_builds_a_fresh_world_and_same_seed_same_placement():
    world = World(load_scenario("foraging"), seed=0)
    world.reset(3)
    first = (world.poses.copy(), world.food_positions.copy())
    world.set_wheels(0, 100, 100)
    for _ in range(20):
        world.step()
    world.reset(3)
    assert world.steps == 0 and world.food_left == 7
    assert np.array_equal(first[0], world.poses) and np.array_equal(first[1], world.food_positions)


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda w: pickle.loads(pickle.dumps(w))], ids=["deepcopy", "pickle"])
def test_a_copied_world_goes_on_exactly_as_the_original(clone):
    """Exactly through contacts when copied before the first step; pymunk does not copy
    Chipmunk's contact caches, so a copy taken later matches until the next contact."""
    world = World(load_scenario("oa_obstacles"), seed=0)
    world.reset(2)
    twin = clone(world)
    contacts = 0
    for w in (world, twin):
        for i in range(300):
            w.set_wheels(0, *[(60, 60), (60, 60), (20, 60), (-60, -20)][i % 4])
            contacts += w.step().touched_solid(0)
    assert contacts > 0
    assert np.array_equal(world.poses, twin.poses) and np.array_equal(world.ir().readings, twin.ir().readings)
    later = clone(world)
    assert np.array_equal(world.poses, later.poses) and np.array_equal(world.ir().readings, later.ir().readings)


def test_a_time_step_that_could_tunnel_is_refused(make_scenario):
    sc = make_scenario("[physics]\ndt = 0.2\ncontrol_step = 0.2\n")
    with pytest.raises(ValueError, match="physics.dt"):
        World(sc)


def test_a_robot_taken_out_is_gone_from_physics_ir_and_camera_until_reset(make_scenario):
    from marl_robobo.sim import BlobDetector

    robots = (
        '[[robots]]\nname = "a"\nstart = { x = 0.6, y = 1.0 }\n'
        '[[robots]]\nname = "b"\ncolour = "red"\nstart = { x = 0.95, y = 1.0, heading_deg = 180 }\n'
    )
    world = World(make_scenario(robots=robots), seed=0)
    world.reset()
    red = BlobDetector(("red",))
    front = geometry.IR_NAMES.index("FrontC")

    def seen():
        return np.isfinite(world.ir().distances[0, front]), world.blobs("a", red)["red"] is not None

    assert seen() == (True, True)
    world.take_out("b")
    world.take_out(1)  # twice is once
    assert world.taken_out == {1} and seen() == (False, False)
    where = world.poses[1].copy()
    world.set_wheels("a", 60, 60)
    world.set_wheels("b", 80, 80)
    contacts = set()
    for _ in range(15):
        contacts |= world.step().contacts[0]
    assert world.poses[0, 0] > 1.1 and contacts == set()  # a drove through where b stood
    assert np.array_equal(world.poses[1], where)
    world.reset()
    assert world.taken_out == set() and seen() == (True, True)
