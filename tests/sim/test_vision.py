"""The OpenCV blob detector on frames drawn with OpenCV, as a real phone frame would come."""

import cv2
import numpy as np
import pytest

from marl_robobo.sim import BlobDetector
from marl_robobo.sim.vision import ColourThreshold, HSVRange


def canvas(h=240, w=320):
    frame = np.full((h, w, 3), (110, 115, 120), np.uint8)  # a greyish floor
    return frame


def test_finds_a_green_blob_where_it_was_drawn():
    frame = canvas()
    cv2.circle(frame, (250, 60), 20, (30, 200, 40), -1)
    blob = BlobDetector(("green",)).detect(frame)["green"]
    assert blob.cx == pytest.approx(250, abs=0.5) and blob.cy == pytest.approx(60, abs=0.5)
    assert blob.area == pytest.approx(np.pi * 20**2, rel=0.05)
    x, y, w, h = blob.bbox
    assert (x, y, w, h) == (230, 40, 41, 41)


def test_reports_the_largest_blob():
    frame = canvas()
    cv2.circle(frame, (50, 50), 8, (30, 200, 40), -1)
    cv2.rectangle(frame, (150, 100), (210, 160), (30, 200, 40), -1)
    blob = BlobDetector(("green",)).detect(frame)["green"]
    assert blob.cx == pytest.approx(180, abs=0.5) and blob.area == 61 * 61


def test_red_wraps_around_hue_zero():
    frame = canvas()
    cv2.circle(frame, (100, 100), 15, (20, 20, 220), -1)  # hue near 0
    cv2.circle(frame, (200, 100), 25, (60, 10, 200), -1)  # hue near 175
    blobs = BlobDetector(("red", "green")).detect(frame)
    assert blobs["red"].cx == pytest.approx(200, abs=0.5)
    assert blobs["green"] is None


def test_grey_frame_has_no_blobs():
    assert all(b is None for b in BlobDetector(("green", "red", "blue")).detect(canvas()).values())


def test_thresholds_are_configurable():
    frame = canvas()
    cv2.circle(frame, (100, 100), 15, (0, 200, 255), -1)  # orange-yellow
    custom = {"yellow": ColourThreshold("yellow", (HSVRange((15, 100, 100), (35, 255, 255)),), min_area=10)}
    assert BlobDetector(("yellow",), custom).detect(frame)["yellow"] is not None


def test_bad_frames_and_colours_are_clear_errors():
    with pytest.raises(ValueError, match="BGR uint8"):
        BlobDetector().detect(np.zeros((10, 10), np.uint8))
    with pytest.raises(KeyError, match="no HSV threshold"):
        BlobDetector(("purple",))


def test_reflected_red_selects_what_two_wrapped_ranges_select():
    # Every 8-bit colour, thresholded both ways: the same pixels up to OpenCV's rounding of hue.
    v = np.arange(0, 256, 3, dtype=np.uint8)
    b, g, r = np.meshgrid(v, v, v, indexing="ij")
    frame = np.stack([b, g, r], -1).reshape(-1, len(v), 3)
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    wrapped = cv2.inRange(hsv, (0, 100, 40), (10, 255, 255)) | cv2.inRange(hsv, (170, 100, 40), (179, 255, 255))
    red = BlobDetector(("red",)).thresholds[0]
    reflected = cv2.inRange(cv2.cvtColor(frame, cv2.COLOR_RGB2HSV), red.ranges[0].lower, red.ranges[0].upper)
    assert wrapped.sum() > 0
    assert (wrapped != reflected).sum() / (wrapped > 0).sum() < 0.01
