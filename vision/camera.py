"""Pinhole camera with optional lens distortion, looking down on the tank.

Units: positions in metres in the tank frame (z up, water plane z = 0), pixels in the
image (u right, v down), angles in radians. Used by the renderer to make synthetic
video and by tests as the ground truth the calibration must recover.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np


@dataclass(frozen=True)
class Camera:
    K: np.ndarray                       # (3, 3) intrinsics, px
    R: np.ndarray                       # (3, 3) rows: camera x, y, z axes in the tank frame
    C: np.ndarray                       # (3,) camera centre in the tank frame, m
    size: tuple[int, int]               # (width, height) px
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))  # OpenCV k1 k2 p1 p2 k3

    @classmethod
    def looking_at(cls, C: Any, target: Any, size: tuple[int, int], f_px: float,
                   dist: Any = None) -> Camera:
        """Camera at `C` (m) whose optical axis passes through `target` (m); the image's
        u axis is the tank's +x direction projected into the image plane."""
        C = np.asarray(C, dtype=float)
        fwd = np.asarray(target, dtype=float) - C
        fwd /= np.linalg.norm(fwd)
        ex = np.array([1.0, 0.0, 0.0])
        x_cam = ex - ex.dot(fwd) * fwd
        x_cam /= np.linalg.norm(x_cam)
        y_cam = np.cross(fwd, x_cam)
        R = np.stack([x_cam, y_cam, fwd])
        w, h = size
        K = np.array([[f_px, 0.0, (w - 1) / 2.0], [0.0, f_px, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
        d = np.zeros(5) if dist is None else np.asarray(dist, dtype=float).reshape(-1)
        return cls(K=K, R=R, C=C, size=(int(w), int(h)), dist=d)

    @classmethod
    def over_tank(cls, tank_m: tuple[float, float], size: tuple[int, int],
                  height_m: float = 2.0, tilt_m: tuple[float, float] = (0.12, -0.08),
                  fill: float = 0.8, dist: Any = None) -> Camera:
        """A camera `height_m` above the tank centre, displaced by `tilt_m` (so the view
        is slightly oblique, as a real rig is), with a focal length that makes the tank
        fill about `fill` of the frame."""
        w_t, h_t = tank_m
        target = np.array([w_t / 2.0, h_t / 2.0, 0.0])
        C = target + np.array([tilt_m[0], tilt_m[1], height_m])
        f_px = fill * min(size[0] / (w_t * 1.25), size[1] / (h_t * 1.25)) * height_m
        return cls.looking_at(C, target, size, f_px, dist)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    def project_ideal(self, P: Any) -> np.ndarray:
        """(..., 3) tank points (m) -> (..., 2) undistorted pixel coordinates."""
        P = np.asarray(P, dtype=float)
        pc = (P - self.C) @ self.R.T
        uv = pc[..., :2] / pc[..., 2:3]
        return uv * np.diag(self.K)[:2] + self.K[:2, 2]

    def project(self, P: Any) -> np.ndarray:
        """(..., 3) tank points (m) -> (..., 2) pixel coordinates with lens distortion."""
        uv = self.project_ideal(P)
        if not self.has_distortion:
            return uv
        return distort_pixels(uv, self.K, self.dist)

    def homography_plane(self, z: float = 0.0) -> np.ndarray:
        """3x3 map from tank (x, y) on the plane at height z to ideal pixels."""
        Rt = np.column_stack([self.R[:, 0], self.R[:, 1], self.R @ (np.array([0, 0, z]) - self.C)])
        H = self.K @ Rt
        return H / H[2, 2]

    def to_json(self) -> dict[str, Any]:
        return {"K_px": self.K.tolist(), "R": self.R.tolist(), "C_m": self.C.tolist(),
                "size_px": list(self.size), "dist": self.dist.tolist()}


def distort_pixels(uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Ideal pixels -> distorted pixels under OpenCV's radial/tangential model."""
    uv = np.asarray(uv, dtype=float)
    shape = uv.shape
    pts = uv.reshape(-1, 2)
    xn = (pts - K[:2, 2]) / np.diag(K)[:2]
    k1, k2, p1, p2, k3 = (list(dist) + [0.0] * 5)[:5]
    x, y = xn[:, 0], xn[:, 1]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 ** 3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    out = np.stack([xd, yd], axis=-1) * np.diag(K)[:2] + K[:2, 2]
    return out.reshape(shape)


def undistort_pixels(uv: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Distorted pixels -> ideal pixels (OpenCV's iterative inverse)."""
    uv = np.asarray(uv, dtype=np.float64)
    if not np.any(dist):
        return uv
    shape = uv.shape
    out = cv2.undistortPoints(uv.reshape(-1, 1, 2), K, np.asarray(dist, dtype=float), P=K)
    return out.reshape(shape)


def distortion_maps(K: np.ndarray, dist: np.ndarray, size: tuple[int, int]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Maps for cv2.remap that turn an ideal (pinhole) image into a distorted one: each
    distorted output pixel samples the ideal image where its undistorted ray lands."""
    w, h = size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    ideal = undistort_pixels(np.stack([u, v], axis=-1), K, dist)
    return ideal[..., 0].astype(np.float32), ideal[..., 1].astype(np.float32)
