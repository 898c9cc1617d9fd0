"""Procedural maps: seeded, deterministic arenas of walls at any angle, posts, crates,
corridors and wedge-shaped pockets, with guarantees a learned table can be judged on.

A scenario whose ``[generator]`` table is set gets a fresh map at every reset: the world draws
one map seed from its generator (in ``[seed_start, seed_start + maps)``) and builds the map of
that seed, so the same seed gives the same map, and scenarios over disjoint seed ranges
(training's and a held-out set's) never share a map. :func:`fixed_map` gives the map of one
seed as an ordinary scenario.

What every generated map guarantees (:func:`map_problems` checks it):

- every obstacle lies inside the arena;
- any two obstacles, and any obstacle and the arena's walls, are at least ``min_gap`` apart
  (a pocket's two arms are one obstacle, the pocket its concavity), as are an obstacle and a
  robot's fixed start pose;
- hence every free region is reachable: the floor a robot's centre can reach (everywhere at
  least the robot's radius from every obstacle) is one connected region.

Obstacles are placed largest first by rejection sampling; one that cannot be placed within
``attempts`` draws is left out (the map is then sparser than asked, never wrong).
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from marl_robobo.sim import geometry
from marl_robobo.sim.scenario import BoxSpec, CylinderSpec, GeneratorSpec, MazeWallSpec, Scenario

RESOLUTION = 0.01  # m per pixel of the occupancy image the checks use
HELD_OUT_START = 1_000_000  # map seeds from here on are never drawn in training: the held-out maps
THIN = 0.06  # m, the thickness of a generated wall (thinner lets a fast robot tunnel through in one substep)


class _Canvas:
    """The arena as an occupancy image: obstacles painted in, distances to them at hand."""

    def __init__(self, width: float, length: float):
        self.width, self.length = width, length
        self.shape = (int(math.ceil(length / RESOLUTION)), int(math.ceil(width / RESOLUTION)))
        self.occupied = np.zeros(self.shape, np.uint8)
        self._distance: np.ndarray | None = None

    def mask(self, outlines) -> np.ndarray:
        """The pixels of one obstacle (several outlines: a pocket's two arms)."""
        image = np.zeros(self.shape, np.uint8)
        for outline in outlines:
            if isinstance(outline, geometry.Circle):
                centre = (int(round(outline.x / RESOLUTION)), int(round(outline.y / RESOLUTION)))
                cv2.circle(image, centre, max(1, int(round(outline.radius / RESOLUTION))), 1, -1)
            else:
                cv2.fillPoly(image, [np.round(outline / RESOLUTION).astype(np.int32)], 1)
        return image.astype(bool)

    def distance(self) -> np.ndarray:
        """Distance (m) of every pixel to the nearest obstacle or arena wall."""
        if self._distance is None:
            free = (self.occupied == 0).astype(np.uint8)
            free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = 0  # the arena's walls
            self._distance = cv2.distanceTransform(free, cv2.DIST_L2, 5) * RESOLUTION
        return self._distance

    def clear_at(self, record, gap: float) -> bool:
        """Whether the centre of a post, crate or wall is at least ``gap`` from every obstacle."""
        x, y = ((record.x1 + record.x2) / 2, (record.y1 + record.y2) / 2) if isinstance(record, MazeWallSpec) else (record.x, record.y)
        i, j = min(int(y / RESOLUTION), self.shape[0] - 1), min(int(x / RESOLUTION), self.shape[1] - 1)
        return float(self.distance()[i, j]) >= gap

    def fits(self, mask: np.ndarray, gap: float) -> bool:
        return bool(mask.any()) and float(self.distance()[mask].min()) >= gap + 1.5 * RESOLUTION

    def add(self, mask: np.ndarray) -> None:
        self.occupied[mask] = 1
        self._distance = None


def _inside(outlines, width: float, length: float, gap: float) -> bool:
    return all(geometry.inside_arena(o, width, length, gap) for o in outlines)


def _draw(spec: GeneratorSpec, kind: str, rng: np.random.Generator, width: float, length: float) -> tuple[list, list]:
    """One candidate obstacle of ``kind``: its records and their outlines."""
    x, y = rng.uniform(0.0, width), rng.uniform(0.0, length)
    angle = rng.uniform(0.0, math.pi)
    if kind == "post":
        record = CylinderSpec(x=x, y=y, radius=float(rng.uniform(spec.post_radius_min, spec.post_radius_max)), colour="blue")
        return [record], [geometry.spec_outline(record)]
    if kind == "crate":
        crate_width, crate_length = rng.uniform(spec.crate_min, spec.crate_max, size=2)
        record = BoxSpec(x=x, y=y, width=float(crate_width), length=float(crate_length), angle_deg=math.degrees(angle), colour="blue")
        return [record], [geometry.spec_outline(record)]
    if kind == "wall":
        half = rng.uniform(spec.wall_min, spec.wall_max) / 2
        dx, dy = half * math.cos(angle), half * math.sin(angle)
        record = MazeWallSpec(x1=x - dx, y1=y - dy, x2=x + dx, y2=y + dy, thickness=THIN)
        return [record], [geometry.spec_outline(record)]
    if kind == "pocket":  # the apex at (x, y), the arms opening towards `angle`
        heading = rng.uniform(-math.pi, math.pi)
        spread = math.radians(rng.uniform(spec.pocket_angle_min, spec.pocket_angle_max)) / 2
        records = [MazeWallSpec(x1=x, y1=y, x2=x + spec.pocket_arm * math.cos(heading + s), y2=y + spec.pocket_arm * math.sin(heading + s),
                                thickness=THIN) for s in (-spread, spread)]  # fmt: skip
        return records, [geometry.spec_outline(r) for r in records]
    if kind == "corridor":  # two parallel walls, corridor_width apart
        half = rng.uniform(spec.corridor_length_min, spec.corridor_length_max) / 2
        dx, dy = half * math.cos(angle), half * math.sin(angle)
        off = (spec.corridor_width + THIN) / 2
        nx, ny = -math.sin(angle) * off, math.cos(angle) * off
        records = [MazeWallSpec(x1=x - dx + s * nx, y1=y - dy + s * ny, x2=x + dx + s * nx, y2=y + dy + s * ny, thickness=THIN)
                   for s in (-1, 1)]  # fmt: skip
        return records, [geometry.spec_outline(r) for r in records]
    raise ValueError(f"unknown obstacle kind {kind!r}")


#: Placed in this order, the largest first; a corridor's two walls are two obstacles.
KINDS = ("corridor", "pocket", "wall", "crate", "post")


def generate(spec: GeneratorSpec, template: Scenario, map_seed: int) -> Scenario:
    """The map of ``map_seed``: ``template`` with the generated obstacles added to its own, and
    no generator (an ordinary scenario, named ``<name>#<seed>``)."""
    rng = np.random.default_rng([map_seed, 7919])
    arena = template.arena
    canvas = _Canvas(arena.width, arena.length)
    for shape in geometry.obstacle_outlines(template):
        canvas.add(canvas.mask([shape]))
    for robot in template.robots:  # keep the fixed start poses clear
        if robot.start is not None:
            canvas.add(canvas.mask([geometry.robot_outline(robot.start.x, robot.start.y, robot.start.heading)]))
    added = {"boxes": [], "cylinders": [], "maze": []}
    counts = {"corridor": spec.corridors, "pocket": spec.pockets, "wall": spec.walls, "crate": spec.crates, "post": spec.posts}
    for kind in KINDS:
        for _ in range(counts[kind]):
            for _ in range(spec.attempts):
                records, outlines = _draw(spec, kind, rng, arena.width, arena.length)
                if not _inside(outlines, arena.width, arena.length, spec.min_gap):
                    continue
                if kind in ("post", "crate", "wall") and not canvas.clear_at(records[0], spec.min_gap):
                    continue  # its centre, a point of it, is already too near: no need to paint it
                pieces = [canvas.mask([o]) for o in outlines] if kind == "corridor" else [canvas.mask(outlines)]
                if not all(canvas.fits(p, spec.min_gap) for p in pieces):
                    continue
                if kind == "corridor" and _gap(pieces[0], pieces[1]) < spec.min_gap:
                    continue
                for piece in pieces:
                    canvas.add(piece)
                for record in records:
                    added["cylinders" if isinstance(record, CylinderSpec) else "boxes" if isinstance(record, BoxSpec) else "maze"].append(record)
                break
    return dataclasses.replace(
        template, name=f"{template.name}#{map_seed}", generator=None, boxes=(*template.boxes, *added["boxes"]),
        cylinders=(*template.cylinders, *added["cylinders"]), maze=(*template.maze, *added["maze"]),
    )  # fmt: skip


def _distance_to(mask: np.ndarray) -> np.ndarray:
    """Distance (m) of every pixel to an obstacle's pixel mask."""
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5) * RESOLUTION


