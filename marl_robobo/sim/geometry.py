"""The Robobo's dimensions and the plane geometry shared by physics, sensing and placement.

Figures come from shared reference notes on the Robobo (Mint's Gazebo model for the wheels and
IR poses). Frames: x forward, y left, origin at the centre of the wheel axle; metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WHEEL_RADIUS = 0.03225  # m, Gazebo model
WHEEL_SEPARATION = 0.15045  # m, wheel joints at y = +-0.075225
BODY_FRONT = 0.0803  # m ahead of the axle: where FrontC sits
BODY_BACK = 0.1201  # m behind the axle: where BackC sits
BODY_HALF_WIDTH = 0.08  # m, the width (0.16 m) is not published; inferred
ROBOT_HEIGHT = 0.10  # m of the base; the phone stands above it (camera mount height)

#: The body outline in the robot frame, counter-clockwise.
ROBOT_CORNERS = np.array(
    [
        [BODY_FRONT, -BODY_HALF_WIDTH],
        [BODY_FRONT, BODY_HALF_WIDTH],
        [-BODY_BACK, BODY_HALF_WIDTH],
        [-BODY_BACK, -BODY_HALF_WIDTH],
    ]
)
#: Radius of the circle about the axle that holds the whole body.
ROBOT_RADIUS = float(np.hypot(np.abs(ROBOT_CORNERS[:, 0]), BODY_HALF_WIDTH).max())


@dataclass(frozen=True)
class IRPose:
    name: str
    x: float  # m
    y: float  # m
    yaw: float  # rad, ray direction relative to the heading


#: The eight IR sensors in the order of the course framework's read_irs().
IR_SENSORS: tuple[IRPose, ...] = tuple(
    IRPose(name, x, y, math.radians(yaw))
    for name, x, y, yaw in [
        ("BackL", -0.1055, 0.0308, 150.0),
        ("BackR", -0.1055, -0.0308, -150.0),
        ("FrontL", 0.0727, 0.026, 22.0),
        ("FrontR", 0.0727, -0.026, -22.0),
        ("FrontC", 0.0803, 0.0, 0.0),
        ("FrontRR", 0.0625, -0.0405, -45.0),
        ("BackC", -0.1201, 0.0, 180.0),
        ("FrontLL", 0.0625, 0.0405, 45.0),
    ]
)
IR_NAMES: tuple[str, ...] = tuple(s.name for s in IR_SENSORS)
#: robobopy's keys for the same sensors.
ROBOBOPY_IR_KEYS: dict[str, str] = {
    "BackL": "Back-L", "BackR": "Back-R", "FrontL": "Front-L", "FrontR": "Front-R",
    "FrontC": "Front-C", "FrontRR": "Front-RR", "BackC": "Back-C", "FrontLL": "Front-LL",
}  # fmt: skip


def transform(points: np.ndarray, x: float, y: float, heading: float) -> np.ndarray:
    """Points in a body frame to the world frame."""
    c, s = math.cos(heading), math.sin(heading)
    return np.column_stack((x + c * points[:, 0] - s * points[:, 1], y + s * points[:, 0] + c * points[:, 1]))


def box_corners(cx: float, cy: float, width: float, length: float, angle: float) -> np.ndarray:
    """Corners of a box centred at (cx, cy), counter-clockwise."""
    hw, hl = width / 2, length / 2
    local = np.array([[-hw, -hl], [hw, -hl], [hw, hl], [-hw, hl]])
    return transform(local, cx, cy, angle)


def wall_corners(x1: float, y1: float, x2: float, y2: float, thickness: float) -> np.ndarray:
    """A maze wall from (x1, y1) to (x2, y2) as a box of the given thickness."""
    length = math.hypot(x2 - x1, y2 - y1)
    angle = math.atan2(y2 - y1, x2 - x1)
    return box_corners((x1 + x2) / 2, (y1 + y2) / 2, length, thickness, angle)


def robot_outline(x: float, y: float, heading: float) -> np.ndarray:
    return transform(ROBOT_CORNERS, x, y, heading)


@dataclass(frozen=True)
class Circle:
    x: float
    y: float
    radius: float


def spec_outline(spec) -> np.ndarray | Circle:
    """The footprint of a box, cylinder or maze wall record: polygon corners or a circle."""
    from marl_robobo.sim.scenario import BoxSpec, CylinderSpec

    if isinstance(spec, BoxSpec):
        return box_corners(spec.x, spec.y, spec.width, spec.length, spec.angle)
    if isinstance(spec, CylinderSpec):
        return Circle(spec.x, spec.y, spec.radius)
    return wall_corners(spec.x1, spec.y1, spec.x2, spec.y2, spec.thickness)


def inside_arena(shape: np.ndarray | Circle, width: float, length: float, margin: float = 0.0) -> bool:
    """Whether a polygon or circle lies fully inside [margin, width - margin] x [margin, length - margin]."""
    if isinstance(shape, Circle):
        lo = np.array([shape.x - shape.radius, shape.y - shape.radius])
        hi = np.array([shape.x + shape.radius, shape.y + shape.radius])
    else:
        lo, hi = shape.min(axis=0), shape.max(axis=0)
    eps = 1e-9
    return bool(lo[0] >= margin - eps and lo[1] >= margin - eps and hi[0] <= width - margin + eps and hi[1] <= length - margin + eps)


def point_polygon_distance(px: float, py: float, corners: np.ndarray) -> float:
    """Distance from a point to a convex polygon; zero inside it."""
    a = corners
    b = np.roll(corners, -1, axis=0)
    edge = b - a
    rel = np.array([px, py]) - a
    t = np.clip((rel * edge).sum(axis=1) / (edge * edge).sum(axis=1), 0.0, 1.0)
    nearest = a + t[:, None] * edge
    dist = float(np.hypot(*(np.array([px, py]) - nearest).T).min())
    cross = edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]
    inside = bool(np.all(cross >= 0) or np.all(cross <= 0))
    return 0.0 if inside else dist


def outside(points: np.ndarray, shape: np.ndarray | Circle) -> np.ndarray:
    """Which of the (P, 2) points lie strictly outside a shape's footprint (a convex polygon
    or a circle): :func:`clearance` > 0, for many points at once."""
    px, py = points[:, 0], points[:, 1]
    if isinstance(shape, Circle):
        return np.hypot(px - shape.x, py - shape.y) - shape.radius > 0
    a, b = shape, np.roll(shape, -1, axis=0)
    edge = b - a  # (E, 2)
    rx, ry = px[:, None] - a[:, 0], py[:, None] - a[:, 1]  # (P, E)
    cross = edge[:, 0] * ry - edge[:, 1] * rx
    inside = np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)
    t = np.clip((rx * edge[:, 0] + ry * edge[:, 1]) / (edge * edge).sum(axis=1), 0.0, 1.0)
    dist = np.hypot(px[:, None] - (a[:, 0] + t * edge[:, 0]), py[:, None] - (a[:, 1] + t * edge[:, 1])).min(axis=1)
    return ~inside & (dist > 0)


def clearance(px: float, py: float, shape: np.ndarray | Circle) -> float:
    """Distance from a point to the boundary of a shape's footprint (zero inside)."""
    if isinstance(shape, Circle):
        return max(0.0, math.hypot(px - shape.x, py - shape.y) - shape.radius)
    return point_polygon_distance(px, py, shape)


def polygons_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test for two convex polygons."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.column_stack((-edges[:, 1], edges[:, 0]))
        pa, pb = a @ normals.T, b @ normals.T
        if np.any((pa.max(axis=0) < pb.min(axis=0)) | (pb.max(axis=0) < pa.min(axis=0))):
            return False
    return True


def polygon_circle_overlap(poly: np.ndarray, circle: Circle) -> bool:
    return point_polygon_distance(circle.x, circle.y, poly) < circle.radius


def obstacle_outlines(scenario) -> list[np.ndarray | Circle]:
    return [spec_outline(s) for s in (*scenario.boxes, *scenario.cylinders, *scenario.maze)]


def hits_obstacle(outline: np.ndarray, scenario) -> bool:
    """Whether a polygon overlaps any obstacle or maze wall of the scenario."""
    for shape in obstacle_outlines(scenario):
        hit = polygon_circle_overlap(outline, shape) if isinstance(shape, Circle) else polygons_overlap(outline, shape)
        if hit:
            return True
    return False
