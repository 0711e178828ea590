"""End to end on the emulated robot (issue 6's `amoebot pilot --sim`), printed, not asserted:
a scripted 30 s run (forward, then turn_cw, LED sync flash every 10 s) -> truth log + pilot
log -> rendered video -> calibrate -> track -> sync (LED, and cross-correlation for
comparison) -> validate.
Prints the tracking error against the emulator's truth, the sync found (the pilot log and
the truth log share the emulator's clock up to the log's start), and the validation
table. Takes about 2 minutes (the emulator runs in real time).

    python3 benchmarks/vision_emulator_validation.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


def sh(*args: str) -> None:
    print("$", " ".join(args), flush=True)
    subprocess.run(args, check=True)


def main() -> None:
    from amoebot.shared.truth_log import read_truth
    from amoebot.vision.track_file import read_track

    with tempfile.TemporaryDirectory() as d:
        p = Path(d)
        (p / "s.csv").write_text("t,forward,rotation\n0,0,0\n1,1,0\n13,0,1\n25,0,0\n")
        amoebot = [sys.executable, "-m", "amoebot"]
        sh(*amoebot, "pilot", "--sim", "--input", "script", "--script", str(p / "s.csv"),
           "--duration", "30", "--headless", "--truth-out", str(p / "truth.csv"), "--log",
           str(p / "pilot.jsonl"), "--tank", "1.2,0.9", "--sync-every", "10")
        sh(*amoebot, "vision", "render", "--truth", str(p / "truth.csv"), "--out",
           str(p / "clip.avi"), "--fps", "15", "--start", "0.5", "--quiet")
        sh(*amoebot, "vision", "calibrate", str(p / "clip.avi"), "--tank-markers",
           str(p / "clip.avi.markers.json"), "--out", str(p / "calib.json"))
        sh(*amoebot, "vision", "track", str(p / "clip.avi"), "--calib", str(p / "calib.json"),
           "--out", str(p / "track.csv"), "--quiet")
        tr = read_track(p / "track.csv")
        truth = read_truth(p / "truth.csv")
        gx = np.interp(tr["t"] + 0.5, truth["t"], truth["x"])
        gy = np.interp(tr["t"] + 0.5, truth["t"], truth["y"])
        print(f"tracking RMS vs emulator truth: "
              f"{1000 * np.sqrt(np.mean((tr['x'] - gx) ** 2 + (tr['y'] - gy) ** 2)):.2f} mm")
        sh(*amoebot, "vision", "sync", str(p / "clip.avi"), "--track", str(p / "track.csv"),
           "--log", str(p / "pilot.jsonl"), "--out", str(p / "sync.json"))
        import json

        from amoebot.shared.pilot_log import read_pilot_log
        from amoebot.vision.logtime import robot_to_host_offset

        # The emulator's truth runs on the robot clock; the log maps it to host time.
        expect = 0.5 + robot_to_host_offset(read_pilot_log(p / "pilot.jsonl"))
        sh(*amoebot, "vision", "sync", str(p / "clip.avi"), "--track", str(p / "track.csv"),
           "--log", str(p / "pilot.jsonl"), "--out", str(p / "sync_x.json"), "--method",
           "xcorr", "--quiet")
        for name in ("sync.json", "sync_x.json"):
            d = json.loads((p / name).read_text())
            print(f"{d['method']}: offset {d['offset_s']:.4f} s, expected {expect:.4f} s "
                  f"(robot clock = truth clock, + telemetry latency): error "
                  f"{1000 * (d['offset_s'] - expect):+.1f} ms")
        sh(*amoebot, "vision", "validate", "--track", str(p / "track.csv"), "--log",
           str(p / "pilot.jsonl"), "--gaits",
           str(Path(__file__).resolve().parents[1] / "shared" / "data" / "gaits.amoebot"),
           "--sync", str(p / "sync.json"), "--out-dir", str(p / "val"))


if __name__ == "__main__":
    main()
