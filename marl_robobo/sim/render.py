"""Top-down rendering of a world, with the robots' camera frames beside it, and video files.

Frames are RGB ``uint8`` arrays (Gymnasium's ``rgb_array`` convention); camera frames, which
are BGR like OpenCV's and a phone's, are converted when they are placed beside the map.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from marl_robobo.sim import geometry
from marl_robobo.sim.scenario import COLOURS
from marl_robobo.sim.world import World

_FLOOR_BGR = (205, 205, 200)
_RAY_FAR = np.array([90, 200, 90])  # BGR of an IR ray that reads nothing
_RAY_NEAR = np.array([40, 40, 230])  # BGR of an IR ray touching something


def _layout(world: World, size: int):
    """The top-down view's pixel size, scale (px per m), margin and world-to-pixel map."""
    arena = world.scenario.arena
    scale = size / max(arena.width, arena.length)  # px per m
    margin = max(2, int(round(arena.wall_thickness * scale)))
    width_px = int(round(arena.width * scale)) + 2 * margin
    height_px = int(round(arena.length * scale)) + 2 * margin

    def px(points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, float).reshape(-1, 2)
        return np.column_stack((margin + pts[:, 0] * scale, height_px - margin - pts[:, 1] * scale)).round().astype(np.int32)

    return width_px, height_px, scale, margin, px


def top_down(world: World, size: int = 400, show_ir: bool = True) -> np.ndarray:
    """A top-down BGR image of the arena, ``size`` pixels along its longer side."""
    sc = world.scenario
    arena = sc.arena
    width_px, height_px, scale, margin, px = _layout(world, size)
    img = np.empty((height_px, width_px, 3), np.uint8)
    img[:] = COLOURS[arena.wall_colour]
    img[margin : height_px - margin, margin : width_px - margin] = _FLOOR_BGR
    cv2.rectangle(img, (margin, margin), (width_px - margin, height_px - margin), (60, 60, 60), 1)
    for spec in (*sc.boxes, *sc.maze):
        corners = px(geometry.spec_outline(spec))
        cv2.fillPoly(img, [corners], COLOURS[spec.colour], lineType=cv2.LINE_AA)
        cv2.polylines(img, [corners], True, (40, 40, 40), 1, lineType=cv2.LINE_AA)
    for cyl in sc.cylinders:
        centre = tuple(px([cyl.x, cyl.y])[0])
        cv2.circle(img, centre, int(round(cyl.radius * scale)), COLOURS[cyl.colour], -1, lineType=cv2.LINE_AA)
    food_r = max(2, int(round(sc.food.radius * scale)))
    for (fx, fy), active in zip(world.food_positions, world.food_active):
        if active:
            cv2.circle(img, tuple(px([fx, fy])[0]), food_r, COLOURS[sc.food.colour], -1, lineType=cv2.LINE_AA)
    poses = world.poses
    if show_ir:
        ir = world.ir()
        for i, (x, y, h) in enumerate(poses):
            if i in world.taken_out:
                continue
            for j, sensor in enumerate(geometry.IR_SENSORS):
                start = geometry.transform(np.array([[sensor.x, sensor.y]]), x, y, h)[0]
                dist = ir.distances[i, j]
                length = min(dist, sc.ir.range)
                closeness = 0.0 if not np.isfinite(dist) else 1.0 - dist / sc.ir.range
                colour = (_RAY_FAR + (_RAY_NEAR - _RAY_FAR) * closeness).astype(int).tolist()
                end = start + length * np.array([np.cos(h + sensor.yaw), np.sin(h + sensor.yaw)])
                cv2.line(img, tuple(px(start)[0]), tuple(px(end)[0]), colour, 1, lineType=cv2.LINE_AA)
    for robot, (x, y, h) in zip(world.robots, poses):
        if robot.index in world.taken_out:  # out of the arena
            continue
        corners = px(geometry.robot_outline(x, y, h))
        cv2.fillPoly(img, [corners], COLOURS[robot.colour], lineType=cv2.LINE_AA)
        nose = geometry.transform(np.array([[0.0, 0.0], [geometry.BODY_FRONT, 0.0]]), x, y, h)
        a, b = px(nose)
        cv2.arrowedLine(img, tuple(a), tuple(b), (255, 255, 255), 2, tipLength=0.4, line_type=cv2.LINE_AA)
    return img


