"""Synthetic overhead video of the robot from a ground-truth pose log (for tests).

Units: the truth log is t s, x m, y m, theta rad, a_L rad, a_R rad, D m, led 0/1 in the
tank frame; the camera is metres/pixels (see camera.py); exposure in s.

The scene is drawn with an ideal pinhole camera (tank, rim markers, floats, fins, white
deck plate with the ArUco marker at its height above the water, LED), then degraded the
way a real camera degrades it: motion blur (sub-frame averaging over the exposure),
a lighting gradient, lens distortion (cv2.remap), sensor noise, occasional glare that
washes the deck marker out (a dropped detection) and occlusions (a hand over the robot).
The default codec is HuffYUV (HFYU: lossless and fast to decode) so that ground-truth
tests measure the tracker, not the codec. Frame k is the exposure centred on t0 + k / fps.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amoebot.shared.errors import AmoebotError, FileFormatError
from amoebot.shared.fileio import write_json
from amoebot.shared.robot import Robot
from amoebot.vision.camera import Camera, distortion_maps
from amoebot.vision.markers import TankMarkers, aruco_dictionary, marker_image
from amoebot.vision.outline_draw import outline, to_world

WATER_BGR = (140, 105, 60)
RIM_BGR = (170, 170, 170)
FLOAT_BGR = (120, 200, 230)
FIN_BGR = (40, 120, 240)
DECK_BGR = (245, 245, 245)
HAND_BGR = (120, 150, 200)


@dataclass
class RenderOptions:
    fps: float = 30.0
    size: tuple[int, int] = (640, 480)
    camera_height_m: float = 2.0
    tilt_m: tuple[float, float] = (0.12, -0.08)
    distortion: tuple[float, ...] = ()          # OpenCV k1 k2 p1 p2 k3 (empty: none)
    noise_sigma: float = 2.0                    # 8-bit grey levels
    lighting: float = 0.25                      # relative gain drop across the frame
    exposure_s: float = 0.0                     # motion blur; 0 = instantaneous
    blur_samples: int = 4
    dropout: float = 0.0                        # fraction of frames with glare on the marker
    occlusions: list[tuple[float, float]] = field(default_factory=list)  # (t0, t1) s
    codec: str = "HFYU"
    seed: int = 0
    t_start: float | None = None
    t_end: float | None = None


def _stamp_marker(img: np.ndarray, bitmap: np.ndarray, corners_px: np.ndarray,
                  ss: int = 4) -> None:
    """Warp a marker bitmap onto img (BGR uint8, in place) so its outer corners TL, TR,
    BR, BL land on corners_px (pixel-centre convention). Rendered `ss` times finer and
    area-averaged down, so edges carry their true partial coverage (sub-pixel accurate
    corners, which is what the tracker's accuracy is tested against)."""
    S = bitmap.shape[0]
    src = np.array([[-0.5, -0.5], [S - 0.5, -0.5], [S - 0.5, S - 0.5], [-0.5, S - 0.5]],
                   dtype=np.float32)
    x0, y0 = np.floor(corners_px.min(axis=0)).astype(int) - 2
    x1, y1 = np.ceil(corners_px.max(axis=0)).astype(int) + 3
    h_img, w_img = img.shape[:2]
    x0c, y0c, x1c, y1c = max(x0, 0), max(y0, 0), min(x1, w_img), min(y1, h_img)
    if x1c <= x0c or y1c <= y0c:
        return
    # coarse pixel u -> fine pixel (u - x0 + 0.5) * ss - 0.5
    fine = (corners_px - [x0c, y0c] + 0.5) * ss - 0.5
    M = cv2.getPerspectiveTransform(src, fine.astype(np.float32))
    size = ((x1c - x0c) * ss, (y1c - y0c) * ss)
    warped = cv2.warpPerspective(bitmap.astype(np.float32), M, size, flags=cv2.INTER_NEAREST,
                                 borderMode=cv2.BORDER_CONSTANT, borderValue=255)
    mask = cv2.warpPerspective(np.ones(bitmap.shape, np.float32), M, size,
                               flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=0)
    coarse = (size[0] // ss, size[1] // ss)
    wsum = cv2.resize(warped * mask, coarse, interpolation=cv2.INTER_AREA)
    m = cv2.resize(mask, coarse, interpolation=cv2.INTER_AREA)[..., None]
    roi = img[y0c:y1c, x0c:x1c].astype(np.float32)
    roi = roi * (1 - m) + wsum[..., None]
    img[y0c:y1c, x0c:x1c] = np.clip(roi + 0.5, 0, 255).astype(np.uint8)


def _bitmap_for(dictionary: str, marker_id: int, side_px: float) -> np.ndarray:
    # Finer than the 4x supersampled projection, so nearest-neighbour warping is exact.
    cells = aruco_dictionary(dictionary).markerSize + 2
    k = max(int(np.ceil(8 * side_px / cells)), 1)
    return marker_image(dictionary, marker_id, cells * k)


def _poly(img: np.ndarray, cam: Camera, pts_xy: np.ndarray, z: float, color: Any,
          filled: bool = True, thickness: int = 2) -> None:
    P = np.column_stack([pts_xy, np.full(len(pts_xy), z)])
    uv = cam.project_ideal(P)
    pts = np.round(uv * 16).astype(np.int32).reshape(-1, 1, 2)  # 4 fractional bits
    if filled:
        cv2.fillPoly(img, [pts], color, lineType=cv2.LINE_AA, shift=4)
    else:
        cv2.polylines(img, [pts], False, color, thickness, lineType=cv2.LINE_AA, shift=4)


def render_background(cam: Camera, layout: TankMarkers) -> np.ndarray:
    w, h = cam.size
    img = np.empty((h, w, 3), np.uint8)
    img[:] = RIM_BGR
    W, H = layout.tank_m
    _poly(img, cam, np.array([[0, 0], [W, 0], [W, H], [0, H]], float), 0.0, WATER_BGR)
    for c in layout.corners:
        q = c.size * 0.75
        white = np.array([[c.x - q, c.y - q], [c.x + q, c.y - q], [c.x + q, c.y + q],
                          [c.x - q, c.y + q]])
        _poly(img, cam, white, 0.0, (255, 255, 255))
        uv = cam.project_ideal(np.column_stack([c.corners_tank(), np.zeros(4)]))
        side = np.linalg.norm(uv[1] - uv[0])
        _stamp_marker(img, cv2.cvtColor(_bitmap_for(layout.dictionary, c.id, side),
                                        cv2.COLOR_GRAY2BGR)[..., 0], uv)
    return img


class Renderer:
    """Draws frames of the robot at a given pose and shape (see the module docstring)."""

    def __init__(self, robot: Robot, layout: TankMarkers, cam: Camera, opts: RenderOptions):
        self.robot, self.layout, self.cam, self.opts = robot, layout, cam, opts
        self.background = render_background(cam, layout)
        w, h = cam.size
        self.maps = distortion_maps(cam.K, cam.dist, cam.size) if cam.has_distortion else None
        # Lighting: a smooth gain ramp across the frame plus a soft hotspot.
        u, v = np.meshgrid(np.linspace(0, 1, w), np.linspace(0, 1, h))
        gain = 1.0 - opts.lighting * (0.6 * u + 0.4 * v)
        self.gain = (gain + 0.08 * np.exp(-((u - 0.3) ** 2 + (v - 0.3) ** 2) / 0.05))[..., None]
        rm = layout.robot
        uv = cam.project_ideal(np.array([[0, 0, rm.height], [rm.size, 0, rm.height]]))
        self.deck_bitmap = _bitmap_for(layout.dictionary, rm.id, np.linalg.norm(uv[1] - uv[0]))

    def draw_robot(self, img: np.ndarray, pose: np.ndarray, r: np.ndarray, led: bool,
                   glare: bool) -> None:
        rm, cam = self.layout.robot, self.cam
        ol = outline(self.robot, r)
        for f in ol["floats"]:
            _poly(img, cam, to_world(f, pose), 0.0, FLOAT_BGR)
        for name in ("left_fin", "right_fin"):
            if len(ol[name]) < 2:
                continue
            _poly(img, cam, to_world(ol[name], pose), 0.0, FIN_BGR, filled=False, thickness=2)
        q = rm.size * 0.8
        plate = np.array([[q, q], [q, -q], [-q, -q], [-q, q]]) + np.asarray(rm.offset)
        if rm.led is not None:  # the plate reaches the LED as well
            lx, ly = rm.led
            plate = np.vstack([plate[:2], [[min(-q, lx - 0.02), -q], [min(-q, lx - 0.02), q]]])
            plate[:, 1] = np.clip(plate[:, 1], -max(q, abs(ly) + 0.02), max(q, abs(ly) + 0.02))
        _poly(img, cam, to_world(plate, pose), rm.height, DECK_BGR)
        corners = to_world(rm.corners_body(), pose)
        uv = cam.project_ideal(np.column_stack([corners, np.full(4, rm.height)]))
        _stamp_marker(img, self.deck_bitmap, uv)
        if rm.led is not None:
            p = to_world(np.array([rm.led]), pose)[0]
            c = cam.project_ideal(np.array([p[0], p[1], rm.height]))
            rad = max(np.linalg.norm(cam.project_ideal(np.array([p[0] + 0.008, p[1], rm.height]))
                                     - c), 1.5)
            color = (60, 60, 255) if led else (30, 30, 90)
            cv2.circle(img, tuple(np.round(c * 16).astype(int)), int(rad * 16), color, -1,
                       cv2.LINE_AA, 4)
        if glare:  # specular glare: the marker's centre saturates
            c = uv.mean(axis=0)
            rad = 0.45 * np.linalg.norm(uv[0] - uv[2])
            cv2.circle(img, tuple(np.round(c * 16).astype(int)), int(rad * 16),
                       (255, 255, 255), -1, cv2.LINE_AA, 4)

    def draw_hand(self, img: np.ndarray, xy: np.ndarray) -> None:
        ang = np.linspace(0, 2 * np.pi, 40)
        disc = np.column_stack([0.14 * np.cos(ang), 0.10 * np.sin(ang)]) + xy
        _poly(img, self.cam, disc, 0.15, HAND_BGR)

    def frame(self, poses: np.ndarray, shapes: np.ndarray, led: np.ndarray, glare: bool,
              hand: bool, rng: np.random.Generator) -> np.ndarray:
        """One frame: the average of the sub-frames (poses (n, 3), shapes (n, 3), LED
        states (n,)) over the exposure, so motion and LED edges blur as in a camera."""
        acc = np.zeros(self.background.shape, np.float32)
        for g, r, on in zip(poses, shapes, np.broadcast_to(led, len(poses)), strict=True):
            img = self.background.copy()
            self.draw_robot(img, g, r, bool(on), glare)
            if hand:
                self.draw_hand(img, g[:2])
            acc += img
        out = acc / len(poses) * self.gain
        if self.maps is not None:
            out = cv2.remap(out, self.maps[0], self.maps[1], cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
        if self.opts.noise_sigma > 0:
            out = out + rng.normal(0.0, self.opts.noise_sigma, out.shape).astype(np.float32)
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def interpolate_truth(truth: Any, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose (n,3) and shape (n,3) linearly interpolated at times t (s) (theta unwrapped
    first); the LED holds its last logged state."""
    tt = truth["t"]
    th = np.unwrap(truth["theta"])
    pose = np.column_stack([np.interp(t, tt, truth["x"]), np.interp(t, tt, truth["y"]),
                            np.interp(t, tt, th)])
    shape = np.column_stack([np.interp(t, tt, truth[k]) for k in ("a_L", "a_R", "D")])
    idx = np.clip(np.searchsorted(tt, t + 1e-9, side="right") - 1, 0, len(tt) - 1)
    return pose, shape, truth["led"][idx].astype(bool)


def open_writer(out: str, codec: str, fps: float, size: tuple[int, int]) -> cv2.VideoWriter:
    fourcc = cv2.VideoWriter_fourcc(*codec.ljust(4)[:4])
    w = cv2.VideoWriter(out, fourcc, float(fps), tuple(int(s) for s in size), True)
    if not w.isOpened():
        raise AmoebotError(
            f"{out}: OpenCV cannot write codec {codec!r} here (try FFV1 or MJPG in .avi, "
            f"mp4v in .mp4)")
    return w


def render_video(truth: Any, out: str | Path, robot: Robot, layout: TankMarkers,
                 opts: RenderOptions, progress: bool = True) -> dict[str, Any]:
    """Render the clip; returns (and writes beside the clip as ``<out>.render.json``) the
    camera, frame times, glare frames and occlusions, i.e. the ground truth of the clip."""
    out = str(out)
    if opts.fps <= 0:
        raise AmoebotError(f"--fps must be positive (frames/s), got {opts.fps}")
    if truth["t"].shape[0] < 2:
        raise FileFormatError(f"{truth.path}: needs at least two samples to render")
    cam = Camera.over_tank(layout.tank_m, opts.size, opts.camera_height_m, opts.tilt_m,
                           dist=opts.distortion or None)
    t0 = truth["t"][0] if opts.t_start is None else opts.t_start
    t1 = truth["t"][-1] if opts.t_end is None else opts.t_end
    n = int(np.floor((t1 - t0) * opts.fps + 1e-9)) + 1
    t_frames = t0 + np.arange(n) / opts.fps
    rng = np.random.default_rng(opts.seed)
    glare = rng.random(n) < opts.dropout
    hand = np.zeros(n, bool)
    for a, b in opts.occlusions:
        hand |= (t_frames >= a) & (t_frames <= b)
    k = max(int(opts.blur_samples), 1) if opts.exposure_s > 0 else 1
    offs = (np.linspace(-0.5, 0.5, k) * opts.exposure_s) if k > 1 else np.zeros(1)
    renderer = Renderer(robot, layout, cam, opts)
    tmp = out + ".part" + Path(out).suffix
    writer = open_writer(tmp, opts.codec, opts.fps, opts.size)
    from amoebot.vision.progress import progress_bar

    try:
        with progress_bar("render", n, enabled=progress) as advance:
            for i in range(n):
                ts = np.clip(t_frames[i] + offs, truth["t"][0], truth["t"][-1])
                poses, shapes, led = interpolate_truth(truth, ts)
                writer.write(renderer.frame(poses, shapes, led, bool(glare[i]),
                                            bool(hand[i]), rng))
                advance()
    finally:
        writer.release()
    os.replace(tmp, out)
    meta = {"format": "amoebot-render", "version": 1,
            "units": {"t": "s", "camera": "m, px"}, "truth": str(truth.path),
            "video": out, "fps": opts.fps, "codec": opts.codec, "frames": n,
            "t_first": float(t_frames[0]), "camera": cam.to_json(),
            "glare_frames": np.flatnonzero(glare).tolist(), "occlusions": opts.occlusions,
            "markers": layout.to_json()}
    write_json(out + ".render.json", meta)
    return meta


def render_charuco_clip(cam: Camera, board: tuple[int, int, float, float], dictionary: str,
                        out: str, n_views: int = 16, seed: int = 0,
                        codec: str = "HFYU") -> int:
    """A clip of a ChArUco board (squares_x, squares_y, square_m, marker_m) held at
    `n_views` poses under the camera (tilted up to ~30 deg, 0.6-1.2 m above the water),
    seen through the camera's lens distortion: the input of lens calibration."""
    sx, sy, sq, mk = board
    cb = cv2.aruco.CharucoBoard((int(sx), int(sy)), float(sq), float(mk),
                                aruco_dictionary(dictionary))
    ppm = 2000.0                                   # board image px per m
    bw, bh = sx * sq, sy * sq
    board_img = cb.generateImage((int(bw * ppm), int(bh * ppm)), marginSize=0)
    maps = distortion_maps(cam.K, cam.dist, cam.size) if cam.has_distortion else None
    rng = np.random.default_rng(seed)
    writer = open_writer(out, codec, 5.0, cam.size)
    below = cam.C - np.array([0.0, 0.0, cam.C[2]])
    try:
        for _ in range(n_views):
            ax, ay = rng.uniform(-0.5, 0.5, 2)
            Rx = cv2.Rodrigues(np.array([ax, 0.0, 0.0]))[0]
            Ry = cv2.Rodrigues(np.array([0.0, ay, 0.0]))[0]
            Rz = cv2.Rodrigues(np.array([0.0, 0.0, rng.uniform(-0.4, 0.4)]))[0]
            Rb = Rz @ Ry @ Rx
            zc = rng.uniform(0.6, 1.2)
            spread = 0.5 * (cam.C[2] - zc) / cam.C[2]
            Pc = below + np.array([*rng.uniform(-spread, spread, 2), zc])
            # board pixel (u, v) -> board m (u, -v) / ppm -> world -> ideal image
            origin = Pc - Rb[:, 0] * bw / 2 + Rb[:, 1] * bh / 2
            A = np.column_stack([Rb[:, 0] / ppm, -Rb[:, 1] / ppm, origin - cam.C])
            Hb = cam.K @ cam.R @ A
            img = cv2.warpPerspective(board_img, Hb, cam.size, flags=cv2.INTER_AREA,
                                      borderMode=cv2.BORDER_CONSTANT, borderValue=90)
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            if maps is not None:
                img = cv2.remap(img, maps[0], maps[1], cv2.INTER_LINEAR)
            writer.write(img)
    finally:
        writer.release()
    return n_views
