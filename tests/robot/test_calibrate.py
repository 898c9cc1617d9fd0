"""Measuring the phone's field of view: on frames a true pinhole camera projects (OpenCV's own
projection, a tilted camera included), and end to end on the fake Robobo's phone frames under
robobo_hardware, through the robot's protocol and the command line."""

import json
import math

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from marl_robobo.cli import main
from marl_robobo.robot.calibrate import TargetNotMeasurable, card_view, measure_fov, measure_robot_fov, robot_frames
from marl_robobo.robot.fake import FakeRobobo, Faults, free_robot_id
from marl_robobo.robot.real import RealRobobo, RobotLinkError
from marl_robobo.sim.reality import load_reality
from marl_robobo.sim.vision import BlobDetector, largest_blob

BLUE, GREY, WHITE = (200, 70, 40), (120, 120, 120), (235, 235, 235)  # BGR


def pinhole_frame(fov_deg, size=(480, 640), width=0.10, height=0.20, distance=0.35, tilt_deg=0.0, lateral=0.0, rise=None,
                  supersample=4):  # fmt: skip
    """A phone's frame of a card square to the robot, ``distance`` m ahead of the lens (along
    the floor) and ``lateral`` m to its right, its centre ``rise`` m above the lens (None: on
    the camera's axis when the camera looks down by ``tilt_deg``); projected with
    cv2.projectPoints and averaged down from ``supersample`` times the size, so that its edges
    are as a sensor's pixels gather them. Returns the frame and the straight distance from the
    lens to the card's centre."""
    w, h = size[0] * supersample, size[1] * supersample
    focal = (w / 2) / math.tan(math.radians(fov_deg) / 2)
    k = np.array([[focal, 0, w / 2], [0, focal, h / 2], [0, 0, 1]])
    tilt = math.radians(tilt_deg)
    drop = distance * math.tan(tilt) if rise is None else -rise
    centre = np.array([lateral, drop, distance])  # the robot's frame: x right, y down, z ahead
    corners = centre + np.array([[-width / 2, -height / 2, 0], [width / 2, -height / 2, 0],
                                 [width / 2, height / 2, 0], [-width / 2, height / 2, 0]])  # fmt: skip
    rotation = np.array([tilt, 0.0, 0.0])  # about the camera's x axis: its axis looks down by the tilt
    points, _ = cv2.projectPoints(corners, rotation, np.zeros(3), k, None)
    centre_px, _ = cv2.projectPoints(centre[None], rotation, np.zeros(3), k, None)
    if rise is None:
        assert np.allclose(centre_px.ravel(), (w / 2 + focal * lateral / np.linalg.norm(centre[1:]), h / 2))
    frame = np.empty((h, w, 3), np.uint8)
    frame[: h // 2], frame[h // 2 :] = WHITE, GREY  # a wall and the floor behind the card
    cv2.fillPoly(frame, [np.round(points.reshape(-1, 2) * 16).astype(np.int32)], BLUE, shift=4)
    return cv2.resize(frame, size, interpolation=cv2.INTER_AREA), float(np.linalg.norm(centre))


@pytest.mark.parametrize("fov_deg", [60.0, 80.0])
@pytest.mark.parametrize("tilt_deg", [0.0, 20.0])
def test_a_pinhole_cameras_field_of_view_is_measured_whatever_its_tilt(fov_deg, tilt_deg):
    frame, distance = pinhole_frame(fov_deg, tilt_deg=tilt_deg)
    measured = measure_fov([frame], "blue", 0.10, distance)
    assert measured.fov_deg == pytest.approx(fov_deg, abs=0.3)
    # The tilted card is a keystone: its bounding box is wider than its centre line, which
    # the measurement reads; taken from the box the field of view would come out narrower.
    view = card_view(frame, "blue")
    if tilt_deg:
        assert view.bbox[2] > view.width_px + 3
    assert view.cx == pytest.approx(frame.shape[1] / 2, abs=0.5) and view.cy == pytest.approx(frame.shape[0] / 2, abs=1.0)


@pytest.mark.parametrize("tilt_deg, rise, lateral", [(8.0, 0.0, 0.02), (-5.0, 0.0, 0.0), (20.0, -0.1, 0.0), (10.0, -0.03, -0.02)])
def test_a_pinhole_cameras_tilt_is_measured_from_where_the_cards_centre_shows(tilt_deg, rise, lateral):
    """The card's centre ``rise`` m above the lens (at its height, or below it), on the axis or
    beside it: the tilt from the row where its centre shows, whichever way the camera looks."""
    frame, distance = pinhole_frame(60.0, tilt_deg=tilt_deg, lateral=lateral, rise=rise)
    view = card_view(frame, "blue")
    assert abs(view.cy / frame.shape[0] - 0.5) > 0.04 or tilt_deg == 20.0  # off the frame's middle
    measured = measure_fov([frame], "blue", 0.10, distance, rise)
    assert measured.tilt_deg == pytest.approx(tilt_deg, abs=0.2) and measured.tilt_low_deg == measured.tilt_high_deg
    assert measured.fov_deg == pytest.approx(60.0, abs=0.3)
    assert measure_fov([frame], "blue", 0.10, distance).tilt_deg is None  # no height, no tilt
    # A centre 1 cm higher than said is 1.6 degrees at this distance: the tilt follows what it is told.
    assert measure_fov([frame], "blue", 0.10, distance, rise - 0.01).tilt_deg == pytest.approx(tilt_deg + 1.6, abs=0.3)


def test_a_card_off_the_axis_is_measured_with_its_distance_from_the_axis_taken_in():
    frame, distance = pinhole_frame(70.0, lateral=0.025)  # its centre 7 % of the frame right of the centre
    view = card_view(frame, "blue")
    assert 0.05 < view.cx / frame.shape[1] - 0.5 < 0.1
    assert measure_fov([frame], "blue", 0.10, distance).fov_deg == pytest.approx(70.0, abs=0.3)


def test_a_blurred_edge_is_read_where_it_is_and_not_where_the_colour_threshold_puts_it():
    frame, distance = pinhole_frame(80.0)
    sharp = card_view(frame, "blue")
    blurred = cv2.GaussianBlur(frame, (0, 0), 4.0)
    view = card_view(blurred, "blue")
    assert view.width_px == pytest.approx(sharp.width_px, abs=0.3)
    # The thresholded blob of the blurred frame is another width: what the halfway points avoid.
    blob = largest_blob(BlobDetector(("blue",)).masks(blurred)["blue"], "blue")
    assert abs(blob.bbox[2] - sharp.width_px) > 2
    assert measure_fov([blurred], "blue", 0.10, distance).fov_deg == pytest.approx(80.0, abs=0.3)


def test_frames_that_cannot_be_measured_say_what_to_change():
    frame, distance = pinhole_frame(60.0)
    with pytest.raises(TargetNotMeasurable, match="no green card"):
        card_view(frame, "green")
    off_centre, _ = pinhole_frame(60.0, lateral=0.08)
    with pytest.raises(TargetNotMeasurable, match=r"(19\.9|20\.0)% right of and 0\.0% below the frame's centre"):
        card_view(off_centre, "blue")
    too_near, _ = pinhole_frame(60.0, width=0.3, height=0.6, distance=0.1)
    with pytest.raises(TargetNotMeasurable, match="runs off the frame's edge"):
        card_view(too_near, "blue")
    too_narrow, _ = pinhole_frame(60.0, width=0.015, height=0.3)  # 18 px wide
    with pytest.raises(TargetNotMeasurable, match=r"1[78]\.\d px wide, under 20"):
        card_view(too_narrow, "blue")
    tall, _ = pinhole_frame(60.0, height=0.53)  # 5 px of background above and below it
    with pytest.raises(TargetNotMeasurable, match="top and bottom cannot be read"):
        card_view(tall, "blue")
    speck, _ = pinhole_frame(60.0, size=(64, 48), distance=1.0)  # 4 px by 8: less than a card
    with pytest.raises(TargetNotMeasurable, match="no blue card"):
        card_view(speck, "blue")
    with pytest.raises(KeyError, match=r"no HSV threshold for colour\(s\) \['purple'\]; known: \['blue', 'green', 'red', 'yellow'\]"):
        measure_fov([frame], "purple", 0.10, distance)
    with pytest.raises(ValueError, match="positive lengths"):
        measure_fov([frame], "blue", -0.10, distance)
    with pytest.raises(ValueError, match="more than 90 degrees"):
        measure_fov([frame], "blue", 0.10, 0.04)
    with pytest.raises(ValueError, match="cannot lie 0.4 m above the lens and 0.35 m from it"):
        measure_fov([frame], "blue", 0.10, distance, 0.4)


@pytest.mark.parametrize("fov_deg", [60.0, 80.0])
def test_the_fake_robots_phone_is_measured_through_the_robots_own_protocol(fov_deg):
    pytest.importorskip("robobopy.Robobo")
    # robobo_hardware's frames: blurred, noisy, JPEG; the card 35 cm straight ahead of the
    # lens at its height, the level camera_target's phone looking down by the profile's offset.
    measured = measure_robot_fov("sim:camera_target", 0.10, 0.35, "blue", frames=5, frame_size=(480, 640), fov_deg=fov_deg,
                                 rise=0.0)  # fmt: skip
    assert measured.frames == 5 and measured.frame_size == (480, 640)
    assert measured.fov_deg == pytest.approx(fov_deg, abs=1.0)
    assert measured.high_deg - measured.low_deg < 2.0
    assert measured.tilt_deg == pytest.approx(load_reality("robobo_hardware").camera.tilt_offset_deg, abs=0.3)
    assert measured.tilt_high_deg - measured.tilt_low_deg < 0.6


def test_the_command_prints_the_field_of_view_to_deploy_with_and_keeps_what_it_saw(tmp_path):
    pytest.importorskip("robobopy.Robobo")
    out = tmp_path / "fov"
    args = ["measure-fov", "--robot", "sim:camera_target", "--frame-size", "480x640", "--fov", "70", "--width", "0.1",
            "--distance", "0.35", "--height", "0", "--frames", "3", "--out", str(out)]  # fmt: skip
    result = CliRunner().invoke(main, [*args, "--colour", "blue"])
    assert result.exit_code == 0, result.output
    saved = json.loads((out / "fov.json").read_text())
    assert saved["fov_deg"] == pytest.approx(70.0, abs=1.0) and saved["frames"] == 3 and saved["colour"] == "blue"
    assert saved["tilt_deg"] == pytest.approx(2.0, abs=0.3) and saved["height_m"] == 0.0
    assert f"deploy with --camera-fov {saved['fov_deg']:.1f} --camera-tilt {saved['tilt_deg']:.1f}" in result.output
    assert cv2.imread(str(out / "fov.png")).shape == (640, 480, 3)
    # A card that is not in view: the command fails, says so, and keeps the frame to look at.
    result = CliRunner().invoke(main, [*args, "--colour", "green"])
    assert result.exit_code == 1 and "no green card" in result.output and "fov.png" in result.output
    assert not (out / "fov.json").exists()  # the first measurement's is not left to be taken for this one's
    result = CliRunner().invoke(main, ["measure-fov", "--robot", "192.0.2.1", "--frame-size", "480x640", "--width", "0.1",
                                       "--distance", "0.3"])  # fmt: skip
    assert result.exit_code == 2 and "a real robot sends its own frames" in result.output


def test_a_robot_that_sends_no_frames_is_a_clear_error():
    pytest.importorskip("robobopy.Robobo")
    with FakeRobobo("camera_target", robot_id=free_robot_id(), faults=Faults(stop_frames_after=0.0)) as fake:
        link = RealRobobo("127.0.0.1", fake.robot_id, timeout=10.0, camera=True).connect()
        try:
            with pytest.raises(RobotLinkError, match="no camera frame came from the robot for 0.5 s"):
                robot_frames(link, 3, timeout=0.5)
        finally:
            link.close()