def compose(world: World, size: int = 400, show_ir: bool = True) -> np.ndarray:
    """The RGB top-down view with every robot's camera frame stacked at its right (a robot taken
    out of the arena, a caught prey, has an empty panel)."""
    view = top_down(world, size, show_ir)
    frames = world.camera_frames()
    n = len(frames)
    panel_h = view.shape[0] // max(n, 1)
    cam = world.scenario.camera
    panel_w = int(round(panel_h * cam.width / cam.height))
    panel = np.full((view.shape[0], panel_w, 3), 30, np.uint8)
    for i, frame in enumerate(frames):
        name = world.robots[i].name
        if i in world.taken_out:  # no view: the robot is out of the arena
            name += " (out)"
        else:
            scaled = cv2.resize(frame, (panel_w - 4, panel_h - 4), interpolation=cv2.INTER_NEAREST)
            panel[i * panel_h + 2 : (i + 1) * panel_h - 2, 2 : panel_w - 2] = scaled
        cv2.putText(panel, name, (6, i * panel_h + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return cv2.cvtColor(np.hstack((view, panel)), cv2.COLOR_BGR2RGB)


def mark(frame: np.ndarray, world: World, size: int, x: float, y: float, colour, radius: float = 0.09) -> None:
    """Ring a world point (m) on an RGB frame of :func:`compose` (drawn in place)."""
    _, _, scale, _, px = _layout(world, size)
    centre = tuple(int(v) for v in px([x, y])[0])
    cv2.circle(frame, centre, max(4, int(round(radius * scale))), tuple(int(c) for c in colour), 2, lineType=cv2.LINE_AA)


def caption(frame: np.ndarray, lines: list[str], legend: list[tuple[tuple[int, int, int], str]]) -> np.ndarray:
    """An RGB frame with a band beneath it: ``lines`` of text, then a legend of colour swatches
    (RGB) and their meanings, wrapped to the frame's width."""
    width, line_h, scale, font = frame.shape[1], 15, 0.4, cv2.FONT_HERSHEY_SIMPLEX
    rows: list[list[tuple[int, tuple, str]]] = [[]]
    x = 6
    for colour, label in legend:
        (w, _), _ = cv2.getTextSize(label, font, scale, 1)
        if x + 14 + w > width and rows[-1]:
            rows.append([])
            x = 6
        rows[-1].append((x, colour, label))
        x += 22 + w
    band = np.full((line_h * (len(lines) + len(rows)) + 8, width, 3), 250, np.uint8)
    for k, text in enumerate(lines):
        cv2.putText(band, text, (6, line_h * (k + 1)), font, scale, (20, 20, 20), 1, cv2.LINE_AA)
    for r, row in enumerate(rows):
        y = line_h * (len(lines) + r + 1)
        for x, colour, label in row:
            cv2.rectangle(band, (x, y - 9), (x + 9, y), tuple(int(c) for c in colour), -1)
            cv2.rectangle(band, (x, y - 9), (x + 9, y), (90, 90, 90), 1)
            cv2.putText(band, label, (x + 12, y), font, scale, (20, 20, 20), 1, cv2.LINE_AA)
    return np.vstack((frame, band))


def legend_of(world: World) -> list[tuple[tuple[int, int, int], str]]:
    """Swatches (RGB) for what a frame shows: each robot's colour and role, food, IR rays, the heading."""
    def rgb(bgr):
        return tuple(int(c) for c in bgr[::-1])

    items = [(rgb(COLOURS[r.colour]), r.name if r.role == "agent" else f"{r.role} {r.name.split('_')[-1]}") for r in world.robots]
    if world.scenario.food.count:
        items.append((rgb(COLOURS[world.scenario.food.colour]), "food"))
    return [*items, (rgb(_RAY_FAR), "IR ray: free"), (rgb(_RAY_NEAR), "IR ray: near"), ((255, 255, 255), "arrow: heading")]


def save_video(frames: list[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write RGB frames as a GIF (imageio) or an MP4 (OpenCV's writer), by the file's suffix."""
    path = Path(path)
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix == ".gif":
        import imageio.v3 as iio

        iio.imwrite(path, np.stack(frames), duration=1000.0 / fps, loop=0)
    elif suffix == ".mp4":
        h, w = frames[0].shape[:2]
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        try:
            for frame in frames:
                writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        finally:
            writer.release()
    else:
        raise ValueError(f"unsupported video format {path.suffix!r}: use .gif or .mp4")
    return path
