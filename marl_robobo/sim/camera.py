"""The phone's forward pinhole camera: real first-person BGR frames of the world.

:func:`match_camera` brings a phone's own frame (on a Robobo 480 x 640 portrait, its field of
view another than the simulated one's) to the simulated camera's size and field of view, so
that blob positions and sizes keep the meaning a table learned them with.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from marl_robobo.sim.raycast import Scene, background_image, render_cameras
from marl_robobo.sim.scenario import CameraSpec

SKY = (235, 225, 215)  # BGR, what shows above the walls


class Camera:
    """Renders every robot's frame in one pass (see :func:`raycast.render_cameras`)."""

    def __init__(self, spec: CameraSpec, floor_colour):
        self.spec = spec
        self.focal = (spec.width / 2.0) / math.tan(spec.fov / 2.0)  # px
        # Column centres, left to right; angles are positive to the robot's left.
        self.column_angles = np.arctan(((spec.width / 2.0) - (np.arange(spec.width) + 0.5)) / self.focal)
        self.floor_colour = floor_colour
        self.background = self.nominal_background = self._background(floor_colour, SKY)

    def resized(self, width: int, height: int, fov_deg: float | None = None) -> "Camera":
        """The same camera, on the same mount and over the same floor, with frames of
        ``width`` x ``height`` px at a horizontal field of view ``fov_deg`` (None: this one's),
        as a phone's own are; in nominal colours (see :meth:`recolour`)."""
        fov = self.spec.fov_deg if fov_deg is None else check_fov(fov_deg)
        return Camera(dataclasses.replace(self.spec, width=int(width), height=int(height), fov_deg=fov), self.floor_colour)

    def _background(self, floor, sky) -> np.ndarray:
        spec = self.spec
        return background_image(spec.width, spec.height, self.focal, spec.tilt, spec.mount_height, floor, sky)

    def recolour(self, adjust=None) -> None:
        """Render the floor and sky through ``adjust`` (BGR colours to BGR colours, as a
        reality profile's camera changes them), or as they are when it is None."""
        self.background = self.nominal_background if adjust is None else self._background(adjust(self.floor_colour), adjust(SKY))

    def render(self, poses: np.ndarray, scene: Scene) -> np.ndarray:
        """(N, H, W, 3) uint8 BGR frames, one per pose."""
        spec = self.spec
        frames = np.empty((len(poses), spec.height, spec.width, 3), dtype=np.uint8)
        render_cameras(
            poses, scene.robot_obj, spec.mount_x, spec.mount_height, spec.tilt, self.focal, spec.range,
            self.column_angles, self.background, scene.edges, scene.edge_obj, scene.circles, scene.circle_obj,
            scene.obj_colour, scene.obj_height, scene.obj_active, frames,
        )  # fmt: skip
        return frames


class CameraMismatch(ValueError):
    """A phone's frames cannot show what the simulated camera showed."""


def check_fov(fov_deg: float) -> float:
    """A camera's horizontal field of view (degrees), which lies between 0 and 180."""
    if not 0 < fov_deg < 180:
        raise CameraMismatch(f"a camera's horizontal field of view is between 0 and 180 degrees, got {fov_deg!r}")
    return float(fov_deg)


def phone_view(width: int, height: int, spec: CameraSpec, fov_deg: float | None = None) -> tuple[int, int]:
    """The margins (px left and right, px above and below) that the camera ``spec``'s view
    leaves in a phone's ``width`` x ``height`` frame of horizontal field of view ``fov_deg``
    (None: the spec's): both are pinhole cameras on the same axis. A phone that sees less than
    the spec, in width or height, is a :class:`CameraMismatch`."""
    fov = spec.fov_deg if fov_deg is None else check_fov(fov_deg)
    crop_w = width * math.tan(spec.fov / 2) / math.tan(math.radians(fov) / 2)  # px of the frame the spec's view spans
    crop_h = crop_w * spec.height / spec.width
    if crop_w > width + 0.5:
        raise CameraMismatch(
            f"a phone camera with a {fov:g} degree horizontal field of view sees less than the simulated camera "
            f"at {spec.fov_deg:g} degrees: give the phone's field of view, or train with a narrower simulated camera"
        )
    if crop_h > height + 0.5:
        def vertical(w, h, fov_rad):
            return math.degrees(2 * math.atan(h / w * math.tan(fov_rad / 2)))

        raise CameraMismatch(
            f"a {width} x {height} frame with a {fov:g} degree horizontal field of view sees "
            f"{vertical(width, height, math.radians(fov)):.1f} degrees vertically, less than the simulated "
            f"{spec.width} x {spec.height} camera's {vertical(spec.width, spec.height, spec.fov):.1f}"
        )
    return max(0, round((width - crop_w) / 2)), max(0, round((height - crop_h) / 2))


def match_camera(frame: np.ndarray, spec: CameraSpec, fov_deg: float | None = None, interpolation: int = cv2.INTER_AREA) -> np.ndarray:
    """A phone's BGR frame, of any size and orientation with horizontal field of view
    ``fov_deg`` (None: the spec's), as the camera ``spec`` would have seen it.

    Both are pinhole cameras on the same axis, so the spec's view is the frame's centre: the
    part that spans the spec's horizontal field of view, as high as the spec's aspect makes
    it, averaged down to the spec's size (``INTER_AREA``, as a sensor's pixels gather light: a
    real frame's texture and noise then average out rather than alias; sampling the centre of
    each pixel, as the renderer does, matches a quiet flat render a little closer and lets a
    noisy frame's noise through, ``benchmarks/bench_phone_frames.py``; ``interpolation``
    takes another of OpenCV's).
    Without this, a 480 x 640 portrait frame of a 60 degree camera would show a blob at 0.56
    times the share of the frame it fills in the simulated 64 x 48 one, and more of the floor.
    A frame that already has the spec's size and field of view is returned as it is. A phone
    that sees less than the spec, in width or height, is an error: the table was trained on
    more than the robot can see (train with a camera no wider than the phone's):
    :class:`CameraMismatch`."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8 or 0 in frame.shape:
        raise ValueError(f"expected a BGR uint8 frame of shape (height, width, 3), got {frame.dtype} {frame.shape}")
    height, width = frame.shape[:2]
    if (width, height) == (spec.width, spec.height) and (fov_deg is None or fov_deg == spec.fov_deg):
        return frame
    x0, y0 = phone_view(width, height, spec, fov_deg)
    return cv2.resize(frame[y0 : height - y0, x0 : width - x0], (spec.width, spec.height), interpolation=interpolation)
