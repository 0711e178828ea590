"""Benchmark: tracking throughput on 1080p H.264 video, per stage (printed, not asserted).

Renders a synthetic 1920x1080 clip of the robot (HuffYUV), encodes it to H.264 with ffmpeg
(as the lab's Nikon D7000 writes, 23.976 fps), then tracks it and prints frames/s overall
and ms/frame for decode, detection (window around the predicted marker, full frame when
lost), pose and filtering. Goal: >= 48 fps (2x real time).

    python3 benchmarks/vision_track_1080p.py [--frames 240]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from amoebot.shared.robot import load_robot
from amoebot.shared.truth_log import read_truth
from amoebot.vision.calibrate import calibrate
from amoebot.vision.detect import MarkerDetector
from amoebot.vision.markers import default_layout
from amoebot.vision.render import RenderOptions, render_video
from amoebot.vision.synthetic import make_run
from amoebot.vision.track import track_video
from amoebot.vision.video import VideoReader


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=240)
    args = ap.parse_args()
    ffmpeg = shutil.which("ffmpeg")
    with tempfile.TemporaryDirectory() as d:
        robot = load_robot()
        run = make_run(d, robot, cycles_per_gait=1)
        truth = read_truth(run.truth_path)
        layout = default_layout(truth.tank_m, robot_size=0.08)
        fps = 23.976
        raw = str(Path(d) / "clip.avi")
        t0 = time.perf_counter()
        render_video(truth, raw, robot, layout,
                     RenderOptions(fps=fps, size=(1920, 1080), t_end=args.frames / fps,
                                   noise_sigma=2.0), progress=False)
        print(f"rendered {args.frames} frames 1920x1080 in {time.perf_counter() - t0:.1f} s")
        video = raw
        if ffmpeg:
            video = str(Path(d) / "clip.mov")
            subprocess.run([ffmpeg, "-loglevel", "error", "-y", "-i", raw, "-c:v", "libx264",
                            "-crf", "20", "-pix_fmt", "yuv420p", video], check=True)
            print("encoded H.264 (libx264, yuv420p) .mov")
        else:
            print("ffmpeg missing: benchmarking the HuffYUV clip instead of H.264")
        cal = calibrate(video, layout)
        # Decode alone (the floor for any tracker).
        t0 = time.perf_counter()
        with VideoReader(video) as vr:
            n = sum(1 for _ in vr.frames())
        dec = (time.perf_counter() - t0) / n
        print(f"decode only:            {1000 * dec:6.2f} ms/frame  ({1 / dec:6.1f} fps)")
        # Full-frame detection (what ROI tracking avoids), on a few frames.
        import cv2

        with VideoReader(video) as vr:
            frames = [f for _, _, f in vr.frames(max_frames=20)]
        for aruco3 in (False, True):
            det = MarkerDetector(layout.dictionary, [layout.robot.id], aruco3=aruco3)
            t0 = time.perf_counter()
            for f in frames:
                det.detect(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
            ms = 1000 * (time.perf_counter() - t0) / len(frames)
            print(f"full-frame detect{' (ArUco3)' if aruco3 else '         '}: {ms:6.2f} ms/frame")
        t0 = time.perf_counter()
        cols, st = track_video(video, cal, str(Path(d) / "track.csv"), progress=False)
        wall = time.perf_counter() - t0
        print(f"track: {st.frames} frames in {wall:.2f} s = {st.frames / wall:.1f} fps "
              f"(goal >= 48 fps); detections {st.detected}, window hits {st.roi_hits}, "
              f"full-frame searches {st.full_frame}")
        for k, v in st.seconds.items():
            print(f"  {k:7s} {1000 * v / st.frames:6.2f} ms/frame")
        gt = np.array([np.interp(cols["t"], truth["t"], truth[c]) for c in ("x", "y")]).T
        err = np.hypot(cols["x"] - gt[:, 0], cols["y"] - gt[:, 1])
        print(f"position RMS vs truth: {1000 * np.sqrt(np.mean(err ** 2)):.2f} mm")


if __name__ == "__main__":
    main()