def _gap(a: np.ndarray, b: np.ndarray) -> float:
    """The distance (m) between two obstacles' pixel masks."""
    return float(_distance_to(a)[b].min())


def draw_map(template: Scenario, rng: np.random.Generator) -> Scenario:
    """A fresh map for a reset: one map seed drawn from ``rng`` in the generator's range."""
    spec = template.generator
    return generate(spec, template, spec.seed_start + int(rng.integers(spec.maps)))


def fixed_map(template: Scenario, map_seed: int) -> Scenario:
    """The map of one seed as an ordinary scenario (for a held-out evaluation map by map)."""
    if template.generator is None:
        raise ValueError(f"{template.source}: scenario {template.name!r} has no [generator] table")
    return generate(template.generator, template, map_seed)


def held_out_maps(template: Scenario, count: int = 20) -> list[Scenario]:
    """``count`` maps of a generated scenario that no training on it ever draws: the map seeds
    from :data:`HELD_OUT_START` on (a training range must end before it)."""
    return [fixed_map(template, HELD_OUT_START + k) for k in range(count)]


def map_problems(scenario: Scenario, min_gap: float) -> list[str]:
    """What breaks a generated map's guarantees (none: it keeps them): an obstacle outside the
    arena, two obstacles (or an obstacle and a wall) closer than ``min_gap``, floor a robot's
    centre can reach split into more than one region."""
    arena = scenario.arena
    canvas = _Canvas(arena.width, arena.length)
    groups = _obstacle_groups(scenario)
    problems = [f"obstacle {k} leaves the arena" for k, outlines in enumerate(groups) if not _inside(outlines, arena.width, arena.length, 0.0)]
    masks = [canvas.mask(outlines) for outlines in groups]
    border = np.zeros(canvas.shape, bool)
    border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
    tolerance = 2 * RESOLUTION  # the images' pixels
    for k, mask in enumerate(masks):
        near = _distance_to(mask)
        if float(near[border].min()) < min_gap - tolerance:
            problems.append(f"obstacle {k} is {float(near[border].min()):.3f} m from the arena's wall")
        for j in range(k):
            gap = float(near[masks[j]].min())
            if gap < min_gap - tolerance:
                problems.append(f"obstacles {j} and {k} are {gap:.3f} m apart")
    for mask in masks:
        canvas.add(mask)
    reach = (canvas.distance() >= geometry.ROBOT_RADIUS).astype(np.uint8)
    regions, _ = cv2.connectedComponents(reach, connectivity=8)
    if regions - 1 != 1:
        problems.append(f"the floor a robot can reach is {regions - 1} regions")
    return problems


