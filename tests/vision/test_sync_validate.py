"""Sync (LED pattern, cross-correlation, manual), overlay and validation on the rendered
clip of the synthetic run, whose clocks are known: t_log = t_video + t_first + lead."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli
from amoebot.shared.pilot_log import read_pilot_log
from amoebot.vision.calibrate import load_calibration
from amoebot.vision.sync import SyncError, find_pattern, led_pattern, led_signal, sync_led
from amoebot.vision.track_file import read_track


def expected_offset(clip) -> float:
    return clip.t_first + clip.run.log_lead_s


def test_led_sync_within_one_frame(clip):
    tr = read_track(clip.track)
    cal = load_calibration(clip.calib)
    t, sig, how = led_signal(clip.video, tr, cal)
    assert "deck LED" in how
    log = read_pilot_log(clip.run.log_path)
    res = sync_led(t, sig, log.sync["t"])
    assert res.method == "led"
    assert abs(res.offset_s - expected_offset(clip)) <= 1 / clip.fps
    # Partly lit frames at bit edges carry sub-frame timing.
    assert abs(res.offset_s - expected_offset(clip)) <= 0.5 / clip.fps
    assert abs(res.drift) < 1e-3          # two flashes: the drift is measured (and is 0)
    assert len(res.detail["led_events_video_s"]) == 2
    assert res.confidence > 0.9


def test_led_sync_measures_clock_drift():
    bits, period = led_pattern()
    fps, drift = 25.0, 2e-3                 # the camera clock runs 0.2 % fast
    t = np.arange(0, 40, 1 / fps)
    starts_true = np.array([2.0, 33.0])     # in video time
    sig = np.zeros_like(t)
    for s in starts_true:
        k = np.floor((t - s) / period).astype(int)
        inside = (k >= 0) & (k < len(bits))
        sig[inside] = 200 * bits[k[inside]]
    t_log = 7.0 + (1 + drift) * starts_true
    res = sync_led(t, sig + np.random.default_rng(1).normal(0, 3, len(t)), t_log)
    assert abs(res.drift - drift) < 2e-3
    assert np.max(np.abs(res.to_log(starts_true) - t_log)) < 1 / fps


def test_led_sync_pairs_flashes_when_the_camera_missed_one():
    bits, period = led_pattern()
    fps = 25.0
    t = np.arange(0, 30, 1 / fps)
    seen = np.array([3.0, 21.0])                # video time of the two flashes it saw
    sig = np.zeros_like(t)
    for s in seen:
        k = np.floor((t - s) / period).astype(int)
        inside = (k >= 0) & (k < len(bits))
        sig[inside] = 200 * bits[k[inside]]
    offset = 40.0
    t_log = np.array([31.0, 3.0 + offset, 21.0 + offset])   # first flash before recording
    res = sync_led(t, sig, t_log)
    assert abs(res.offset_s - offset) < 1 / fps
    assert "shift 1" in res.detail["pairing"]
    # The camera stopped after 10 s: one flash seen, three logged. Any of them fits, so
    # it is ambiguous unless a rough estimate (cross-correlation) is given.
    short = t < 10
    amb = sync_led(t[short], sig[short], t_log)
    assert "ambiguous" in amb.detail["pairing"] and amb.confidence <= 0.5
    good = sync_led(t[short], sig[short], t_log, hint_offset=offset + 0.3)
    assert abs(good.offset_s - offset) < 1 / fps
    # Periodic flashes (every 10 s) recorded in part: shifting the pairing by one flash
    # fits as well, so the motion (cross-correlation) must decide.
    t2 = np.arange(0, 35, 1 / fps)
    seen2 = np.array([5.0, 15.0, 25.0])
    sig2 = np.zeros_like(t2)
    for s in seen2:
        k = np.floor((t2 - s) / period).astype(int)
        inside = (k >= 0) & (k < len(bits))
        sig2[inside] = 200 * bits[k[inside]]
    log2 = np.array([-5.0, 5.0, 15.0, 25.0, 35.0]) + 100.0   # 4 flashes + one after the end
    assert "ambiguous" in sync_led(t2, sig2, log2).detail["pairing"]
    res2 = sync_led(t2, sig2, log2, hint_offset=101.5)
    assert abs(res2.offset_s - 100.0) < 1 / fps, res2.detail["pairing"]
    # A pairing that would put a logged flash inside the video unseen is rejected: with
    # the video running on after its last flash, only offset 100 explains it.
    t3 = np.arange(0, 40, 1 / fps)             # the video runs on 15 s past its last flash
    sig3 = np.concatenate([sig2, np.zeros(len(t3) - len(t2))])
    res3 = sync_led(t3, sig3, np.array([95.0, 105.0, 115.0, 125.0]))
    assert abs(res3.offset_s - 100.0) < 1 / fps and "ambiguous" not in \
        res3.detail["pairing"]


def test_led_auto_search_and_region(clip, tmp_path):
    import dataclasses

    tr = read_track(clip.track)
    cal = load_calibration(clip.calib)
    # Without the LED's position in the marker file: automatic search on the deck.
    cal.layout = dataclasses.replace(cal.layout, robot=dataclasses.replace(cal.layout.robot,
                                                                           led=None))
    t, sig, how = led_signal(clip.video, tr, cal)
    assert "automatic" in how
    log = read_pilot_log(clip.run.log_path)
    res = sync_led(t, sig, log.sync["t"])
    assert abs(res.offset_s - expected_offset(clip)) <= 1 / clip.fps
    # A fixed region far from the robot has no flashes: a clear error, not a guess.
    with pytest.raises(SyncError, match=r"hardly changes|no LED"):
        t, sig, _ = led_signal(clip.video, None, None, region=(0, 0, 20, 20))
        sync_led(t, sig, log.sync["t"])


def test_find_pattern_ignores_noise():
    bits, period = led_pattern()
    t = np.arange(0, 10, 1 / 30)
    on = (np.random.default_rng(0).random(len(t)) > 0.5).astype(float)
    assert find_pattern(t, on, bits, period, min_score=0.8) == []


def test_cli_sync_led_xcorr_and_manual(clip, tmp_path):
    r = CliRunner()
    out = tmp_path / "sync.json"
    res = r.invoke(cli, ["vision", "sync", clip.video, "--track", clip.track, "--log",
                         clip.run.log_path, "--out", str(out)])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["method"] == "led" and d["format"] == "amoebot-vision-sync"
    assert abs(d["offset_s"] - expected_offset(clip)) <= 1 / clip.fps
    # Fallback without a flash: cross-correlation of speed and yaw rate with the model.
    res = r.invoke(cli, ["vision", "sync", clip.video, "--track", clip.track, "--log",
                         clip.run.log_path, "--out", str(out), "--method", "xcorr"])
    assert res.exit_code == 0, res.output
    d = json.loads(out.read_text())
    assert d["method"] == "cross-correlation"
    assert abs(d["offset_s"] - expected_offset(clip)) < 0.1
    assert 0 < d["confidence"] <= 1
    res = r.invoke(cli, ["vision", "sync", clip.video, "--track", clip.track, "--log",
                         clip.run.log_path, "--out", str(out), "--offset", "2.5"])
    assert res.exit_code == 0
    assert json.loads(out.read_text())["offset_s"] == 2.5


def _library_with_period(tmp_path, period):
    from amoebot.vision.synthetic import write_demo_library

    return write_demo_library(tmp_path / "gaits.amoebot", period)


def test_validation_agrees_with_truth(clip):
    """The run's truth comes from the model, so model and tracked per-cycle motion agree."""
    from amoebot.shared.hydro import AmoebotModel
    from amoebot.shared.robot import load_robot
    from amoebot.vision.logtime import predicted_motion
    from amoebot.vision.sync import SyncResult
    from amoebot.vision.validate import cycles, summarise

    class Lib:
        names = ("forward", "turn_ccw")

        def predicted(self, name):
            return {"period_s": clip.run.period_s, "dx_per_cycle_m": 0.0,
                    "dy_per_cycle_m": 0.0, "dtheta_per_cycle_rad": 0.0}

    tr = read_track(clip.track)
    log = read_pilot_log(clip.run.log_path)
    sim = predicted_motion(log, AmoebotModel(load_robot()))
    sync = SyncResult("manual", expected_offset(clip))
    cyc = cycles(log, Lib(), sync.to_log(tr["t"]), tr.pose, sim.t, sim.g,
                 detected=np.isfinite(tr["det_x"]))
    assert {c.gait for c in cyc} == {"forward", "turn_ccw"}
    # The 2 s occlusion hides the end of the second forward cycle and the start of the
    # first turn cycle: flagged, not trusted.
    hidden = [(c.gait, c.index) for c in cyc if not c.observed]
    assert hidden == [("forward", 1), ("turn_ccw", 0)]
    # Tracked cycles against the truth's own cycles: the tracker is right...
    from amoebot.vision.validate import body_displacement
    for c in [c for c in cyc if c.observed]:
        a = clip.truth_at(np.array([sync.to_video(c.t0), sync.to_video(c.t1)]))
        truth_d = body_displacement(a[0], a[1])
        assert np.allclose(c.tracked[:2], truth_d[:2], atol=0.003), c
        assert abs(c.tracked[2] - truth_d[2]) < np.radians(1)
    # ... and the model from the logged shapes predicts the same motion.
    rows = summarise(cyc)
    fwd = next(r for r in rows if r["gait"] == "forward")
    turn = next(r for r in rows if r["gait"] == "turn_ccw")
    assert fwd["rms_error"][0] < 0.003 and turn["rms_error"][2] < np.radians(1.5)
    assert turn["tracked"][2] > 0.02          # it really turned counter-clockwise


