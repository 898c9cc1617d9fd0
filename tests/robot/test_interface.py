"""The simulated Robobo behind the IRobobo interface."""

import numpy as np
import pytest

from marl_robobo.robot import IRobobo, SimRobobo
from marl_robobo.sim import World, load_scenario


def test_sim_robobo_moves_reads_and_reports_its_pose():
    world = World(load_scenario("oa_walls"), seed=0)
    world.reset()
    robot = SimRobobo(world)
    assert isinstance(robot, IRobobo)
    x0, y0, _ = robot.pose()
    robot.move(50, 50, 1000)
    x1, y1, _ = robot.pose()
    assert np.hypot(x1 - x0, y1 - y0) == pytest.approx(0.195, rel=0.1) or len(world.events.contacts[0]) > 0
    assert len(robot.read_irs()) == 8
    assert robot.read_image_front().shape == (48, 64, 3)
    assert robot.read_wheels() == pytest.approx((0.195, 0.195))
    robot.stop()
    assert robot.read_wheels() == (0.0, 0.0)
    with pytest.raises(ValueError):
        robot.move(10, 10, -5)
