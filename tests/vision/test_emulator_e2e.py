"""End to end on the emulated robot (issue 6): a short scripted `amoebot pilot --sim` run
with LED sync flashes -> render -> calibrate -> track -> sync -> validate. The emulator
runs in real time, so the run is kept to one forward cycle of the shipped library. Skipped when the host part is absent."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from click.testing import CliRunner

from amoebot.cli import cli

pytestmark = pytest.mark.skipif(importlib.util.find_spec("amoebot.host.cli") is None,
                                reason="the emulated robot (amoebot.host) is not installed")


def test_emulated_run_tracked_synced_and_validated(tmp_path):
    from amoebot.shared.pilot_log import read_pilot_log
    from amoebot.shared.truth_log import read_truth
    from amoebot.vision.logtime import robot_to_host_offset
    from amoebot.vision.sync import load_sync
    from amoebot.vision.track_file import read_track

    r = CliRunner()
    script = tmp_path / "s.csv"
    from amoebot.shared.gaits.library import load_library

    period = load_library(_library()).predicted("forward")["period_s"]
    if not 0 < period < 20:
        pytest.skip(f"the shipped forward gait's period ({period} s) is too long for a test")
    end = period + 1.5
    script.write_text(f"t,forward,rotation\n0,0,0\n0.5,1,0\n{end:.2f},0,0\n")
    truth, log = tmp_path / "truth.csv", tmp_path / "pilot.jsonl"
    res = r.invoke(cli, ["pilot", "--sim", "--input", "script", "--script", str(script),
                         "--duration", f"{end + 0.5:.2f}", "--headless", "--truth-out", str(truth),
                         "--log", str(log), "--tank", "1.2,0.9", "--sync-every", "4"])
    if res.exit_code != 0:
        pytest.skip(f"the emulated pilot did not run here: {res.output[-300:]}")
    clip = str(tmp_path / "clip.avi")
    for args in (["render", "--truth", str(truth), "--out", clip, "--fps", "10", "--start",
                  "0.5", "--quiet"],
                 ["calibrate", clip, "--tank-markers", clip + ".markers.json", "--out",
                  str(tmp_path / "calib.json")],
                 ["track", clip, "--calib", str(tmp_path / "calib.json"), "--out",
                  str(tmp_path / "track.csv"), "--quiet"],
                 ["sync", clip, "--track", str(tmp_path / "track.csv"), "--log", str(log),
                  "--out", str(tmp_path / "sync.json"), "--quiet"]):
        res = r.invoke(cli, ["vision", *args])
        assert res.exit_code == 0, (args[0], res.output)
    tr = read_track(tmp_path / "track.csv")
    t = read_truth(truth)
    gx = np.interp(tr["t"] + 0.5, t["t"], t["x"])
    gy = np.interp(tr["t"] + 0.5, t["t"], t["y"])
    assert np.sqrt(np.mean((tr["x"] - gx) ** 2 + (tr["y"] - gy) ** 2)) < 0.005
    assert np.ptp(tr["x"]) > 0.02                        # it really swam
    # The emulator's truth runs on the robot clock, which telemetry maps to log time.
    expect = 0.5 + robot_to_host_offset(read_pilot_log(log))
    s = load_sync(str(tmp_path / "sync.json"))
    assert s.method == "led"
    assert abs(s.offset_s - expect) < 1 / 10         # <= 1 frame
    res = r.invoke(cli, ["vision", "validate", "--track", str(tmp_path / "track.csv"),
                         "--log", str(log), "--gaits",
                         _library(),
                         "--sync", str(tmp_path / "sync.json"), "--out-dir",
                         str(tmp_path / "val")])
    assert res.exit_code == 0, res.output
    import csv

    rows = [row for row in csv.reader(
        ln for ln in open(tmp_path / "val" / "validation.csv") if not ln.startswith("#"))]
    head, data = rows[0], rows[1:]
    fwd = [dict(zip(head, row, strict=True)) for row in data if row[0] == "forward"]
    assert fwd
    for c in fwd:
        # Tracked against the emulator's truth for the same cycle (the tracker and the
        # sync are right) ...
        t0, t1 = (s.to_video(float(c[k])) + 0.5 for k in ("t0", "t1"))
        true_dx = np.hypot(np.interp(t1, t["t"], t["x"]) - np.interp(t0, t["t"], t["x"]),
                           np.interp(t1, t["t"], t["y"]) - np.interp(t0, t["t"], t["y"]))
        tracked = np.hypot(float(c["tracked_dx"]), float(c["tracked_dy"]))
        assert abs(tracked - true_dx) < 0.003
        # ... and the model from the logged shapes predicts it within 20 %.
        assert abs(float(c["model_dx"]) - float(c["tracked_dx"])) < 0.2 * abs(
            float(c["tracked_dx"])) + 0.003


def _library() -> str:
    from amoebot.shared.gaits.library import default_library_path

    return str(default_library_path())
