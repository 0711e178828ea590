"""Markers, the layout file, calibration (homography, camera centre, marker height) and
their error messages."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.errors import FileFormatError
from amoebot.vision.calibrate import (
    CalibrationError,
    calibrate,
    focal_from_homography,
    load_calibration,
)
from amoebot.vision.camera import Camera
from amoebot.vision.markers import default_layout, load_tank_markers


def test_markers_command_writes_true_size_sheets(tmp_path):
    res = CliRunner().invoke(cli, ["vision", "markers", "--out", str(tmp_path / "m"),
                                   "--tank", "1.5,1.0", "--robot-size", "0.05", "--dpi", "200"])
    assert res.exit_code == 0, res.output
    layout = load_tank_markers(tmp_path / "m" / "tank_markers.json")
    assert layout.tank_m == (1.5, 1.0) and layout.robot.size == 0.05
    img = cv2.imread(str(tmp_path / "m" / "robot_10.png"), cv2.IMREAD_GRAYSCALE)
    side_px = round(0.05 / 0.0254 * 200)
    assert img.shape[0] == side_px + 2 * (side_px // 4)        # marker + quiet zone
    det = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    _, ids, _ = det.detectMarkers(img)
    assert list(np.asarray(ids).reshape(-1)) == [10]
    assert (tmp_path / "m" / "markers.pdf").read_bytes()[:4] == b"%PDF"


@pytest.mark.parametrize("args, msg", [
    (["--corner-ids", "0,1,2,10"], "must differ"),
    (["--robot-id", "99"], "0..49"),
    (["--tank", "1.2"], "2 comma-separated numbers (m)"),
    (["--dictionary", "DICT_9X9_1"], "unknown ArUco dictionary"),
])
def test_markers_bad_options(tmp_path, args, msg):
    res = CliRunner().invoke(cli, ["vision", "markers", "--out", str(tmp_path), *args])
    assert res.exit_code != 0 and msg in res.output and "Traceback" not in res.output


@pytest.mark.parametrize("edit, msg", [
    (lambda d: d.pop("robot"), "robot must be an object"),
    (lambda d: d["corners"][0].update(size=-0.1), "corners[0].size must be positive (m)"),
    (lambda d: d["corners"][1].update(id=d["robot"]["id"]), "must all differ"),
    (lambda d: d.update(format="x"), "not a tank-marker file"),
    (lambda d: d["robot"].update(offset=[0.1]), "robot.offset must be [x, y] in m"),
])
def test_marker_file_errors(tmp_path, edit, msg):
    d = default_layout((1.2, 0.9)).to_json()
    edit(d)
    p = tmp_path / "m.json"
    p.write_text(json.dumps(d))
    with pytest.raises(FileFormatError) as e:
        load_tank_markers(p)
    assert msg in str(e.value) and str(p) in str(e.value)


def test_calibration_recovers_the_camera(clip):
    cal = load_calibration(clip.calib)
    cam = clip.render["camera"]
    assert cal.meta["reprojection_rms_px"] < 0.5
    assert cal.meta["tank_rms_mm"] < 1.5
    assert cal.meta["inliers"] == 16
    np.testing.assert_allclose(cal.camera_centre_m, cam["C_m"], atol=0.1)
    # Tank points map back to where the camera sees them (plane z = 0 and at a height).
    c = Camera(np.array(cam["K_px"]), np.array(cam["R"]), np.array(cam["C_m"]),
               tuple(cam["size_px"]))
    xy = np.array([[0.3, 0.2], [0.9, 0.7], [0.6, 0.45]])
    for h in (0.0, 0.04):
        uv = c.project(np.column_stack([xy, np.full(3, h)]))
        np.testing.assert_allclose(cal.tank_point(uv, h), xy, atol=0.0015)
        np.testing.assert_allclose(cal.image_point(xy, h), uv, atol=0.3)


def test_marker_height_correction_matters(clip):
    """Ignoring the deck marker's 4 cm height would put the robot centimetres off."""
    cal = load_calibration(clip.calib)
    cam = clip.render["camera"]
    c = Camera(np.array(cam["K_px"]), np.array(cam["R"]), np.array(cam["C_m"]),
               tuple(cam["size_px"]))
    xy = np.array([[0.1, 0.1]])
    uv = c.project(np.column_stack([xy, [0.04]]))
    naive = cal.tank_point(uv, 0.0)
    assert np.linalg.norm(naive - xy) > 0.01
    assert np.linalg.norm(cal.tank_point(uv, 0.04) - xy) < 0.0015


def test_focal_length_from_homography():
    cam = Camera.over_tank((1.2, 0.9), (640, 480), 2.0, (0.3, -0.2))
    f = focal_from_homography(cam.homography_plane(0.0), cam.K[:2, 2])
    assert f == pytest.approx(cam.K[0, 0], rel=1e-6)
    straight = Camera.over_tank((1.2, 0.9), (640, 480), 2.0, (0.0, 0.0))
    assert focal_from_homography(straight.homography_plane(0.0), straight.K[:2, 2]) is None


