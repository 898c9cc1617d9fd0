"""The phone's forward pinhole camera: real first-person BGR frames of the world.

:func:`match_camera` brings a phone's own frame (on a Robobo 480 x 640 portrait, its field of
view another than the simulated one's, its tilt perhaps too) to the simulated camera's size,
field of view and tilt, so that blob positions and sizes keep the meaning a table learned them
with.

The simulated camera casts one ray per column and draws what it meets as a vertical span (a
raycaster), so vertical lines stay vertical when it looks down. A phone is a true pinhole: when
it looks down, what is below its axis lies deeper along the axis and shows narrower, and
vertical lines converge (keystone). Rows agree exactly; across a row the phone shows a
horizontal offset :func:`keystone` times narrower. :class:`PhoneCamera` renders a phone's true
pinhole frames from the simulated camera's model, and :func:`match_camera` undoes it.
"""

from __future__ import annotations

import dataclasses
import functools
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
        self.focal = spec.focal  # px
        # Column centres, left to right; angles are positive to the robot's left.
        self.column_angles = np.arctan(((spec.width / 2.0) - (np.arange(spec.width) + 0.5)) / self.focal)
        self.floor_colour = floor_colour
        self.background = self.nominal_background = self._background(floor_colour, SKY)

    def resized(self, width: int, height: int, fov_deg: float | None = None) -> "Camera":
        """The same camera, on the same mount and over the same floor, with frames of
        ``width`` x ``height`` px at a horizontal field of view ``fov_deg`` (None: this one's),
        as a phone's own are; in nominal colours (see :meth:`recolour`)."""
        return Camera(self.resized_spec(width, height, fov_deg), self.floor_colour)

    def resized_spec(self, width: int, height: int, fov_deg: float | None = None) -> CameraSpec:
        """The spec of :meth:`resized`'s camera."""
        fov = self.spec.fov_deg if fov_deg is None else check_fov(fov_deg)
        return dataclasses.replace(self.spec, width=int(width), height=int(height), fov_deg=fov)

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


def keystone(rows: np.ndarray, height: int, focal: float, tilt: float) -> np.ndarray:
    """For each row of ``rows`` (px from the frame's top edge: row ``j``'s pixel centres lie at
    ``j + 0.5``) of a ``height`` px frame of ``focal`` px looking down by ``tilt`` (rad): how
    many times wider the simulated camera shows a horizontal offset than a true pinhole camera
    does. A point at forward distance ``Y`` lies at depth ``Y cos(a) / cos(a - tilt)`` along a
    tilted pinhole's axis, ``a`` the angle of its row above the axis; the simulated camera
    divides by ``Y``. 1 everywhere when level."""
    above = np.arctan((height / 2.0 - np.asarray(rows, dtype=float)) / focal)
    return np.cos(above) / np.cos(above - tilt)


class PhoneCamera:
    """A phone's own camera on the simulated camera's mount, looking down as it does: a true
    pinhole of ``width`` x ``height`` px at a horizontal field of view ``fov_deg`` (None: the
    camera's). It renders the simulated camera's model wide enough for every row and moves
    each row's pixels :func:`keystone` times nearer the centre; level, it is the simulated
    camera resized (:meth:`Camera.resized`), frame for frame."""

    def __init__(self, camera: Camera, width: int, height: int, fov_deg: float | None = None):
        self.spec = camera.resized_spec(width, height, fov_deg)
        self.focal = self.spec.focal
        tilt, width, height = self.spec.tilt, self.spec.width, self.spec.height
        self._maps = None
        if not tilt:
            self._model = Camera(self.spec, camera.floor_colour)  # a level phone sees what the model does
        else:
            scale = keystone(np.arange(height) + 0.5, height, self.focal, tilt)
            wide = 2 * math.ceil(width / 2 * float(scale.max())) + 2  # px: the model's width that every row needs
            self._model = camera.resized(wide, height, math.degrees(2 * math.atan(wide / 2 / self.focal)))
            columns = np.arange(width) + 0.5 - width / 2
            map_x = wide / 2 + columns[None, :] * scale[:, None] - 0.5  # OpenCV's maps count from pixel centres
            map_y = np.repeat(np.arange(height, dtype=np.float32)[:, None], width, axis=1)
            self._maps = map_x.astype(np.float32), map_y

    def recolour(self, adjust=None) -> None:
        """As :meth:`Camera.recolour`."""
        self._model.recolour(adjust)

    def render(self, poses: np.ndarray, scene: Scene) -> np.ndarray:
        """(N, H, W, 3) uint8 BGR frames, one per pose."""
        frames = self._model.render(poses, scene)
        if self._maps is None:
            return frames
        return np.stack([cv2.remap(frame, *self._maps, cv2.INTER_LINEAR) for frame in frames])