def test_cli_validate_and_overlay(clip, tmp_path):
    lib = _library_with_period(tmp_path, clip.run.period_s)
    off = str(expected_offset(clip))
    r = CliRunner()
    res = r.invoke(cli, ["vision", "validate", "--track", clip.track, "--log",
                         clip.run.log_path, "--gaits", lib, "--offset", off, "--out-dir",
                         str(tmp_path / "val")])
    assert res.exit_code == 0, res.output
    assert "forward" in res.output and "turn_ccw" in res.output
    csv_text = (tmp_path / "val" / "validation.csv").read_text()
    assert csv_text.startswith("# amoebot validation v1")
    assert (tmp_path / "val" / "validation.png").stat().st_size > 10_000
    # Fitted coefficients (here: the description's with doubled drag) drive the model.
    from dataclasses import replace

    from amoebot.shared.coeffs_file import write_coefficients
    from amoebot.shared.robot import load_robot

    c = load_robot().coeffs("mass_quadratic")
    cf = write_coefficients(tmp_path / "c.json", replace(c, rho_q_y=2 * c.rho_q_y))
    res2 = r.invoke(cli, ["vision", "validate", "--track", clip.track, "--log",
                          clip.run.log_path, "--gaits", lib, "--offset", off, "--coeffs",
                          str(cf), "--out-dir", str(tmp_path / "val2")])
    assert res2.exit_code == 0, res2.output
    assert f"coefficients from {cf}" in res2.output.replace("\n", "")
    ov = tmp_path / "overlay.mp4"
    res = r.invoke(cli, ["vision", "overlay", clip.video, "--track", clip.track, "--log",
                         clip.run.log_path, "--offset", off, "--out", str(ov), "--quiet"])
    assert res.exit_code == 0, res.output
    assert "mp4v" in res.output and "H.264" in res.output
    import cv2

    cap = cv2.VideoCapture(str(ov))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == read_track(clip.track).n
    ok, frame = cap.read()
    assert ok and frame.shape[:2] == (480, 640)
    assert (tmp_path / "overlay.png").stat().st_size > 10_000
    res = r.invoke(cli, ["vision", "overlay", clip.video, "--track", clip.track, "--log",
                         clip.run.log_path, "--offset", off, "--out", str(tmp_path / "o.mkv")])
    assert res.exit_code == 1 and "mp4v" in res.output and "Traceback" not in res.output
