"""Track the robot's deck marker through a video: detect -> pose -> Kalman -> RTS.

Units: pose (x m, y m, theta rad) in the tank frame, t s from the video's own timestamps,
image positions px. theta is the robot's heading (+x body axis, the "front") measured
counter-clockwise from tank +x.

Per frame: detect the deck marker in a window around where it is expected (the full frame
when it was lost), map its corners to the tank plane with the marker-height correction,
and take the centre and the heading from the four corners; then `kalman.run_filter`.
A truncated video keeps the frames read so far (the track is written, then the error is
raised); a video in which the marker is never found gets a diagnosis instead of a file.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amoebot import __version__
from amoebot.shared.errors import AmoebotError
from amoebot.vision.calibrate import Calibration
from amoebot.vision.detect import MarkerDetector
from amoebot.vision.kalman import FilterSettings, run_filter
from amoebot.vision.track_file import write_track
from amoebot.vision.video import VideoReader


class TrackError(AmoebotError):
    """The marker could not be tracked (with a diagnosis), or the video stopped early."""


def pose_from_corners(cal: Calibration, corners_px: np.ndarray) -> np.ndarray:
    """(4, 2) deck-marker corners TL, TR, BR, BL (px) -> body pose (x m, y m, theta rad)."""
    rm = cal.layout.robot
    P = cal.tank_point(corners_px, rm.height)
    centre = P.mean(axis=0)
    front = (P[0] + P[1]) - (P[2] + P[3])     # toward the marker's top edge = body +x
    left = (P[0] + P[3]) - (P[1] + P[2])      # toward its left edge = body +y
    # Average the two edge directions (left rotated by -90 deg is front).
    d = front + np.array([left[1], -left[0]])
    theta = float(np.arctan2(d[1], d[0]))
    c, s = np.cos(theta), np.sin(theta)
    ox, oy = rm.offset
    origin = centre - np.array([c * ox - s * oy, s * ox + c * oy])
    return np.array([origin[0], origin[1], theta])


@dataclass
class TrackStats:
    frames: int = 0
    detected: int = 0
    roi_hits: int = 0
    full_frame: int = 0
    seconds: dict[str, float] = field(default_factory=lambda: dict.fromkeys(
        ("decode", "detect", "pose", "filter"), 0.0))


def _roi(cal: Calibration, pose: np.ndarray, lost_frames: int) -> tuple[int, int, int, int]:
    rm = cal.layout.robot
    c, s = np.cos(pose[2]), np.sin(pose[2])
    ctr = pose[:2] + np.array([c * rm.offset[0] - s * rm.offset[1],
                               s * rm.offset[0] + c * rm.offset[1]])
    half = (1.5 + 0.5 * lost_frames) * rm.size
    pts = ctr + half * np.array([[-1, -1], [1, 1], [-1, 1], [1, -1]])
    uv = cal.image_point(pts, rm.height)
    x0, y0 = uv.min(axis=0)
    x1, y1 = uv.max(axis=0)
    return int(x0), int(y0), int(x1 - x0) + 1, int(y1 - y0) + 1


def diagnose_no_marker(video: str, cal: Calibration, frames: list[np.ndarray]) -> str:
    """Why the deck marker was never seen: dictionary, size in pixels, lighting."""
    rm = cal.layout.robot
    lines = [f"{video}: the deck marker (id {rm.id}, {cal.layout.dictionary}) was not found "
             f"in any frame; nothing written. Diagnosis:"]
    any_det = MarkerDetector(cal.layout.dictionary)
    ids: set[int] = set()
    rejected = 0
    for f in frames:
        ids |= set(any_det.detect(f))
        rejected += any_det.rejected_count(f)
    lines.append(f"- ids of {cal.layout.dictionary} seen: {sorted(ids) or 'none'}"
                 + (f" (expected {rm.id})" if ids else ""))
    others = []
    for name in ("DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_7X7_250",
                 "DICT_ARUCO_ORIGINAL", "DICT_APRILTAG_36h11"):
        if name == cal.layout.dictionary.upper():
            continue
        found = set()
        det = MarkerDetector(name)
        for f in frames[:3]:
            found |= set(det.detect(f))
        if found:
            others.append(f"{name} ids {sorted(found)}")
    if others:
        lines.append("- markers of other dictionaries are visible: " + "; ".join(others)
                     + " -> fix 'dictionary' in the marker file")
    centre = np.array(cal.layout.tank_m) / 2
    uv = cal.image_point(centre + np.array([[0.0, 0.0], [rm.size, 0.0]]), rm.height)
    side = float(np.linalg.norm(uv[1] - uv[0]))
    hint = " (too small: ArUco needs >= ~15 px; use a bigger marker or zoom in)" \
        if side < 15 else ""
    lines.append(f"- expected deck-marker side in the image: {side:.0f} px{hint} "
                 f"(robot.size = {rm.size} m in the marker file)")
    gray = np.stack([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in frames])
    sat = float(np.mean(gray >= 250) * 100)
    dark = float(np.mean(gray <= 10) * 100)
    lines.append(f"- lighting: mean grey {gray.mean():.0f}/255, {sat:.1f} % saturated, "
                 f"{dark:.1f} % black" + (" -> too dark" if gray.mean() < 40 else "")
                 + (" -> glare/overexposed" if sat > 5 else ""))
    lines.append(f"- {rejected} square candidates were rejected while decoding "
                 "(many: blur, glare or a wrong dictionary)")
    if (cal.size[0], cal.size[1]) != (frames[0].shape[1], frames[0].shape[0]):
        lines.append(f"- the calibration is for {cal.size[0]}x{cal.size[1]} px but the "
                     f"video is {frames[0].shape[1]}x{frames[0].shape[0]} px")
    return "\n".join(lines)


def track_video(video: str, cal: Calibration, out: str | Path, settings: FilterSettings
                | None = None, progress: bool = True, max_frames: int | None = None,
                calib_path: str = "") -> tuple[dict[str, Any], TrackStats]:
    """Track, write the track file, return (columns, stats). See the module docstring."""
    from amoebot.vision.progress import progress_bar

    rm = cal.layout.robot
    det = MarkerDetector(cal.layout.dictionary, [rm.id])
    # Full-frame searches on large frames alternate with ArUco3's faster pyramid search
    # (opencv_contrib #3151); the window search always uses the standard detector.
    big = cal.size[0] * cal.size[1] > 1_500_000
    det_fast = MarkerDetector(cal.layout.dictionary, [rm.id], aruco3=True) if big else det
    st = TrackStats()
    ts: list[float] = []
    zs: list[np.ndarray] = []
    sample_frames: list[np.ndarray] = []
    last: np.ndarray | None = None
    last_t = 0.0
    vel = np.zeros(3)
    lost = 0
    with VideoReader(video) as vr:
        if vr.size != tuple(cal.size):
            raise TrackError(f"{video}: the video is {vr.size[0]}x{vr.size[1]} px but the "
                             f"calibration is for {cal.size[0]}x{cal.size[1]} px")
        total = vr.frame_count if vr.frame_count > 0 else None
        if max_frames is not None and total is not None:
            total = min(total, max_frames)
        with progress_bar(f"track {Path(video).name}", total, enabled=progress) as advance:
            t_dec = time.perf_counter()
            for i, t, frame in vr.frames(max_frames=max_frames):
                t1 = time.perf_counter()
                st.seconds["decode"] += t1 - t_dec
                found: dict[int, np.ndarray] = {}
                if last is not None and lost < 15:
                    guess = last + vel * (t - last_t)
                    found = det.detect(frame, _roi(cal, guess, lost))
                    st.roi_hits += bool(found)
                if not found:
                    found = (det_fast if st.full_frame % 2 == 0 else det).detect(frame)
                    st.full_frame += 1
                t2 = time.perf_counter()
                st.seconds["detect"] += t2 - t1
                if rm.id in found:
                    z = pose_from_corners(cal, found[rm.id])
                    if last is not None:
                        z[2] = last[2] + (z[2] - last[2] + np.pi) % (2 * np.pi) - np.pi
                    if last is not None and lost == 0 and t > last_t:
                        vel = (z - last) / (t - last_t)
                    else:
                        vel = np.zeros(3)
                    last, last_t = z, t
                    lost = 0
                    st.detected += 1
                else:
                    z = np.full(3, np.nan)
                    lost += 1
                    if len(sample_frames) < 8 and i % 5 == 0:
                        sample_frames.append(frame)
                st.seconds["pose"] += time.perf_counter() - t2
                ts.append(t)
                zs.append(z)
                st.frames += 1
                advance()
                t_dec = time.perf_counter()
        stop_reason = vr.stop_reason
        meta_video = {"fps_header": f"{vr.fps:.6g}", "codec": vr.codec,
                      "frames_header": str(vr.frame_count)}
    if st.frames == 0:
        raise TrackError(stop_reason or f"{video}: no frame could be decoded")
    if st.detected == 0:
        raise TrackError(diagnose_no_marker(video, cal, sample_frames or [frame]))
    t_arr = np.array(ts)
    z_arr = np.array(zs)
    t3 = time.perf_counter()
    res = run_filter(t_arr, z_arr, settings)
    st.seconds["filter"] += time.perf_counter() - t3
    xs, Ps = res.x_smooth, res.P_smooth
    cols = {"t": t_arr, "x": xs[:, 0], "y": xs[:, 1], "theta": xs[:, 2],
            "frame": np.arange(len(t_arr)), "det_x": z_arr[:, 0], "det_y": z_arr[:, 1],
            "det_theta": z_arr[:, 2], "filt_x": res.x_filt[:, 0], "filt_y": res.x_filt[:, 1],
            "filt_theta": res.x_filt[:, 2], "smooth_x": xs[:, 0], "smooth_y": xs[:, 1],
            "smooth_theta": xs[:, 2], "vx": xs[:, 3], "vy": xs[:, 4], "omega": xs[:, 5],
            "var_x": Ps[:, 0, 0], "var_y": Ps[:, 1, 1], "var_theta": Ps[:, 2, 2],
            "cov_xy": Ps[:, 0, 1], "quality": res.quality}
    meta = {"source": str(video), "calib": calib_path, **meta_video,
            "frames_tracked": str(st.frames), "detections": str(st.detected),
            "tank": f"{cal.layout.tank_m[0]:.6g},{cal.layout.tank_m[1]:.6g} m",
            "deck_marker": f"id {rm.id} {cal.layout.dictionary} size {rm.size} m "
                           f"height {rm.height} m",
            "theta": "heading of body +x from tank +x, counter-clockwise, continuous",
            "measurement_sigma": f"{res.settings.sigma_pos:.3g} m, "
                                 f"{res.settings.sigma_theta:.3g} rad",
            "software": f"amoebot {__version__}",
            "stopped": stop_reason or "end of video"}
    write_track(out, cols, meta)
    if stop_reason:
        raise TrackError(f"{stop_reason}; wrote the {st.frames} frames tracked so far "
                         f"to {out}")
    return cols, st
