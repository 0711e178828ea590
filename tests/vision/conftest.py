"""Shared fixtures for the vision tests: one short synthetic run rendered once per session.

Units: s, m, rad, px. The clip is small (640x480 at 15 fps, ~12 s) so the suite stays fast.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from amoebot.shared.robot import load_robot


@dataclass
class Clip:
    dir: Path
    run: object
    truth: object
    video: str
    markers: str
    render: dict
    calib: str
    track: str
    t_first: float          # truth time of video frame 0 (s)
    fps: float
    occlusion: tuple[float, float]

    def truth_at(self, t_video: np.ndarray) -> np.ndarray:
        """Truth pose (n, 3) at video times (s)."""
        from amoebot.vision.render import interpolate_truth

        return interpolate_truth(self.truth, np.asarray(t_video) + self.t_first)[0]


VIDEO_START = 0.25   # truth time of the first frame (s): video and truth clocks differ
OCCLUSION = (4.6, 6.6)


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def clip(tmp_path_factory, robot) -> Clip:
    from amoebot.shared.truth_log import read_truth
    from amoebot.vision.calibrate import calibrate
    from amoebot.vision.markers import default_layout
    from amoebot.vision.render import RenderOptions, render_video
    from amoebot.vision.synthetic import make_run
    from amoebot.vision.track import track_video

    d = tmp_path_factory.mktemp("clip")
    script = (("forward", 0.45, 0.45, 0.007), ("turn_ccw", 0.1, 0.55, 0.007))
    run = make_run(d, robot, cycles_per_gait=2, script=script, latency_s=0.0)
    truth = read_truth(run.truth_path)
    layout = default_layout(truth.tank_m, robot_size=0.08)
    markers = str(d / "markers.json")
    layout.save(markers)
    video = str(d / "clip.avi")
    fps = 15.0
    opts = RenderOptions(fps=fps, dropout=0.1, occlusions=[OCCLUSION], exposure_s=0.01,
                         blur_samples=2, t_start=VIDEO_START, seed=3)
    meta = render_video(truth, video, robot, layout, opts, progress=False)
    cal = calibrate(video, layout)
    calib = str(d / "calib.json")
    cal.save(calib)
    track = str(d / "track.csv")
    track_video(video, cal, track, progress=False, calib_path=calib)
    return Clip(d, run, truth, video, markers, meta, calib, track, VIDEO_START, fps, OCCLUSION)