class CameraMismatch(ValueError):
    """A phone's frames cannot show what the simulated camera showed."""


class TiltMismatch(CameraMismatch):
    """A phone's tilt is not a tilt, or keeps part of what the simulated camera showed out of its frames."""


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


def match_camera(
    frame: np.ndarray, spec: CameraSpec, fov_deg: float | None = None, interpolation: int = cv2.INTER_AREA,
    tilt_deg: float | None = None,
) -> np.ndarray:  # fmt: skip
    """A phone's BGR frame, of any size and orientation with horizontal field of view
    ``fov_deg`` (None: the spec's), looking down by ``tilt_deg`` (None: the spec's
    ``tilt_deg``; negative: up), as the camera ``spec`` would have seen it.

    Both sit on the same mount, so a level spec's view, seen by a level phone, is the frame's
    centre: the part that spans the spec's horizontal field of view, as high as the
    spec's aspect makes it, averaged down to the spec's size (``INTER_AREA``, as a sensor's
    pixels gather light: a real frame's texture and noise then average out rather than alias;
    sampling the centre of each pixel, as the renderer does, matches a quiet flat render a
    little closer and lets a noisy frame's noise through, ``benchmarks/bench_phone_frames.py``;
    ``interpolation`` takes another of OpenCV's). For a spec that looks down, or a phone tilted
    otherwise than the spec, each of the spec's pixels is looked up where the phone, a true
    pinhole, sees its direction: each row is widened by :func:`keystone`, undoing the phone's
    pinhole (:class:`PhoneCamera`), and a phone tilted otherwise sees the spec's rows higher
    or lower in its frame. The frame is sampled on a grid as fine as the phone's pixels and
    averaged down, or sampled once per pixel for another ``interpolation``; where the phone's
    view just covers the spec's, its edge pixels fill a top corner's few columns. Without
    this, a 480 x 640 portrait frame of a 60 degree camera would show a blob at 0.56 times the
    share of the frame it fills in the simulated 64 x 48 one, and more of the floor. A frame
    that already has the spec's size, field of view and tilt is taken for the simulated
    camera's own and returned as it is. A phone that sees less than the spec, in width or
    height (with its tilt), is an error: the table was trained on more than the robot can see
    (train with a camera no wider than the phone's, or tilt the phone as the table's camera
    looks): :class:`CameraMismatch` (:class:`TiltMismatch` for the tilt)."""
    frame = np.asarray(frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8 or 0 in frame.shape:
        raise ValueError(f"expected a BGR uint8 frame of shape (height, width, 3), got {frame.dtype} {frame.shape}")
    height, width = frame.shape[:2]
    fov = spec.fov_deg if fov_deg is None else fov_deg
    tilt = spec.tilt_deg if tilt_deg is None else check_tilt(tilt_deg)
    if (width, height, fov, tilt) == (spec.width, spec.height, spec.fov_deg, spec.tilt_deg):
        return frame
    x0, y0 = phone_view(width, height, spec, fov)
    if not spec.tilt and tilt == spec.tilt_deg:
        return cv2.resize(frame[y0 : height - y0, x0 : width - x0], (spec.width, spec.height), interpolation=interpolation)
    averaged = interpolation == cv2.INTER_AREA
    map_x, map_y, fine = _phone_maps(width, height, spec, fov, averaged, tilt)
    sampled = cv2.remap(frame, map_x, map_y, cv2.INTER_LINEAR if averaged else interpolation, borderMode=cv2.BORDER_REPLICATE)
    return cv2.resize(sampled, (spec.width, spec.height), interpolation=cv2.INTER_AREA) if fine > 1 else sampled


def check_tilt(tilt_deg: float) -> float:
    """A camera's tilt (degrees down; negative: up), which lies between -90 and 90."""
    if not -90 < tilt_deg < 90:
        raise TiltMismatch(f"a camera's tilt is between -90 and 90 degrees down, got {tilt_deg!r}")
    return float(tilt_deg)


@functools.lru_cache(maxsize=8)
def _phone_maps(width: int, height: int, spec: CameraSpec, fov_deg: float, averaged: bool, tilt_deg: float):
    """OpenCV maps from the spec's pixels (``fine`` x ``fine`` samples each when ``averaged``)
    to a ``width`` x ``height`` phone frame's, the phone looking down by ``tilt_deg``, and
    ``fine``. The spec's pixel ``(x, y)`` px right of and above its centre sees, a forward
    distance ``Y`` ahead, the point ``x Y / f`` to the side and ``Y tan(atan(y / f) - tilt)``
    above the lens (the raycaster's columns and rows); the phone, a pinhole, shows it at ``F``
    times its offsets over its depth along the phone's axis. A phone whose tilt leaves the
    spec's rows outside its frame is a :class:`TiltMismatch`."""
    focal = spec.focal
    phone_focal = dataclasses.replace(spec, width=width, height=height, fov_deg=fov_deg).focal
    fine = min(8, max(1, math.ceil(phone_focal / focal))) if averaged else 1
    xs = (np.arange(spec.width * fine) + 0.5) / fine - spec.width / 2.0  # spec px right of the centre
    ys = spec.height / 2.0 - (np.arange(spec.height * fine) + 0.5) / fine  # and above it
    rise = np.tan(np.arctan(ys / focal) - spec.tilt)[:, None]  # height over forward distance of each row's points
    tilt = math.radians(tilt_deg)
    depth = math.cos(tilt) - rise * math.sin(tilt)  # along the phone's axis, over the forward distance
    if depth.min() <= 0:
        raise TiltMismatch(f"a phone looking {tilt_deg:g} degrees down sees nothing of what the table's camera, looking "
                           f"{spec.tilt_deg:g} degrees down, saw at its top or bottom")  # fmt: skip
    map_x = width / 2.0 + phone_focal * (xs[None, :] / focal) / depth - 0.5
    map_y = np.broadcast_to(height / 2.0 - phone_focal * (math.sin(tilt) + rise * math.cos(tilt)) / depth - 0.5, map_x.shape)
    if tilt_deg != spec.tilt_deg:
        _check_rows(map_y, height, spec, tilt_deg)
    return map_x.astype(np.float32), map_y.astype(np.float32), fine


def _check_rows(map_y: np.ndarray, height: int, spec: CameraSpec, tilt_deg: float) -> None:
    """The spec's rows lie within the phone's frame, or the phone's tilt is a :class:`TiltMismatch`."""
    above, below = -0.5 - float(map_y.min()), float(map_y.max()) - (height - 0.5)  # phone px past its top and bottom
    if max(above, below) > 1.0:
        side, missing = ("top", above) if above > below else ("bottom", below)
        raise TiltMismatch(
            f"a phone looking {tilt_deg:g} degrees down misses the {side} {missing:.0f} px of what the table's camera, "
            f"looking {spec.tilt_deg:g} degrees down, saw in a {height} px high frame: tilt it nearer {spec.tilt_deg:g} degrees"
        )
