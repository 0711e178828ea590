"""Calibration: homography from image to the tank plane, lens, camera centre, marker height.

Units: tank positions in m (tank frame, water plane z = 0), image positions in px,
reprojection errors in px and mm.

- Homography (thesis ch. 4 used hand-tuned filtering instead): the corner markers' 4 x N
  corners (median over the sampled frames) against their known tank positions, RANSAC.
- Lens (optional): intrinsics K and distortion from a ChArUco board clip; detections are
  undistorted before the homography. Without it the camera is taken as a pinhole with the
  principal point at the image centre.
- Marker height: the deck marker sits `h` above the water, so the homography maps it to
  the water-plane point on the same camera ray, farther from the nadir by Hc / (Hc - h).
  The camera centre (x, y, Hc) comes from solvePnP with K (K from the lens calibration,
  or the focal length estimated from the homography's orthogonality constraints, or the
  user's `--camera-height`), and `tank_point` undoes the projection:
  P = C_xy + (P0 - C_xy) (Hc - h) / Hc.

calib.json (format "amoebot-vision-calibration", version 1) embeds the marker layout, so
tracking needs no other file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amoebot.shared.errors import AmoebotError, FileFormatError
from amoebot.shared.fileio import read_json_object, write_json
from amoebot.vision.camera import undistort_pixels
from amoebot.vision.detect import MarkerDetector
from amoebot.vision.markers import TankMarkers, aruco_dictionary
from amoebot.vision.video import VideoReader, is_image

FORMAT = "amoebot-vision-calibration"
VERSION = 1


class CalibrationError(AmoebotError):
    """The markers cannot be found or the geometry does not fit."""


@dataclass
class Calibration:
    H: np.ndarray                 # undistorted px -> tank m (3x3)
    K: np.ndarray
    dist: np.ndarray
    camera_centre_m: np.ndarray   # (3,) tank frame, z = height above water
    size: tuple[int, int]
    layout: TankMarkers
    meta: dict[str, Any]

    def tank_point(self, uv: np.ndarray, height_m: float = 0.0) -> np.ndarray:
        """(..., 2) image px -> (..., 2) tank m of points `height_m` above the water."""
        uv = undistort_pixels(np.asarray(uv, dtype=float), self.K, self.dist)
        P0 = cv2.perspectiveTransform(uv.reshape(-1, 1, 2), self.H).reshape(uv.shape)
        if height_m:
            C = self.camera_centre_m
            P0 = C[:2] + (P0 - C[:2]) * (C[2] - height_m) / C[2]
        return P0

    def image_point(self, xy: np.ndarray, height_m: float = 0.0) -> np.ndarray:
        """(..., 2) tank m at `height_m` -> (..., 2) image px (inverse of tank_point)."""
        xy = np.asarray(xy, dtype=float)
        if height_m:
            C = self.camera_centre_m
            xy = C[:2] + (xy - C[:2]) * C[2] / (C[2] - height_m)
        uv = cv2.perspectiveTransform(xy.reshape(-1, 1, 2), np.linalg.inv(self.H))
        uv = uv.reshape(xy.shape)
        if np.any(self.dist):
            from amoebot.vision.camera import distort_pixels
            uv = distort_pixels(uv, self.K, self.dist)
        return uv

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION,
                "units": {"H_image_to_tank": "px -> m", "K_px": "px", "camera_centre_m": "m",
                          "reprojection": "px", "tank_rms": "mm"},
                "image_size_px": list(self.size), "H_image_to_tank": self.H.tolist(),
                "K_px": self.K.tolist(), "dist": self.dist.tolist(),
                "camera_centre_m": self.camera_centre_m.tolist(),
                "markers": self.layout.to_json(), **self.meta}

    def save(self, path: str | Path) -> None:
        write_json(path, self.to_json())


def load_calibration(path: str | Path) -> Calibration:
    from amoebot.vision.markers import parse_tank_markers

    src = str(path)
    data = read_json_object(path, "calibration")
    if data.get("format") != FORMAT:
        raise FileFormatError(f"{src}: not a calibration file (format must be {FORMAT!r}; "
                              f"make one with `amoebot vision calibrate`)")
    try:
        H = np.array(data["H_image_to_tank"], dtype=float).reshape(3, 3)
        K = np.array(data["K_px"], dtype=float).reshape(3, 3)
        dist = np.array(data["dist"], dtype=float).reshape(-1)
        C = np.array(data["camera_centre_m"], dtype=float).reshape(3)
        size = tuple(int(v) for v in data["image_size_px"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{src}: missing or malformed field {exc}") from None
    if not (np.all(np.isfinite(H)) and np.all(np.isfinite(C)) and C[2] > 0):
        raise FileFormatError(f"{src}: H_image_to_tank / camera_centre_m (m) not finite or "
                              "the camera is not above the water")
    if "markers" not in data:
        raise FileFormatError(f"{src}: missing field 'markers' (the marker layout)")
    layout = parse_tank_markers(data["markers"], f"{src} (markers)")
    known = {"format", "version", "units", "image_size_px", "H_image_to_tank", "K_px", "dist",
             "camera_centre_m", "markers"}
    meta = {k: v for k, v in data.items() if k not in known}
    return Calibration(H, K, dist, C, size, layout, meta)  # type: ignore[arg-type]


def _sample_frames(path: str, n_frames: int) -> tuple[list[np.ndarray], tuple[int, int]]:
    if is_image(path):
        img = cv2.imread(path, cv2.IMREAD_COLOR)
        if img is None:
            raise CalibrationError(f"{path}: cannot read image")
        return [img], (img.shape[1], img.shape[0])
    frames = []
    with VideoReader(path) as vr:
        for _i, _t, frame in vr.frames(max_frames=n_frames):
            frames.append(frame)
        size = vr.size
    if not frames:
        raise CalibrationError(f"{path}: no frame could be read")
    return frames, size


def lens_from_charuco(path: str, board: tuple[int, int, float, float], dictionary: str,
                      max_frames: int = 200) -> tuple[np.ndarray, np.ndarray, float, int]:
    """K, dist, rms (px) and frames used from a clip of a ChArUco board
    (squares_x, squares_y, square_m, marker_m) moved in front of the camera."""
    sx, sy, sq, mk = board
    cb = cv2.aruco.CharucoBoard((int(sx), int(sy)), float(sq), float(mk),
                                aruco_dictionary(dictionary))
    det = cv2.aruco.CharucoDetector(cb)
    obj_all, img_all, size = [], [], None
    frames, size = _sample_frames(path, max_frames)
    for frame in frames:
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        ch_corners, ch_ids, _, _ = det.detectBoard(gray)
        if ch_ids is None or len(ch_ids) < 6:
            continue
        obj, img = cb.matchImagePoints(ch_corners, ch_ids)
        if obj is None or len(obj) < 6:
            continue
        obj_all.append(obj.astype(np.float32))
        img_all.append(img.astype(np.float32))
    if len(obj_all) < 3:
        raise CalibrationError(
            f"{path}: the ChArUco board ({sx}x{sy} squares, {dictionary}) was found in only "
            f"{len(obj_all)} frames; need >= 3 views at different angles")
    rms, K, dist, _, _ = cv2.calibrateCamera(obj_all, img_all, size, None, None)
    return K, dist.reshape(-1), float(rms), len(obj_all)


def focal_from_homography(H_t2i: np.ndarray, pp: np.ndarray) -> float | None:
    """Focal length (px) from a plane-to-image homography with known principal point and
    square pixels (Zhang's constraints: K^-1 h1 orthogonal to and as long as K^-1 h2).
    None when the view is too close to fronto-parallel to tell."""
    T = np.array([[1, 0, -pp[0]], [0, 1, -pp[1]], [0, 0, 1.0]])
    G = T @ H_t2i
    h1, h2 = G[:, 0], G[:, 1]
    # Linear in w = 1/f^2: a_i * w + b_i = 0.
    a = np.array([h1[0] * h2[0] + h1[1] * h2[1],
                  (h1[0] ** 2 + h1[1] ** 2) - (h2[0] ** 2 + h2[1] ** 2)])
    b = np.array([h1[2] * h2[2], h1[2] ** 2 - h2[2] ** 2])
    scale = np.linalg.norm(a)
    if scale == 0:
        return None
    w = -float(a @ b) / float(a @ a)
    if w <= 0:
        return None
    f = 1.0 / math.sqrt(w)
    # Tilt of the plane seen by the camera (rad, small-angle): below ~1 deg the focal
    # length is not observable from corner noise, so say so instead of guessing.
    tilt = f * math.hypot(h1[2], h2[2]) / max(math.hypot(h1[0], h1[1]), 1e-300)
    if tilt < 0.02:
        return None
    return f


def calibrate(source: str, layout: TankMarkers, charuco: str | None = None,
              board: tuple[int, int, float, float] | None = None,
              camera_height_m: float | None = None, n_frames: int = 15) -> Calibration:
    frames, size = _sample_frames(source, n_frames)
    w, h = size
    if charuco:
        if board is None:
            raise CalibrationError("--charuco needs --board SX,SY,SQUARE_M,MARKER_M")
        K, dist, lens_rms, lens_views = lens_from_charuco(charuco, board, layout.dictionary)
        lens = {"lens": "charuco", "lens_rms_px": lens_rms, "lens_views": lens_views}
    else:
        K = np.array([[1.0, 0, (w - 1) / 2], [0, 1.0, (h - 1) / 2], [0, 0, 1]])
        dist = np.zeros(5)
        lens = {"lens": "none (pinhole, principal point at the image centre)"}
    det = MarkerDetector(layout.dictionary, layout.corner_ids())
    seen: dict[int, list[np.ndarray]] = {}
    for f in frames:
        for i, c in det.detect(f).items():
            seen.setdefault(i, []).append(c)
    missing = [c.id for c in layout.corners if c.id not in seen]
    found = [c for c in layout.corners if c.id in seen]
    if len(found) < 2:
        raise CalibrationError(
            f"{source}: found corner markers {sorted(seen)} of {layout.corner_ids()} "
            f"({layout.dictionary}); need at least 2 (4 recommended). Check the dictionary "
            f"in {layout.source or 'the marker file'}, that the rim is in view and lit evenly")
    img_pts = np.vstack([np.median(np.stack(seen[c.id]), axis=0) for c in found])
    img_pts = undistort_pixels(img_pts, K, dist) if charuco else img_pts
    tank_pts = np.vstack([c.corners_tank() for c in found])
    H_t2i, inl = cv2.findHomography(tank_pts, img_pts, cv2.RANSAC, 3.0)
    if H_t2i is None:
        raise CalibrationError(f"{source}: the marker corners do not fit a homography; "
                               "check the corner positions in the marker file (m)")
    inl = inl.reshape(-1).astype(bool)
    proj = cv2.perspectiveTransform(tank_pts.reshape(-1, 1, 2), H_t2i).reshape(-1, 2)
    err_px = np.linalg.norm(proj - img_pts, axis=1)
    H = np.linalg.inv(H_t2i)
    H /= H[2, 2]
    back = cv2.perspectiveTransform(img_pts.reshape(-1, 1, 2), H).reshape(-1, 2)
    err_m = np.linalg.norm(back - tank_pts, axis=1)
    # Camera centre for the marker-height correction.
    method = "pnp, lens calibration" if charuco else ""
    if not charuco:
        f = focal_from_homography(H_t2i, K[:2, 2])
        if f is not None and camera_height_m is None:
            K[0, 0] = K[1, 1] = f
            method = "pnp, focal length from the homography"
    obj = np.column_stack([tank_pts, np.zeros(len(tank_pts))])
    if method:
        ok, rvec, tvec = cv2.solvePnP(obj, img_pts, K, None, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            raise CalibrationError(f"{source}: cannot solve the camera pose from the markers")
        R, _ = cv2.Rodrigues(rvec)
        C = (-R.T @ tvec).reshape(3)
        C[2] = abs(C[2])
        if camera_height_m is not None:
            C[2] = camera_height_m
            method += ", height given"
    else:
        if camera_height_m is None:
            raise CalibrationError(
                f"{source}: the camera looks too straight down to estimate its height from "
                "the markers; give --camera-height (m above the water) or a --charuco clip")
        nadir = cv2.perspectiveTransform(K[:2, 2].reshape(1, 1, 2), H).reshape(2)
        C = np.array([nadir[0], nadir[1], camera_height_m])
        # The focal length stays unknown (K[0,0] = 1): only the principal point is used,
        # and no lens distortion is applied without a lens calibration.
        method = "height given, nadir at the principal point"
    meta = {"source": str(source), **lens,
            "camera_centre_method": method,
            "points": len(tank_pts), "inliers": int(inl.sum()),
            "corner_ids_found": sorted(c.id for c in found), "corner_ids_missing": missing,
            "reprojection_rms_px": float(np.sqrt(np.mean(err_px[inl] ** 2))),
            "reprojection_max_px": float(err_px[inl].max()),
            "tank_rms_mm": float(1000 * np.sqrt(np.mean(err_m[inl] ** 2))),
            "marker_height_m": layout.robot.height}
    if not charuco:
        dist = np.zeros(5)
    return Calibration(H, K, dist, C, size, layout, meta)
