"""Bad inputs to the vision commands: one clean line, exit code 1, never a traceback."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from amoebot.cli import cli


def _run(*args):
    res = CliRunner().invoke(cli, ["vision", *args])
    assert "Traceback" not in res.output
    return res


def _log_without(clip, tmp_path, kind):
    lines = open(clip.run.log_path).read().splitlines()
    keep = [ln for ln in lines if json.loads(ln).get("type") != kind]
    p = tmp_path / f"no_{kind}.jsonl"
    p.write_text("\n".join(keep) + "\n")
    return str(p)


def test_missing_video(clip, tmp_path):
    res = _run("track", str(tmp_path / "none.mov"), "--calib", clip.calib, "--out",
               str(tmp_path / "t.csv"))
    assert res.exit_code == 1 and "no such video file" in res.output


def test_not_a_video(clip, tmp_path):
    p = tmp_path / "junk.mov"
    p.write_bytes(b"not a video at all" * 100)
    res = _run("track", str(p), "--calib", clip.calib, "--out", str(tmp_path / "t.csv"))
    assert res.exit_code == 1 and "cannot open this video" in res.output


def test_calibrate_unreadable_image(clip, tmp_path):
    p = tmp_path / "x.png"
    p.write_bytes(b"no png")
    res = _run("calibrate", str(p), "--tank-markers", clip.markers, "--out",
               str(tmp_path / "c.json"))
    assert res.exit_code == 1 and "cannot read image" in res.output


def test_led_sync_without_sync_record(clip, tmp_path):
    log = _log_without(clip, tmp_path, "sync")
    res = _run("sync", clip.video, "--track", clip.track, "--log", log, "--out",
               str(tmp_path / "s.json"), "--method", "led")
    assert res.exit_code == 1 and "no sync record" in res.output
    # auto: falls back to cross-correlation and says so
    res = _run("sync", clip.video, "--track", clip.track, "--log", log, "--out",
               str(tmp_path / "s.json"))
    assert res.exit_code == 0 and "fell back to cross-correlation" in res.output


def test_validate_without_windows_or_cycles(clip, tmp_path):
    log = _log_without(clip, tmp_path, "window")
    res = _run("validate", "--track", clip.track, "--log", log, "--gaits",
               str(clip.dir / "nope.amoebot"), "--offset", "1.55")
    assert res.exit_code == 1 and "nope.amoebot" in res.output
    from amoebot.vision.synthetic import write_demo_library

    lib = write_demo_library(tmp_path / "g.amoebot", 100.0)   # cycles longer than the run
    res = _run("validate", "--track", clip.track, "--log", log, "--gaits", lib,
               "--offset", "1.55", "--shapes", "windows")
    assert res.exit_code == 1 and "no window records" in res.output
    res = _run("validate", "--track", clip.track, "--log", clip.run.log_path, "--gaits", lib,
               "--offset", "1.55", "--out-dir", str(tmp_path))
    assert res.exit_code == 1 and "no complete gait cycle" in res.output


def test_overlay_needs_its_calibration(clip, tmp_path):
    text = open(clip.track).read().replace(f"# calib: {clip.calib}", "# calib: gone.json")
    tr = tmp_path / "track.csv"
    tr.write_text(text)
    res = _run("overlay", clip.video, "--track", str(tr), "--log", clip.run.log_path,
               "--offset", "1.55", "--out", str(tmp_path / "o.mp4"))
    assert res.exit_code == 1 and "gone.json" in res.output and "--calib" in res.output



@pytest.mark.parametrize("args, msg", [
    (["--size", "10x10"], "at least 64x48"),
    (["--fps", "0"], "must be positive"),
    (["--occlusion", "3:2"], "T1 > T0"),
    (["--occlusion", "3"], "2 comma-separated numbers (s)"),
    (["--dropout", "1.5"], "fraction in [0, 1]"),
    (["--distortion", "0.1,0.2"], "5 comma-separated numbers"),
])
def test_render_bad_options(clip, tmp_path, args, msg):
    res = _run("render", "--truth", clip.run.truth_path, "--out", str(tmp_path / "x.avi"),
               *args)
    assert res.exit_code == 2 and msg in res.output


def test_sync_region_outside_the_frame(clip, tmp_path):
    res = _run("sync", clip.video, "--track", clip.track, "--log", clip.run.log_path,
               "--out", str(tmp_path / "s.json"), "--method", "led", "--led-region",
               "5000,5000,10,10")
    assert res.exit_code == 1 and "outside" in res.output


def test_calibrate_bad_board(clip, tmp_path):
    res = _run("calibrate", clip.video, "--tank-markers", clip.markers, "--out",
               str(tmp_path / "c.json"), "--charuco", clip.video, "--board", "7,5")
    assert res.exit_code == 2 and "--board needs 4" in res.output
    res = _run("calibrate", clip.video, "--tank-markers", clip.markers, "--out",
               str(tmp_path / "c.json"), "--charuco", clip.video, "--board",
               "7,5,0.1,0.075")
    assert res.exit_code == 1 and "ChArUco board" in res.output
