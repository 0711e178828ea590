"""Kalman filter details, the track file, and bad or awkward video: truncated, H.264,
no marker in view, wrong calibration."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.errors import FileFormatError
from amoebot.vision.calibrate import load_calibration
from amoebot.vision.kalman import FilterSettings, run_filter, wrap
from amoebot.vision.track import TrackError, track_video
from amoebot.vision.track_file import read_track, write_track


def test_filter_wraps_angles_across_pi():
    t = np.arange(0, 4, 0.05)
    th = wrap(3.0 + 0.5 * t)                      # crosses +pi -> -pi
    z = np.column_stack([0.1 * t, np.zeros_like(t), th])
    res = run_filter(t, z)
    np.testing.assert_allclose(wrap(res.x_smooth[:, 2] - (3.0 + 0.5 * t)), 0, atol=1e-3)
    assert np.all(np.diff(res.x_smooth[:, 2]) > 0)   # continuous, no 2 pi jump
    np.testing.assert_allclose(res.x_smooth[5:-5, 5], 0.5, atol=0.01)


def test_filter_gates_an_outlier_and_bridges_gaps():
    rng = np.random.default_rng(0)
    t = np.arange(0, 3, 1 / 30)
    truth = np.column_stack([0.2 + 0.05 * t, 0.3 - 0.02 * t, 0.1 * t])
    z = truth + rng.normal(0, [0.001, 0.001, 0.005], truth.shape)
    z[40] += [0.3, 0.0, 0.0]                        # a false detection 30 cm away
    z[50:70] = np.nan                               # 0.67 s without detections
    res = run_filter(t, z)
    assert res.quality[40] == "gated"
    assert all(q == "predicted" for q in res.quality[50:70])
    assert np.abs(res.x_smooth[:, 0] - truth[:, 0]).max() < 0.003


def test_filter_adapts_to_noisy_detections():
    """8 mm / 2.3 deg detection noise (a small, blurred marker): the measurement noise is
    estimated, detections are not gated away, and smoothing beats the raw detections."""
    rng = np.random.default_rng(0)
    t = np.arange(0, 10, 1 / 30)
    truth = np.column_stack([0.2 + 0.05 * t, 0.3 + 0.02 * np.sin(t), 0.3 * t])
    z = truth + rng.normal(0, [0.008, 0.008, 0.04], truth.shape)
    fixed = run_filter(t, z, adapt=False)
    res = run_filter(t, z)
    assert fixed.quality.count("gated") > 100            # the defaults are too confident
    assert res.quality.count("gated") < 5
    assert res.settings.sigma_pos == pytest.approx(0.008, rel=0.2)
    err = np.sqrt(np.mean((res.x_smooth[:, :2] - truth[:, :2]) ** 2))
    raw = np.sqrt(np.mean((z[:, :2] - truth[:, :2]) ** 2))
    assert err < raw / 3


def test_filter_resets_after_a_real_jump():
    t = np.arange(0, 3, 1 / 30)
    z = np.column_stack([np.where(t < 1.5, 0.2, 0.6), np.zeros_like(t), np.zeros_like(t)])
    res = run_filter(t, z, FilterSettings(reset_after=5))
    assert "reset" in res.quality
    assert abs(res.x_filt[-1, 0] - 0.6) < 1e-3
    # Smoothing does not reach across the reset: the track before the jump stays put.
    k = res.quality.index("reset")
    assert np.all(np.abs(res.x_smooth[: k - 6, 0] - 0.2) < 1e-3)
    assert np.all(np.abs(res.x_smooth[k:, 0] - 0.6) < 1e-3)


def test_filter_without_detections_is_an_error():
    with pytest.raises(ValueError, match="no detection"):
        run_filter(np.arange(3.0), np.full((3, 3), np.nan))


def test_track_file_round_trip_and_errors(tmp_path):
    from amoebot.vision.track_file import COLUMNS

    n = 5
    cols = {c: np.linspace(0, 1, n) + i for i, c in enumerate(COLUMNS[:-1])}
    cols["t"] = np.arange(n) * 0.04
    cols["det_x"][2] = np.nan
    cols["quality"] = ["detected", "detected", "predicted", "gated", "reset"]
    p = tmp_path / "t.csv"
    write_track(p, cols, {"source": "x.avi"})
    tr = read_track(p)
    assert tr.meta["source"] == "x.avi"
    assert np.isnan(tr["det_x"][2]) and tr["quality"][3] == "gated"
    np.testing.assert_allclose(tr["x"], cols["x"])
    assert p.read_text().splitlines()[-n - 1].startswith("t,x,y,theta,")
    text = p.read_text()
    (tmp_path / "a.csv").write_text(text.replace("t,x,y,theta,", "t,xx,y,theta,"))
    with pytest.raises(FileFormatError, match=r"missing column\(s\) x \(m\)"):
        read_track(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text(text.replace(",gated", ",maybe"))
    with pytest.raises(FileFormatError, match="unknown flag 'maybe'"):
        read_track(tmp_path / "b.csv")
    (tmp_path / "c.csv").write_text("t,x\n")
    with pytest.raises(FileFormatError, match="not an amoebot track file"):
        read_track(tmp_path / "c.csv")
    from amoebot.shared.track_file import read_track as shared_read
    assert shared_read(p).n == n
    from scipy.io import loadmat

    from amoebot.vision.track_file import export_track_mat
    export_track_mat(tr, tmp_path / "t.mat")
    m = loadmat(tmp_path / "t.mat")
    np.testing.assert_allclose(m["track"]["x"][0, 0].ravel(), cols["x"])
    assert str(m["units"]["omega"][0, 0][0]) == "rad/s"


@pytest.fixture(scope="module")
def short_clip(clip, tmp_path_factory):
    """The first 1.5 s of the session clip re-rendered (fast tests of failure modes)."""
    from amoebot.vision.markers import load_tank_markers
    from amoebot.vision.render import RenderOptions, render_video

    d = tmp_path_factory.mktemp("short")
    video = str(d / "short.avi")
    render_video(clip.truth, video, _robot(), load_tank_markers(clip.markers),
                 RenderOptions(fps=20, t_start=0.0, t_end=1.5), progress=False)
    return video


def _robot():
    from amoebot.shared.robot import load_robot

    return load_robot()


def test_truncated_video_keeps_the_frames_so_far(clip, short_clip, tmp_path):
    data = open(short_clip, "rb").read()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "track.csv"
    res = CliRunner().invoke(cli, ["vision", "track", str(cut), "--calib", clip.calib,
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 1
    assert "truncated or corrupt" in res.output and "frames tracked so far" in res.output
    assert "Traceback" not in res.output
    tr = read_track(out)
    assert 5 < tr.n < 31
    assert "truncated" in tr.meta["stopped"]


def test_no_marker_gives_a_diagnosis_not_a_file(clip, tmp_path):
    import json

    from amoebot.vision.markers import default_layout
    from amoebot.vision.render import RenderOptions, render_video

    # The robot carries a 6x6 marker, the calibration expects 4x4: never found.
    layout = default_layout(clip.truth.tank_m, robot_size=0.08)
    d = layout.to_json()
    d["dictionary"] = "DICT_6X6_250"
    p = tmp_path / "m6.json"
    p.write_text(json.dumps(d))
    from amoebot.vision.markers import load_tank_markers
    video = str(tmp_path / "six.avi")
    render_video(clip.truth, video, _robot(), load_tank_markers(p),
                 RenderOptions(fps=10, t_end=0.8), progress=False)
    out = tmp_path / "t.csv"
    with pytest.raises(TrackError) as e:
        track_video(video, load_calibration(clip.calib), out, progress=False)
    msg = str(e.value)
    assert "was not found in any frame" in msg and "DICT_6X6_250" in msg
    assert "px" in msg and "lighting" in msg
    assert not out.exists()


def test_wrong_calibration_size_is_refused(clip, tmp_path):
    from amoebot.vision.markers import load_tank_markers
    from amoebot.vision.render import RenderOptions, render_video

    video = str(tmp_path / "small.avi")
    render_video(clip.truth, video, _robot(), load_tank_markers(clip.markers),
                 RenderOptions(fps=10, t_end=0.3, size=(320, 240)), progress=False)
    res = CliRunner().invoke(cli, ["vision", "track", video, "--calib", clip.calib, "--out",
                                   str(tmp_path / "t.csv"), "--quiet"])
    assert res.exit_code == 1 and "320x240" in res.output and "640x480" in res.output


def test_h264_input_is_read(clip, short_clip, tmp_path):
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        pytest.skip("ffmpeg is not installed: cannot encode an H.264 test clip")
    enc = subprocess.run([ffmpeg, "-hide_banner", "-encoders"], capture_output=True,
                         text=True).stdout
    if "libx264" not in enc:
        pytest.skip("this ffmpeg has no libx264 encoder: cannot make an H.264 test clip")
    mov = tmp_path / "clip.mov"
    subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", short_clip, "-c:v", "libx264",
                    "-crf", "16", "-pix_fmt", "yuv420p", str(mov)], check=True)
    out = tmp_path / "track.csv"
    track_video(str(mov), load_calibration(clip.calib), out, progress=False)
    tr = read_track(out)
    assert tr.n == 31
    gt = clip.truth_at(tr["t"] - clip.t_first)      # this clip starts at truth t = 0
    assert np.sqrt(np.mean((tr["x"] - gt[:, 0]) ** 2 + (tr["y"] - gt[:, 1]) ** 2)) < 0.005
    np.testing.assert_allclose(np.diff(tr["t"]), 0.05, atol=1e-3)
    # Variable frame rate: a 0.5 s pause after frame 10. The tracker takes the file's
    # timestamps (not frame / fps), and an estimated frame count is not a truncation.
    vfr = tmp_path / "vfr.mkv"
    subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", short_clip, "-vf",
                    "settb=1/1000,setpts='(N/20+gte(N,10)*0.5)/TB'", "-fps_mode",
                    "passthrough", "-c:v", "libx264", "-crf", "16", "-pix_fmt", "yuv420p",
                    str(vfr)], check=True)
    track_video(str(vfr), load_calibration(clip.calib), out, progress=False)
    tv = read_track(out)
    assert tv.n == 31 and tv.meta["stopped"] == "end of video"
    dt = np.diff(tv["t"])
    np.testing.assert_allclose(dt[9], 0.55, atol=1e-3)
    np.testing.assert_allclose(np.delete(dt, 9), 0.05, atol=1e-3)
    content_t = np.where(np.arange(tv.n) >= 10, tv["t"] - 0.5, tv["t"])
    g2 = clip.truth_at(content_t - clip.t_first)
    assert np.sqrt(np.mean((tv["x"] - g2[:, 0]) ** 2 + (tv["y"] - g2[:, 1]) ** 2)) < 0.005


def test_render_cli_and_bad_truth_log(tmp_path, clip):
    r = CliRunner()
    bad = tmp_path / "bad.csv"
    bad.write_text("# amoebot truth log v1\n# tank: 1,1 m\nt,x,y\n0,0,0\n")
    res = r.invoke(cli, ["vision", "render", "--truth", str(bad), "--out",
                         str(tmp_path / "x.avi")])
    assert res.exit_code == 1 and "missing column" in res.output
    res = r.invoke(cli, ["vision", "render", "--truth", clip.run.truth_path, "--out",
                         str(tmp_path / "x.avi"), "--end", "0.3", "--fps", "10", "--quiet",
                         "--size", "320x240"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "x.avi.markers.json").exists()
    assert (tmp_path / "x.avi.render.json").exists()
    res = r.invoke(cli, ["vision", "render", "--truth", clip.run.truth_path, "--out",
                         str(tmp_path / "y.avi"), "--size", "big"])
    assert res.exit_code == 2 and "WxH" in res.output


def test_corrupt_bytes_mid_file_do_not_crash(clip, short_clip, tmp_path):
    """Damaged frames decode as garbage (or not at all): they become predicted frames, or
    the read stops with the truncation message; never a crash or a wild pose."""
    data = bytearray(open(short_clip, "rb").read())
    mid = len(data) // 2
    data[mid:mid + 3_000_000] = np.random.default_rng(0).integers(0, 256, 3_000_000,
                                                                 dtype=np.uint8).tobytes()
    bad = tmp_path / "bad.avi"
    bad.write_bytes(bytes(data))
    out = tmp_path / "t.csv"
    try:
        track_video(str(bad), load_calibration(clip.calib), out, progress=False)
    except TrackError as exc:
        assert "truncated or corrupt" in str(exc)
    tr = read_track(out)
    gt = clip.truth_at(tr["t"] - clip.t_first)
    assert np.hypot(tr["x"] - gt[:, 0], tr["y"] - gt[:, 1]).max() < 0.02
