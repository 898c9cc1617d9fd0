"""The phone's horizontal field of view and its tilt, measured from a card of known width at a known distance.

A Robobo's phone does not document its field of view, and ``deploy --camera-fov`` needs it to
cut and scale the phone's frames to the simulated camera's view. Stand a flat card of a plain
colour (one the blob detector knows: green, red, blue or yellow) square to the robot, its
centre near the frame's centre, and measure the straight distance ``D`` from the phone's lens
to the card's centre and the card's width ``W``. The pinhole camera shows the card's
horizontal line through its centre at depth ``z = D cos(theta)``, ``theta`` the angle between
that centre's ray and the camera's axis, as ``w = f W / z`` pixels, whatever the phone's tilt
(a horizontal line square to the robot stays square to the axis). With ``r`` the pixels from
the frame's centre to the card's, ``cos(theta) = f / sqrt(f^2 + r^2)``, so

    f = sqrt((w D / W)^2 - r^2)   and   fov = 2 atan(frame width / (2 f)).

``w`` is read on the card's centre line, which a phone that looks down or up shows wider or
narrower than its top and bottom (see :func:`card_view`), between the points where the colour
is halfway from the background to the card's (where a blurred edge truly is); the field of
view is the median over several frames.

Given too the height ``h`` of the card's centre above the lens (negative: below), the tilt
follows: the card's centre lies at the elevation ``e = asin(h / D)``, and a camera looking
down by ``t`` shows that direction ``u`` px right of and ``v`` px below its frame's centre
where ``tan(e) = -(v cos t + f sin t) / sqrt((f cos t - v sin t)^2 + u^2)``; solved for ``t``
(see :func:`tilt_of`). Both take the frame's centre for the lens's axis (the principal point),
as the simulated camera has it; a phone whose axis lies ``k`` px off it measures ``k / f``
radians off (about 0.14 degrees a pixel for a 480 x 640 frame at 60 degrees).
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from marl_robobo.robot.deploy import robot_address
from marl_robobo.robot.real import RealRobobo, RobotLinkError
from marl_robobo.sim.vision import BlobDetector, largest_blob

MAX_OFFSET = 0.10  # share of the frame's width or height the card's centre may be off the frame's centre
MIN_WIDTH_PX = 20  # a narrower card is measured to worse than 5 %
MIN_AREA_PX = 100  # smaller blobs of the colour are noise
ROWS = 2  # rows either side of a band's middle row that are read, at least (an eighth of the card's height)


class TargetNotMeasurable(ValueError):
    """A frame shows no card that can be measured: none of the colour, one cut by the frame's
    edge or too near its sides, one too small, one whose edges cannot be told from what is
    behind it, or one too far from the frame's centre."""


@dataclass(frozen=True)
class FovMeasurement:
    """The horizontal field of view (degrees) from ``frames`` frames: their median, and the
    lowest and highest single frame's; and the same of the tilt (degrees down), where the
    card's height was given."""

    fov_deg: float
    low_deg: float
    high_deg: float
    frames: int
    width_px: float  # median width of the card's centre line
    offset: tuple[float, float]  # median card centre right of and below the frame's centre, shares of its width and height
    frame_size: tuple[int, int]  # width, height (px)
    tilt_deg: float | None = None  # how far the camera looks down; negative: up
    tilt_low_deg: float | None = None
    tilt_high_deg: float | None = None

    def as_dict(self) -> dict:
        return {"fov_deg": self.fov_deg, "low_deg": self.low_deg, "high_deg": self.high_deg, "frames": self.frames,
                "width_px": self.width_px, "offset_x": self.offset[0], "offset_y": self.offset[1],
                "frame_width": self.frame_size[0], "frame_height": self.frame_size[1], "tilt_deg": self.tilt_deg,
                "tilt_low_deg": self.tilt_low_deg, "tilt_high_deg": self.tilt_high_deg}  # fmt: skip


@dataclass(frozen=True)
class CardView:
    """Where the card shows in one frame (px from the frame's top left corner)."""

    width_px: float  # on the card's centre line
    edges: tuple[float, float]  # the centre line's left and right ends
    cx: float  # the card's centre
    cy: float
    bbox: tuple[int, int, int, int]  # of its blob: x, y, width, height


