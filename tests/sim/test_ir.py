"""IR sensing: distances against analytic geometry, the response models, noise."""

import math

import numpy as np
import pytest

from marl_robobo.sim import IR_NAMES, World
from marl_robobo.sim.geometry import IR_SENSORS
from marl_robobo.sim.sensors import SIM_EXPONENT, SIM_GAIN, hardware_curve, read_reference

FRONT_C = IR_NAMES.index("FrontC")
BACK_C = IR_NAMES.index("BackC")


def world_with(make_scenario, body="", x=1.0, y=1.0, heading=0.0, **ir):
    ir_table = "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in ir.items())
    sc = make_scenario(
        body + ("\n[ir]\n" + ir_table if ir else ""),
        robots=f'[[robots]]\nname = "r"\nstart = {{ x = {x}, y = {y}, heading_deg = {heading} }}',
    )
    world = World(sc, seed=0)
    world.reset()
    return world


@pytest.mark.parametrize("gap", [0.02, 0.05, 0.11, 0.17])
def test_front_ray_reads_the_distance_to_a_wall_ahead(make_scenario, gap):
    # The arena's east wall is at x = 2.0; FrontC sits 0.0803 m ahead of the axle.
    x = 2.0 - gap - IR_SENSORS[FRONT_C].x
    world = world_with(make_scenario, x=x, fan_rays=1)
    assert world.ir().distances[0, FRONT_C] == pytest.approx(gap, abs=1e-3)


def test_every_sensor_reads_a_box_placed_on_its_axis(make_scenario):
    for j, sensor in enumerate(IR_SENSORS):
        # Put a box face perpendicular to the sensor's ray, 0.08 m along it.
        gap, heading = 0.08, 0.3
        sx = 1.0 + math.cos(heading) * sensor.x - math.sin(heading) * sensor.y
        sy = 1.0 + math.sin(heading) * sensor.x + math.cos(heading) * sensor.y
        yaw = heading + sensor.yaw
        cx, cy = sx + (gap + 0.05) * math.cos(yaw), sy + (gap + 0.05) * math.sin(yaw)
        box = f"[[boxes]]\nx = {cx}\ny = {cy}\nwidth = 0.1\nlength = 0.3\nangle_deg = {math.degrees(yaw)}\n"
        world = world_with(make_scenario, box, heading=math.degrees(heading), fan_rays=1)
        assert world.ir().distances[0, j] == pytest.approx(gap, abs=1e-3), sensor.name


def test_cylinder_distance(make_scenario):
    world = world_with(make_scenario, "[[cylinders]]\nx = 1.5\ny = 1.0\nradius = 0.1\n", x=1.25, fan_rays=1)
    assert world.ir().distances[0, FRONT_C] == pytest.approx(1.5 - 0.1 - 1.25 - IR_SENSORS[FRONT_C].x, abs=1e-3)


def test_nothing_in_range_reads_zero_and_infinite_distance(make_scenario):
    world = world_with(make_scenario)
    ir = world.ir()
    assert np.all(np.isinf(ir.distances)) and np.all(ir.readings == 0)


def test_simulation_response_is_the_sum_over_the_fan(make_scenario):
    gap = 0.06
    world = world_with(make_scenario, x=2.0 - gap - IR_SENSORS[FRONT_C].x, fan_rays=3, fan_deg=10.0)
    reading = world.ir().readings[0, FRONT_C]
    # A flat wall: the side rays of the fan travel gap / cos(5 deg).
    expected = SIM_GAIN * gap**-SIM_EXPONENT + 2 * SIM_GAIN * (gap / math.cos(math.radians(5))) ** -SIM_EXPONENT
    assert reading == pytest.approx(expected, rel=1e-3)


def test_reading_grows_as_the_wall_comes_closer(make_scenario):
    readings = [
        world_with(make_scenario, x=2.0 - gap - IR_SENSORS[FRONT_C].x).ir().readings[0, FRONT_C]
        for gap in (0.18, 0.12, 0.06, 0.02)
    ]
    assert all(a < b for a, b in zip(readings, readings[1:]))


def test_hardware_response_matches_the_recorded_robot():
    curve = hardware_curve()
    hw = read_reference("FrontC_readings_hardware.txt")
    assert curve.floor.tolist() == hw[0].tolist()  # idle floor per sensor
    assert 1.5 < curve.exponent < 6 and curve.peak >= hw.max()
    # At the closest recorded line (about 7 cm) the fit is within 25 % of the robot's reading.
    sim = read_reference("FrontC_readings_simulation.txt")[-1, FRONT_C]
    d = (sim / (16 * SIM_GAIN)) ** (-1 / SIM_EXPONENT)
    nearest = np.full((1, 8), np.inf)
    nearest[0, FRONT_C] = d
    fitted = curve(nearest)[0]
    assert fitted[FRONT_C] == pytest.approx(hw[-1, FRONT_C], rel=0.25)
    assert np.delete(fitted, FRONT_C).tolist() == np.delete(curve.floor, FRONT_C).tolist()  # nothing else in range


def test_hardware_response_in_the_world_is_integer_and_floored(make_scenario):
    world = world_with(make_scenario, x=2.0 - 0.05 - IR_SENSORS[FRONT_C].x, response="hardware")
    readings = world.ir().readings[0]
    assert np.all(readings == np.rint(readings))
    assert readings[BACK_C] == hardware_curve().floor[BACK_C]
    assert readings[FRONT_C] > 200


def test_noise_comes_from_the_world_generator(make_scenario):
    def readings(seed):
        world = world_with(make_scenario, x=1.8, noise_std=2.0)
        world.reset(seed)
        return world.ir().readings

    assert np.array_equal(readings(5), readings(5))
    assert not np.array_equal(readings(5), readings(6))
    assert readings(5).std() > 0


def test_ir_ignores_food_unless_the_scenario_says_so(make_scenario):
    # A robot in the middle of the arena, far from every wall, among 60 food items.
    food = "[food]\ncount = 60\nradius = 0.03\nclearance = 0.0\n{}"
    for visible, seen in (("false", False), ("true", True)):
        world = World(make_scenario(food.format(f"ir_visible = {visible}")), seed=3)
        hits = 0
        for seed in range(10):
            world.reset(seed)
            hits += np.isfinite(world.ir().distances).sum()
        assert (hits > 0) == seen
