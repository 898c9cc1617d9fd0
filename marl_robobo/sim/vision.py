"""Colour-blob detection with OpenCV, for simulated frames and real phone frames alike.

A frame is an ordinary BGR ``uint8`` image. Each colour is one or more HSV ranges; the
largest connected blob of a colour is reported with its centroid, area and bounding box.

Red's hue wraps around 0 (it spans 170..179 and 0..10 in OpenCV's scale). Rather than two
ranges, red is thresholded on the HSV of the frame with its red and blue channels exchanged,
where every hue h becomes 120 - h (mod 180) and red lies whole around 120: one ``inRange``
instead of two and an ``or``, for the same pixels up to OpenCV's rounding of hue.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np


@dataclass(frozen=True)
class HSVRange:
    """Inclusive HSV bounds in OpenCV's scale: H in 0..179, S and V in 0..255."""

    lower: tuple[int, int, int]
    upper: tuple[int, int, int]


@dataclass(frozen=True)
class ColourThreshold:
    """HSV ranges of one colour. With ``reflected``, the ranges apply to the HSV of the frame
    with red and blue exchanged (hue 120 - h), where a red does not wrap around 0."""

    name: str
    ranges: tuple[HSVRange, ...]
    min_area: int = 1  # px: smaller blobs are noise
    reflected: bool = False


#: Thresholds that suit the simulator's colours and typical indoor phone frames.
DEFAULT_THRESHOLDS: dict[str, ColourThreshold] = {
    "green": ColourThreshold("green", (HSVRange((40, 80, 40), (85, 255, 255)),)),
    "red": ColourThreshold("red", (HSVRange((110, 100, 40), (130, 255, 255)),), reflected=True),  # hue 170..10
    "blue": ColourThreshold("blue", (HSVRange((95, 100, 40), (130, 255, 255)),)),
    "yellow": ColourThreshold("yellow", (HSVRange((20, 100, 40), (35, 255, 255)),)),
}


class Blob(NamedTuple):
    """The largest blob of one colour in a frame. Pixel units, origin top-left."""

    colour: str
    cx: float  # px, centroid column
    cy: float  # px, centroid row
    area: int  # px
    bbox: tuple[int, int, int, int]  # x, y, width, height in px
    frame_width: int
    frame_height: int

    @property
    def x(self) -> float:
        """Centroid column as a share of the width: 0 at the left edge, 1 at the right."""
        return self.cx / self.frame_width

    @property
    def area_fraction(self) -> float:
        return self.area / (self.frame_width * self.frame_height)


def colour_mask(hsv: np.ndarray, threshold: ColourThreshold) -> np.ndarray:
    mask = cv2.inRange(hsv, threshold.ranges[0].lower, threshold.ranges[0].upper)
    for extra in threshold.ranges[1:]:
        mask = cv2.bitwise_or(mask, cv2.inRange(hsv, extra.lower, extra.upper))
    return mask


def largest_blob(mask: np.ndarray, colour: str, min_area: int = 1) -> Blob | None:
    if not cv2.countNonZero(mask):
        return None
    # 16-bit labels take OpenCV's faster path; they suffice while a frame has fewer pixels
    # than a 16-bit label can count.
    ltype = cv2.CV_16U if mask.size < 65535 else cv2.CV_32S
    count, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=ltype)
    if count <= 1:
        return None
    best = 1 + int(stats[1:, cv2.CC_STAT_AREA].argmax())
    x, y, w, h, area = stats[best].tolist()
    if area < min_area:
        return None
    cx, cy = centroids[best].tolist()
    return Blob(colour, cx, cy, area, (x, y, w, h), mask.shape[1], mask.shape[0])


class BlobDetector:
    """Finds the largest blob of each configured colour in a BGR frame."""

    def __init__(self, colours=("green",), thresholds: dict[str, ColourThreshold] | None = None):
        table = {**DEFAULT_THRESHOLDS, **(thresholds or {})}
        unknown = [c for c in colours if c not in table]
        if unknown:
            raise KeyError(f"no HSV threshold for colour(s) {unknown}; known: {sorted(table)}")
        self.thresholds = tuple(table[c] for c in colours)
        self._plain = any(not t.reflected for t in self.thresholds)
        self._reflected = any(t.reflected for t in self.thresholds)

    def detect(self, frame_bgr: np.ndarray) -> dict[str, Blob | None]:
        return {t.name: largest_blob(mask, t.name, t.min_area) for t, mask in zip(self.thresholds, self._masks(frame_bgr))}

    def masks(self, frame_bgr: np.ndarray) -> dict[str, np.ndarray]:
        """Each colour's mask of a BGR frame: 255 where a pixel lies in its HSV ranges."""
        return {t.name: mask for t, mask in zip(self.thresholds, self._masks(frame_bgr))}

    def _masks(self, frame_bgr: np.ndarray) -> list[np.ndarray]:
        if frame_bgr.ndim != 3 or frame_bgr.shape[2] != 3 or frame_bgr.dtype != np.uint8:
            raise ValueError(f"expected a BGR uint8 image of shape (H, W, 3), got {frame_bgr.dtype} {frame_bgr.shape}")
        hsv = cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2HSV) if self._plain else None
        reflected = cv2.cvtColor(frame_bgr, cv2.COLOR_RGB2HSV) if self._reflected else None
        return [colour_mask(reflected if t.reflected else hsv, t) for t in self.thresholds]