def _obstacle_groups(scenario: Scenario) -> list[list]:
    """Each obstacle's outlines; the two arms of a pocket (walls sharing an end) are one."""
    walls = list(scenario.maze)
    groups, used = [], set()
    for i, wall in enumerate(walls):
        if i in used:
            continue
        group = [geometry.spec_outline(wall)]
        for j in range(i + 1, len(walls)):
            other = walls[j]
            if j not in used and {(wall.x1, wall.y1), (wall.x2, wall.y2)} & {(other.x1, other.y1), (other.x2, other.y2)}:
                group.append(geometry.spec_outline(other))
                used.add(j)
        groups.append(group)
    groups += [[geometry.spec_outline(s)] for s in (*scenario.boxes, *scenario.cylinders)]
    return groups


def with_held_out(names, count: int) -> list[str]:
    """Scenario names with each procedural one replaced by its first ``count`` held-out maps
    (``NAME#SEED``); fixed scenarios stay as they are. ``count`` 0 changes nothing."""
    from marl_robobo.sim.scenario import load_scenario

    expanded = []
    for name in names:
        if count and "#" not in str(name) and load_scenario(name).generator is not None:
            expanded += [f"{name}#{HELD_OUT_START + k}" for k in range(count)]
        else:
            expanded.append(name)
    return expanded
