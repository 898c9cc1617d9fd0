"""Random placement of robots and food on free floor, drawn from the world's generator."""

from __future__ import annotations

import math

import numpy as np

from marl_robobo.sim import geometry
from marl_robobo.sim.scenario import Scenario, ScenarioError

MAX_TRIES = 2000  # rejection-sampling attempts per item


class PlacementError(RuntimeError):
    """No free spot was found for an item."""


def robot_poses(scenario: Scenario, rng: np.random.Generator) -> list[tuple[float, float, float]]:
    """Start poses (x, y, heading) for every robot: fixed ones as written, the rest at random."""
    arena = scenario.arena
    poses: list[tuple[float, float, float] | None] = [
        (r.start.x, r.start.y, r.start.heading) if r.start is not None else None for r in scenario.robots
    ]
    for i, pose in enumerate(poses):
        if pose is not None:
            continue
        for _ in range(MAX_TRIES):
            x = rng.uniform(geometry.ROBOT_RADIUS, arena.width - geometry.ROBOT_RADIUS)
            y = rng.uniform(geometry.ROBOT_RADIUS, arena.length - geometry.ROBOT_RADIUS)
            heading = rng.uniform(-math.pi, math.pi)
            outline = geometry.robot_outline(x, y, heading)
            crowded = any(p is not None and math.hypot(x - p[0], y - p[1]) < 2 * geometry.ROBOT_RADIUS for p in poses)
            if not crowded and not geometry.hits_obstacle(outline, scenario):
                poses[i] = (x, y, heading)
                break
        else:
            raise PlacementError(f"{scenario.source}: no free start pose for robot {scenario.robots[i].name!r}")
    return poses  # type: ignore[return-value]


def food_positions(
    scenario: Scenario, rng: np.random.Generator, robots: list[tuple[float, float, float]], count: int | None = None
) -> np.ndarray:
    """Positions for the food: fully inside the arena, clear of obstacles, robots and each other."""
    food = scenario.food
    count = food.count if count is None else count
    arena = scenario.arena
    margin = food.radius + food.clearance
    obstacles = geometry.obstacle_outlines(scenario)
    bodies = [geometry.robot_outline(*pose) for pose in robots]
    placed: list[tuple[float, float]] = []
    for _ in range(count):
        for _ in range(MAX_TRIES):
            x = rng.uniform(margin, arena.width - margin)
            y = rng.uniform(margin, arena.length - margin)
            if all(geometry.clearance(x, y, s) >= margin for s in obstacles) and all(
                geometry.point_polygon_distance(x, y, b) >= margin for b in bodies
            ) and all(math.hypot(x - fx, y - fy) >= food.radius + margin for fx, fy in placed):
                placed.append((x, y))
                break
        else:
            raise PlacementError(f"{scenario.source}: could not place food item {len(placed) + 1} of {count}")
    return np.array(placed, dtype=float).reshape(-1, 2)


def check_food_fits(scenario: Scenario) -> None:
    """Fail early, naming the key, when a scenario's food cannot be placed."""
    rng = np.random.default_rng(0)
    try:
        food_positions(scenario, rng, robot_poses(scenario, rng))
    except PlacementError as err:
        raise ScenarioError(
            scenario.source, "food.count", "a number of items that fits on the free floor", scenario.food.count
        ) from err
