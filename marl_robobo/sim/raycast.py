"""Batched ray casting for the IR sensors and the camera, compiled with numba.

The scene is flat arrays: polygon edges and circles, each pointing at an object row that holds
the object's colour, height, whether IR sees it and whether it is still there (eaten food is
not). One call casts every ray of every robot, which is what makes full sensing cheap; a
pymunk segment query per ray from Python costs more than the whole step budget.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# A ray that starts inside a shape still reads the surface, at distance zero: contact is
# resolved at the physics substeps, so a robot's body, and the sensors on its outline, can
# dent a wall by up to one substep of travel (under 2.5 cm by the time-step rule). A hit this
# far behind a sensor lies inside the robot's own body, where nothing else can be.
_INSIDE_TOLERANCE = 0.03  # m
_SHADE_PER_METRE = 0.15  # light falls off with distance in the camera image
_AMBIENT = 0.55  # share of a surface's colour it keeps when seen edge-on


@njit(cache=True)
def _ray_segment(ox, oy, dx, dy, x1, y1, x2, y2):
    """Distance along a unit ray to an edge of a counter-clockwise outline, and the cosine of
    the angle between the ray and the edge's normal; (inf, 0) when the ray does not enter
    the shape through this edge. An edge the ray would leave the shape by is never the
    nearest hit of a closed convex outline, so it is skipped before any division."""
    ex = x2 - x1
    ey = y2 - y1
    den = dx * ey - dy * ex  # < 0: the ray crosses the edge from outside to inside
    if den > -1e-12:
        return np.inf, 0.0
    ax = x1 - ox
    ay = y1 - oy
    t = (ax * ey - ay * ex) / den
    u = (ax * dy - ay * dx) / den
    if u < 0.0 or u > 1.0 or t < -_INSIDE_TOLERANCE:
        return np.inf, 0.0
    return max(t, 0.0), -den / math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def _ray_circle(ox, oy, dx, dy, cx, cy, r):
    fx = ox - cx
    fy = oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    if disc < 0.0:
        return np.inf, 0.0
    s = math.sqrt(disc)
    t = -b - s
    if t < -_INSIDE_TOLERANCE:
        if c <= 0.0:  # the origin is inside the circle
            return 0.0, 1.0
        return np.inf, 0.0
    t = max(t, 0.0)
    hx = ox + t * dx - cx
    hy = oy + t * dy - cy
    facing = abs(hx * dx + hy * dy) / r
    return t, facing


@njit(cache=True)
def _segment_distance(px, py, x1, y1, x2, y2):
    """Distance from a point to a segment."""
    ex = x2 - x1
    ey = y2 - y1
    length2 = ex * ex + ey * ey
    u = 0.0 if length2 == 0.0 else min(max(((px - x1) * ex + (py - y1) * ey) / length2, 0.0), 1.0)
    dx = x1 + u * ex - px
    dy = y1 + u * ey - py
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _nearest_solid(ox, oy, dx, dy, edges, near_edges, n_edges, circles, near_circles, n_circles):
    best = np.inf
    for m in range(n_edges):
        k = near_edges[m]
        t, _ = _ray_segment(ox, oy, dx, dy, edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3])
        if t < best:
            best = t
    for m in range(n_circles):
        k = near_circles[m]
        t, _ = _ray_circle(ox, oy, dx, dy, circles[k, 0], circles[k, 1], circles[k, 2])
        if t < best:
            best = t
    return best


@njit(cache=True)
def cast_ir(
    poses, robot_obj, sensors, fan, ir_range, gain, exponent, min_distance,
    edges, edge_obj, circles, circle_obj, obj_ir, obj_active, readings, nearest,
):  # fmt: skip
    """Cast every IR ray of every robot; write each sensor's reading and nearest distance.

    poses (N, 3) x, y, heading; sensors (S, 3) x, y, yaw in the robot frame; fan (F,) ray
    offsets. The reading is the simulated response, the sum over the fan of
    ``gain * max(d, min_distance) ** -exponent`` for rays that hit within range; the
    distance is the nearest hit, inf where nothing is in range. Each robot's rays are only
    tested against the edges and circles that come within their reach of it.
    """
    reach = _INSIDE_TOLERANCE + ir_range
    mount = 0.0
    for j in range(sensors.shape[0]):
        mount = max(mount, math.sqrt(sensors[j, 0] ** 2 + sensors[j, 1] ** 2))
    reach += mount
    near_edges = np.empty(edges.shape[0], dtype=np.int64)
    near_circles = np.empty(circles.shape[0], dtype=np.int64)
    for i in range(poses.shape[0]):
        x, y, h = poses[i, 0], poses[i, 1], poses[i, 2]
        n_edges = 0
        for k in range(edges.shape[0]):
            o = edge_obj[k]
            if o != robot_obj[i] and obj_active[o] and obj_ir[o]:
                if _segment_distance(x, y, edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]) <= reach:
                    near_edges[n_edges] = k
                    n_edges += 1
        n_circles = 0
        for k in range(circles.shape[0]):
            o = circle_obj[k]
            if o != robot_obj[i] and obj_active[o] and obj_ir[o]:
                if math.sqrt((circles[k, 0] - x) ** 2 + (circles[k, 1] - y) ** 2) - circles[k, 2] <= reach:
                    near_circles[n_circles] = k
                    n_circles += 1
        c, s = math.cos(h), math.sin(h)
        for j in range(sensors.shape[0]):
            sx = x + c * sensors[j, 0] - s * sensors[j, 1]
            sy = y + s * sensors[j, 0] + c * sensors[j, 1]
            total = 0.0
            best = np.inf
            for f in range(fan.shape[0]):
                a = h + sensors[j, 2] + fan[f]
                d = _nearest_solid(sx, sy, math.cos(a), math.sin(a), edges, near_edges, n_edges, circles, near_circles, n_circles)
                if d <= ir_range:
                    total += gain * max(d, min_distance) ** -exponent
                    best = min(best, d)
            readings[i, j] = total
            nearest[i, j] = best


@njit(cache=True)
def _image_row(depth, dz, cos_tilt, sin_tilt, focal, cy):
    """Row (float, pixels from the top) where a point at horizontal depth and height dz projects."""
    forward = depth * cos_tilt - dz * sin_tilt
    up = depth * sin_tilt + dz * cos_tilt
    if forward <= 1e-6:
        return -1e9 if up > 0.0 else 1e9
    return cy - focal * up / forward


@njit(cache=True)
def _draw_span(out, zbuf, i, col, depth, top, bottom, r, g, b):
    brightest = max(r, g, b)
    if brightest > 255.0:  # an over-exposed colour saturates at its own hue
        r, g, b = r * 255.0 / brightest, g * 255.0 / brightest, b * 255.0 / brightest
    height = out.shape[1]
    r0 = max(0, int(math.ceil(top - 0.5)))
    r1 = min(height, int(math.ceil(bottom - 0.5)))
    for row in range(r0, r1):
        if depth < zbuf[col, row]:
            zbuf[col, row] = depth
            out[i, row, col, 0] = b
            out[i, row, col, 1] = g
            out[i, row, col, 2] = r


@njit(cache=True)
def _column(fwd, lat, focal, half_width):
    """Image column (float) of a point at camera coordinates forward, left."""
    return half_width - focal * lat / fwd


@njit(cache=True)
def _segment_columns(ox, oy, c, s, x1, y1, x2, y2, focal, width):
    """Columns [c0, c1] a segment can cover in an image, or c0 > c1 when it is out of view."""
    f1 = (x1 - ox) * c + (y1 - oy) * s
    l1 = -(x1 - ox) * s + (y1 - oy) * c
    f2 = (x2 - ox) * c + (y2 - oy) * s
    l2 = -(x2 - ox) * s + (y2 - oy) * c
    near = 1e-4
    if f1 < near and f2 < near:
        return 1, 0
    if f1 < near:  # clip the part behind the camera
        k = (near - f2) / (f1 - f2)
        f1, l1 = near, l2 + k * (l1 - l2)
    elif f2 < near:
        k = (near - f1) / (f2 - f1)
        f2, l2 = near, l1 + k * (l2 - l1)
    a = _column(f1, l1, focal, width / 2.0)
    b = _column(f2, l2, focal, width / 2.0)
    lo = min(a, b)
    hi = max(a, b)
    if hi < -1.0 or lo > width + 1.0:
        return 1, 0
    return max(0, int(math.floor(lo)) - 1), min(width - 1, int(math.floor(hi)) + 1)


@njit(cache=True)
def _circle_columns(ox, oy, c, s, cx, cy, r, focal, width):
    fwd = (cx - ox) * c + (cy - oy) * s
    lat = -(cx - ox) * s + (cy - oy) * c
    dist = math.sqrt(fwd * fwd + lat * lat)
    if fwd < -r:
        return 1, 0
    if dist <= r:
        return 0, width - 1
    centre = math.atan2(lat, fwd)
    half = math.asin(r / dist)
    left = min(centre + half, 1.5)  # angles: positive to the left, clipped short of +-90 deg
    right = max(centre - half, -1.5)
    if left <= right:
        return 1, 0
    a = width / 2.0 - focal * math.tan(left)
    b = width / 2.0 - focal * math.tan(right)
    if b < -1.0 or a > width + 1.0:
        return 1, 0
    return max(0, int(math.floor(a)) - 1), min(width - 1, int(math.floor(b)) + 1)


@njit(cache=True)
def render_cameras(
    poses, robot_obj, mount_x, mount_height, tilt, focal, max_range, column_angles, background,
    edges, edge_obj, circles, circle_obj, obj_colour, obj_height, obj_active, out,
):  # fmt: skip
    """Render a first-person BGR image for every robot, column by column.

    Each column casts one ray; every object it crosses is drawn as a vertical span from the
    floor to the object's height, in perspective, nearer spans hiding farther ones (a depth
    buffer per column). ``background`` (H, W, 3) is the image of the empty floor and sky.
    Each edge and circle is tested only against the columns its outline can cover.
    """
    height = out.shape[1]
    width = out.shape[2]
    cy = height / 2.0
    ct, st = math.cos(tilt), math.sin(tilt)
    zbuf = np.empty((width, height))
    background_flat = background.reshape(-1)
    col_dx = np.empty(width)
    col_dy = np.empty(width)
    col_cos = np.cos(column_angles)
    col_sin = np.sin(column_angles)
    n_edges = edges.shape[0]
    for i in range(poses.shape[0]):
        x, y, h = poses[i, 0], poses[i, 1], poses[i, 2]
        c, s = math.cos(h), math.sin(h)
        ox = x + c * mount_x
        oy = y + s * mount_x
        skip = robot_obj[i]
        for col in range(width):  # the ray of each column, in the world frame
            col_dx[col] = c * col_cos[col] - s * col_sin[col]
            col_dy[col] = s * col_cos[col] + c * col_sin[col]
        zbuf.fill(np.inf)
        flat = out[i].reshape(-1)
        for p in range(flat.shape[0]):
            flat[p] = background_flat[p]
        for k in range(n_edges + circles.shape[0]):
            if k < n_edges:
                o = edge_obj[k]
                if o == skip or not obj_active[o]:
                    continue
                # Outlines run counter-clockwise, so an edge faces the camera only when the
                # camera lies to its right; the far side of a box is never drawn.
                if (edges[k, 2] - edges[k, 0]) * (oy - edges[k, 1]) - (edges[k, 3] - edges[k, 1]) * (ox - edges[k, 0]) > 0:
                    continue
                c0, c1 = _segment_columns(ox, oy, c, s, edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3], focal, width)
            else:
                o = circle_obj[k - n_edges]
                if o == skip or not obj_active[o]:
                    continue
                kc = k - n_edges
                c0, c1 = _circle_columns(ox, oy, c, s, circles[kc, 0], circles[kc, 1], circles[kc, 2], focal, width)
            top_dz = obj_height[o] - mount_height
            for col in range(c0, c1 + 1):
                dx, dy = col_dx[col], col_dy[col]
                if k < n_edges:
                    t, facing = _ray_segment(ox, oy, dx, dy, edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3])
                else:
                    t, facing = _ray_circle(ox, oy, dx, dy, circles[kc, 0], circles[kc, 1], circles[kc, 2])
                if t > max_range:
                    continue
                depth = max(t * col_cos[col], 1e-3)
                top = _image_row(depth, top_dz, ct, st, focal, cy)
                bottom = _image_row(depth, -mount_height, ct, st, focal, cy)
                shade = (_AMBIENT + (1.0 - _AMBIENT) * facing) / (1.0 + _SHADE_PER_METRE * t)
                _draw_span(
                    out, zbuf, i, col, depth, top, bottom,
                    obj_colour[o, 2] * shade, obj_colour[o, 1] * shade, obj_colour[o, 0] * shade,
                )  # fmt: skip


@njit(cache=True)
def place_polygons(edges, first, poses, corners):
    """Write the edges of identical polygons (one per pose) into ``edges`` from row ``first``."""
    k = corners.shape[0]
    for i in range(poses.shape[0]):
        c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        for j in range(k):
            n = (j + 1) % k
            row = first + i * k + j
            edges[row, 0] = poses[i, 0] + c * corners[j, 0] - s * corners[j, 1]
            edges[row, 1] = poses[i, 1] + s * corners[j, 0] + c * corners[j, 1]
            edges[row, 2] = poses[i, 0] + c * corners[n, 0] - s * corners[n, 1]
            edges[row, 3] = poses[i, 1] + s * corners[n, 0] + c * corners[n, 1]


def background_image(width: int, height: int, focal: float, tilt: float, mount_height: float, floor, sky) -> np.ndarray:
    """The camera image of an empty world: the floor, shaded by its distance, below the sky."""
    rows = np.arange(height) + 0.5
    up = (height / 2.0 - rows) / focal
    vertical = up * math.cos(tilt) - math.sin(tilt)
    horizontal = math.cos(tilt) + up * math.sin(tilt)
    out = np.empty((height, 3))
    below = vertical < 0
    dist = np.where(below, mount_height * horizontal / np.where(below, -vertical, 1.0), 0.0)
    out[below] = np.asarray(floor, float) / (1.0 + _SHADE_PER_METRE * dist[below])[:, None]
    out[~below] = np.asarray(sky, float)
    out *= np.minimum(1.0, 255.0 / np.maximum(out.max(axis=1, keepdims=True), 1e-9))  # over-exposed rows keep their hue
    return np.repeat(out.astype(np.uint8)[:, None, :], width, axis=1)


class Scene:
    """The flat arrays the ray casters read: polygon edges and circles, and one row per object.

    Static things are added once at reset; robots last, their edges rewritten from their
    poses before every cast (:meth:`place_robots`). Eaten food is switched off in ``obj_active``.
    """

    def __init__(self) -> None:
        self._edges: list[np.ndarray] = []
        self._edge_obj: list[int] = []
        self._circles: list[tuple[float, float, float]] = []
        self._circle_obj: list[int] = []
        self._objects: list[tuple[tuple[int, int, int], float, bool]] = []

    def _object(self, colour, height: float, ir_visible: bool) -> int:
        self._objects.append((colour, height, ir_visible))
        return len(self._objects) - 1

    def add_polygon(self, corners: np.ndarray, colour, height: float, ir_visible: bool = True) -> int:
        """A convex polygon, corners counter-clockwise; returns its object index."""
        obj = self._object(colour, height, ir_visible)
        self._edges.append(np.hstack((corners, np.roll(corners, -1, axis=0))))
        self._edge_obj.extend([obj] * len(corners))
        return obj

    def add_circle(self, x: float, y: float, radius: float, colour, height: float, ir_visible: bool = True) -> int:
        obj = self._object(colour, height, ir_visible)
        self._circles.append((x, y, radius))
        self._circle_obj.append(obj)
        return obj

    def finish(self, robot_colours: list, robot_height: float, robot_corners: np.ndarray) -> None:
        """Add the robots (polygons moved by :meth:`place_robots`) and freeze the arrays."""
        self.first_robot_edge = sum(len(e) for e in self._edges)
        self.robot_corners = robot_corners
        self.robot_obj = np.array(
            [self.add_polygon(robot_corners, colour, robot_height) for colour in robot_colours], dtype=np.int64
        )
        self.edges = np.vstack(self._edges) if self._edges else np.zeros((0, 4))
        self.edge_obj = np.array(self._edge_obj, dtype=np.int64)
        self.circles = np.array(self._circles, dtype=float).reshape(-1, 3)
        self.circle_obj = np.array(self._circle_obj, dtype=np.int64)
        self.obj_colour = np.array([o[0] for o in self._objects], dtype=float)
        self.obj_height = np.array([o[1] for o in self._objects], dtype=float)
        self.obj_ir = np.array([o[2] for o in self._objects], dtype=np.bool_)
        self.obj_active = np.ones(len(self._objects), dtype=np.bool_)

    def place_robots(self, poses: np.ndarray) -> None:
        place_polygons(self.edges, self.first_robot_edge, poses, self.robot_corners)