def test_calibrate_cli_and_errors(clip, tmp_path):
    r = CliRunner()
    out = tmp_path / "c.json"
    res = r.invoke(cli, ["vision", "calibrate", clip.video, "--tank-markers", clip.markers,
                         "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "reprojection" in res.output and "px rms" in res.output
    # A still image works as well as a video.
    cap = cv2.VideoCapture(clip.video)
    ok, frame = cap.read()
    assert ok
    png = tmp_path / "frame.png"
    cv2.imwrite(str(png), frame)
    res = r.invoke(cli, ["vision", "calibrate", str(png), "--tank-markers", clip.markers,
                         "--out", str(out)])
    assert res.exit_code == 0, res.output
    # The wrong dictionary: a clear message naming it, exit 1, no traceback.
    d = json.loads(open(clip.markers).read())
    d["dictionary"] = "DICT_6X6_250"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    res = r.invoke(cli, ["vision", "calibrate", str(png), "--tank-markers", str(bad),
                         "--out", str(out)])
    assert res.exit_code == 1 and "DICT_6X6_250" in res.output
    assert "Traceback" not in res.output
    # A straight-down view needs the camera height.
    with pytest.raises(CalibrationError, match="camera-height"):
        _straight_down_calibration(tmp_path, None)
    cal = _straight_down_calibration(tmp_path, 2.0)
    assert cal.camera_centre_m[2] == 2.0
    np.testing.assert_allclose(cal.camera_centre_m[:2], [0.6, 0.45], atol=0.01)


def _straight_down_calibration(tmp_path, height):
    from amoebot.vision.render import RenderOptions, render_background

    layout = default_layout((1.2, 0.9))
    cam = Camera.over_tank((1.2, 0.9), (640, 480), 2.0, (0.0, 0.0))
    img = render_background(cam, layout)
    p = tmp_path / "straight.png"
    cv2.imwrite(str(p), img)
    assert RenderOptions().codec == "HFYU"
    return calibrate(str(p), layout, camera_height_m=height)


def test_calibration_file_errors(tmp_path):
    p = tmp_path / "c.json"
    p.write_text("{}")
    with pytest.raises(FileFormatError, match="not a calibration file"):
        load_calibration(p)
    with pytest.raises(FileFormatError, match="cannot read"):
        load_calibration(tmp_path / "missing.json")


def test_lens_calibration_from_charuco_fixes_distortion(clip, tmp_path):
    """A barrel-distorted camera: with a ChArUco clip the track meets the bounds; the
    pinhole-only calibration is measurably worse."""
    from amoebot.vision.track import track_video
    from amoebot.vision.track_file import read_track

    r = CliRunner()
    video, board = str(tmp_path / "dist.avi"), str(tmp_path / "board.avi")
    res = r.invoke(cli, ["vision", "render", "--truth", clip.run.truth_path, "--out", video,
                         "--tank-markers", clip.markers, "--start", "2.2", "--end", "3.7",
                         "--fps", "10", "--distortion", "-0.15,0.03,0,0,0", "--quiet",
                         "--charuco-out", board])
    assert res.exit_code == 0, res.output
    errs = {}
    for name, extra in (("lens", ["--charuco", board, "--board", "7,5,0.1,0.075"]),
                        ("pinhole", [])):
        out = tmp_path / f"{name}.json"
        res = r.invoke(cli, ["vision", "calibrate", video, "--tank-markers", clip.markers,
                             "--out", str(out), *extra])
        assert res.exit_code == 0, res.output
        track_video(video, load_calibration(out), tmp_path / f"{name}.csv", progress=False)
        tr = read_track(tmp_path / f"{name}.csv")
        gt = clip.truth_at(tr["t"] + 2.2 - clip.t_first)
        errs[name] = np.sqrt(np.mean((tr["x"] - gt[:, 0]) ** 2 + (tr["y"] - gt[:, 1]) ** 2))
    cal = load_calibration(tmp_path / "lens.json")
    assert cal.meta["lens"] == "charuco" and cal.meta["lens_rms_px"] < 0.5
    assert errs["lens"] < 0.005
    assert errs["pinhole"] > 2 * errs["lens"]


def test_pose_from_corners_with_marker_offset(clip):
    """A deck marker off the float centre and rotated: the body pose comes back exactly."""
    import dataclasses

    from amoebot.vision.outline_draw import to_world
    from amoebot.vision.track import pose_from_corners

    cal = load_calibration(clip.calib)
    rm = dataclasses.replace(cal.layout.robot, offset=(0.05, -0.02))
    cal.layout = dataclasses.replace(cal.layout, robot=rm)
    cam = clip.render["camera"]
    c = Camera(np.array(cam["K_px"]), np.array(cam["R"]), np.array(cam["C_m"]),
               tuple(cam["size_px"]))
    for pose in ([0.3, 0.6, 0.0], [0.9, 0.2, 2.5], [0.6, 0.45, -3.1]):
        corners = to_world(rm.corners_body(), pose)
        uv = c.project(np.column_stack([corners, np.full(4, rm.height)]))
        got = pose_from_corners(cal, uv)
        np.testing.assert_allclose(got[:2], pose[:2], atol=0.0015)
        assert abs(np.angle(np.exp(1j * (got[2] - pose[2])))) < np.radians(0.3)