def card_view(frame: np.ndarray, colour: str) -> CardView:
    """The card of ``colour`` in a BGR frame (the largest blob of that colour) and the width of
    its centre line. The edges are read on two bands of rows, each a quarter of the card's
    height, centred a quarter of it from its top and from its bottom. A camera that looks down
    or up shows the card as a trapezoid whose edges run straight down the frame, and the
    card's centre lies on the row where its width is the harmonic mean of the top's and the
    bottom's (where the trapezoid's diagonals cross); the top and bottom edges are read as the
    sides are, down the middle of the card. A card cut by the frame's edge, narrower than
    ``MIN_WIDTH_PX``, too near the frame's edges to read its own, or with its centre more than
    ``MAX_OFFSET`` off the frame's centre is a :class:`TargetNotMeasurable` that says what to
    change."""
    detector = BlobDetector((colour,))
    height, width = frame.shape[:2]
    mask = detector.masks(frame)[colour]
    blob = largest_blob(mask, colour, max(detector.thresholds[0].min_area, MIN_AREA_PX))
    if blob is None:
        raise TargetNotMeasurable(f"no {colour} card in the {width} x {height} frame: is it in view, and lit?")
    x, y, w, h = blob.bbox
    if x == 0 or y == 0 or x + w == width or y + h == height:
        raise TargetNotMeasurable(f"the {colour} card runs off the frame's edge: move it further away, or use a smaller one")
    margin = max(4, w // 4)  # px of background either side that the edges are read against
    if x < 2 * margin or x + w + 2 * margin > width:
        raise TargetNotMeasurable(f"the {colour} card is too near the frame's sides to read its edges: stand it further away")
    bands = []
    for share in (0.25, 0.75):
        row = min(y + h - 1, int(y + share * h))
        half = max(ROWS, h // 8)
        rows = max(y, row - half), min(y + h - 1, row + half)
        # The rows' mean colours: pixel noise averages out, and an edge stays where it is.
        edges = _line_edges(frame[rows[0] : rows[1] + 1].mean(axis=0), mask[row], x, w, margin)
        if edges is None:
            raise TargetNotMeasurable(f"the {colour} card's edges cannot be read: stand it before a plain background")
        bands.append(((rows[0] + rows[1] + 1) / 2, *edges))
    (v1, left1, right1), (v2, left2, right2) = bands

    def at(v):  # the card's left and right edges on row v, on the lines through the two bands'
        t = (v - v1) / (v2 - v1) if v2 != v1 else 0.0
        return left1 + t * (left2 - left1), right1 + t * (right2 - right1)

    def width_at(v):
        left, right = at(v)
        return right - left

    # The top and bottom edges, read on the mean of the middle quarter of the card's columns.
    v_margin = min(margin, y // 2, (height - y - h) // 2)
    middle = slice(x + 3 * w // 8, x + 5 * w // 8 + 1)
    ends = _line_edges(frame[:, middle].mean(axis=1), mask[:, x + w // 2], y, h, v_margin) if v_margin >= 4 else None
    if ends is None:
        raise TargetNotMeasurable(f"the {colour} card's top and bottom cannot be read: stand it before a plain background, "
                                  "clear of the frame's top and bottom")  # fmt: skip
    top, bottom = width_at(ends[0]), width_at(ends[1])
    if min(top, bottom) < MIN_WIDTH_PX:
        raise TargetNotMeasurable(f"the {colour} card is {min(top, bottom):.3g} px wide, under {MIN_WIDTH_PX}: "
                                  "bring it nearer, or use a wider one")  # fmt: skip
    centre_row = ends[0] + (ends[1] - ends[0]) * top / (top + bottom)
    left, right = at(centre_row)
    cx = (left + right) / 2
    offset_x, offset_y = cx / width - 0.5, centre_row / height - 0.5
    if max(abs(offset_x), abs(offset_y)) > MAX_OFFSET:
        raise TargetNotMeasurable(
            f"the {colour} card's centre is {where(offset_x, offset_y)} (shares of its width and height); "
            f"bring it within {MAX_OFFSET:.0%} (turn the robot, or move the card)"
        )
    return CardView(right - left, (left, right), cx, centre_row, blob.bbox)


def _line_edges(colours: np.ndarray, mask: np.ndarray, x: int, w: int, margin: int) -> tuple[float, float] | None:
    """The card's two edges (px) on one row (or column) of BGR ``colours``, whose blob spans
    ``w`` px from ``x`` with ``2 margin`` px of background beyond each end: where the colour is
    halfway from each side's background to the card's. A blurred edge is halfway at the card's
    true edge whatever the blur, where the colour threshold of ``mask`` would take it wider or
    narrower; on a sharp frame this is the thresholded width. None: no card here."""
    columns = x + np.flatnonzero(mask[x : x + w])
    if columns.size < 3:
        return None
    c0, c1 = int(columns[0]), int(columns[-1])
    inner = max(1, (c1 - c0 + 1) // 4)
    card = np.median(colours[c0 + inner : c1 + 1 - inner], axis=0)
    edges = []
    for edge, outward in ((c0, -1), (c1, 1)):
        far = edge + outward * 2 * margin
        background = np.median(colours[min(far, edge + outward * margin) : max(far, edge + outward * margin)], axis=0)
        span = card - background
        if float(span @ span) < 1.0:
            return None  # the card cannot be told from what is behind it
        share = (colours - background) @ span / float(span @ span)  # 0 at the background, 1 at the card
        u = edge + outward * margin  # from outside the edge inwards, to the first column halfway to the card
        if share[u] >= 0.5:
            return None
        while share[u] < 0.5:
            if u == edge - outward * margin:
                return None
            u -= outward
        before = u + outward  # the column outside it, under halfway
        # Pixel k spans [k, k + 1): the crossing between the two pixels' centres.
        edges.append(before + 0.5 + (0.5 - share[before]) / (share[u] - share[before]) * (u - before))
    return edges[0], edges[1]


def where(offset_x: float, offset_y: float) -> str:
    """Words for a point ``offset_x`` of the frame's width right of its centre and ``offset_y``
    of its height below it."""
    return (f"{abs(offset_x):.1%} {'right of' if offset_x >= 0 else 'left of'} and "
            f"{abs(offset_y):.1%} {'below' if offset_y >= 0 else 'above'} the frame's centre")  # fmt: skip


def focal_of(frame_size: tuple[int, int], view: CardView, card_width: float, distance: float) -> float:
    """The focal length (px) of a frame of ``frame_size`` (width, height px) that shows a card
    ``card_width`` m wide, its centre ``distance`` m from the lens, as ``view`` (see the
    module's docstring)."""
    width, height = frame_size
    r2 = (view.cx - width / 2) ** 2 + (view.cy - height / 2) ** 2
    spread = view.width_px * distance / card_width
    if spread * spread <= r2:
        raise TargetNotMeasurable(
            f"a {card_width:g} m card {distance:g} m away cannot show {view.width_px:.1f} px wide this far from the centre: "
            "check the width and the distance"
        )
    return math.sqrt(spread * spread - r2)


def tilt_of(frame_size: tuple[int, int], view: CardView, focal: float, rise: float, distance: float) -> float:
    """How far (degrees; negative: up) a camera of ``focal`` px looks down, from a frame of
    ``frame_size`` (width, height px) that shows the card's centre as ``view`` does, the centre
    ``rise`` m above the lens (negative: below) and ``distance`` m from it, straight. With
    ``s = t + atan2(v, f)`` the equation of the module's docstring is
    ``tan(e) = -g sin(s) / sqrt(g^2 cos(s)^2 + u^2)``, ``g = sqrt(f^2 + v^2)``, whence
    ``cos(s) = cos(e) sqrt(1 - (u tan(e) / g)^2)`` and ``s`` has the sign of ``-e``."""
    u, v = view.cx - frame_size[0] / 2, view.cy - frame_size[1] / 2  # px right of and below the frame's centre
    elevation = math.asin(rise / distance)
    g = math.hypot(focal, v)
    cos_s = math.cos(elevation) * math.sqrt(max(0.0, 1.0 - (u * math.tan(elevation) / g) ** 2))
    s = -math.copysign(math.acos(min(1.0, cos_s)), elevation)
    return math.degrees(s - math.atan2(v, focal))


def _check_inputs(colour: str, card_width: float, distance: float, rise: float | None = None) -> None:
    BlobDetector((colour,))  # a colour without thresholds is a KeyError that lists those with
    if not (card_width > 0 and distance > 0 and math.isfinite(card_width) and math.isfinite(distance)):
        raise ValueError(f"the card's width and its distance are positive lengths in metres, got {card_width!r} and {distance!r}")
    if distance <= card_width / 2:
        raise ValueError(f"a card {card_width:g} m wide {distance:g} m from the lens fills more than 90 degrees: stand it further away")
    if rise is not None and not (math.isfinite(rise) and abs(rise) < distance):
        raise ValueError(f"the card's centre cannot lie {rise!r} m above the lens and {distance:g} m from it: "
                         "give its height, under the distance")  # fmt: skip


def measure_fov(frames, colour: str, card_width: float, distance: float, rise: float | None = None) -> FovMeasurement:
    """The field of view measured on every frame of ``frames`` (BGR, one size) showing the
    card; and the tilt where the card's centre is ``rise`` m above the lens (negative: below)."""
    _check_inputs(colour, card_width, distance, rise)
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("no frames to measure")
    size = frames[0].shape[1], frames[0].shape[0]
    if any((f.shape[1], f.shape[0]) != size for f in frames):
        raise ValueError("the frames differ in size")
    views = [card_view(frame, colour) for frame in frames]
    focals = [focal_of(size, view, card_width, distance) for view in views]
    fovs = [math.degrees(2 * math.atan(size[0] / (2 * focal))) for focal in focals]
    offsets = [(v.cx / size[0] - 0.5, v.cy / size[1] - 0.5) for v in views]
    tilts = [tilt_of(size, view, focal, rise, distance) for view, focal in zip(views, focals)] if rise is not None else None
    return FovMeasurement(
        float(np.median(fovs)), min(fovs), max(fovs), len(frames), float(np.median([v.width_px for v in views])),
        tuple(float(v) for v in np.median(offsets, axis=0)), size,
        *((float(np.median(tilts)), min(tilts), max(tilts)) if tilts else ()),
    )  # fmt: skip


def robot_frames(robot: RealRobobo, count: int, timeout: float = 5.0) -> list[np.ndarray]:
    """``count`` successive frames from a connected robot's stream; a stream that sends none
    for ``timeout`` s is a :class:`RobotLinkError`."""
    if robot.video is None:
        raise ValueError("the robot was connected without its camera")
    frames, seen, last = [], robot.video.frames, time.monotonic()
    while len(frames) < count:
        if robot.video.frames != seen:
            seen, last = robot.video.frames, time.monotonic()
            frames.append(robot.video.frame)
        elif time.monotonic() - last > timeout:
            raise RobotLinkError(f"no camera frame came from the robot for {timeout:g} s")
        else:
            time.sleep(0.01)
    return frames


def annotate(frame: np.ndarray, view: CardView) -> np.ndarray:
    """The frame with the card's box, its centre line as measured and the frame's centre drawn on it."""
    out = frame.copy()
    x, y, w, h = view.bbox
    cv2.rectangle(out, (x, y), (x + w - 1, y + h - 1), (0, 0, 255), 1)
    row = int(view.cy)
    left, right = (int(round(e)) for e in view.edges)
    cv2.rectangle(out, (left, row - 1), (right - 1, row + 1), (0, 255, 255), -1)
    cx, cy = out.shape[1] // 2, out.shape[0] // 2
    cv2.drawMarker(out, (cx, cy), (255, 0, 255), cv2.MARKER_CROSS, max(9, out.shape[1] // 20), 1)
    return out


def measure_robot_fov(
    robot: str, card_width: float, distance: float, colour: str = "green", frames: int = 10, out: Path | None = None,
    profile: str = "robobo_hardware", seed: int = 0, frame_size: tuple[int, int] | None = None, fov_deg: float | None = None,
    rise: float | None = None,
) -> FovMeasurement:  # fmt: skip
    """Measure the field of view of ``robot``'s phone (``HOST[:ROBOT_ID]``, or ``sim:SCENARIO``
    for a fake Robobo under ``profile`` sending frames of ``frame_size`` at ``fov_deg``) on
    ``frames`` frames of a ``colour`` card ``card_width`` m wide, its centre ``distance`` m from
    the lens; and its tilt, where the card's centre is ``rise`` m above the lens (negative:
    below). The robot does not move. Writes ``fov.json`` (the measurement and its inputs) and
    ``fov.png`` (the last frame, with the card's box and its centre line) into ``out``."""
    if frames < 1:
        raise ValueError(f"frames must be at least 1, got {frames}")
    _check_inputs(colour, card_width, distance, rise)  # before the robot is reached
    with contextlib.ExitStack() as stack:
        address, _ = robot_address(stack, robot, profile, seed=seed, frame_size=frame_size, fov_deg=fov_deg)
        link = RealRobobo(*address, camera=True).connect()
        stack.callback(link.close)
        taken = robot_frames(link, frames)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "fov.json").unlink(missing_ok=True)  # an earlier measurement's, were this one to fail
        try:
            picture = annotate(taken[-1], card_view(taken[-1], colour))
        except TargetNotMeasurable:
            picture = taken[-1]  # what the phone saw: it shows what went wrong
        cv2.imwrite(str(out / "fov.png"), picture)
    measured = measure_fov(taken, colour, card_width, distance, rise)
    if out is not None:
        inputs = {"robot": robot, "colour": colour, "card_width_m": card_width, "distance_m": distance, "height_m": rise}
        (out / "fov.json").write_text(json.dumps({**inputs, **measured.as_dict()}, indent=1) + "\n")
    return measured
