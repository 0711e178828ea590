"""Gait control fields (thesis 4.65-4.70) on a regular grid, and their evaluator.

The geometry lives in the normalised shape space r̂ (4.62): nearest gait point (4.65),
convergence B (4.66), unit tangent T̂ (4.67) and the blended unit direction Ĉ (4.68),
w = 2. The speed lives in physical units: Ĉ is mapped to a physical direction
d = Ĉ ⊙ (r_max - r_min), the most-utilised actuator is saturated,
γ = max_i |d_i / u_i,max| (4.69), and C = v(ŝ(φ_md)) d / γ (4.70). So at every grid node
|C_i| ≤ v · u_i,max ≤ u_i,max, and multilinear interpolation (a convex combination of nodes)
keeps every actuator within its limit everywhere in between.

Units: grid axes and shapes in the robot's shape units (rad, rad, m); C in rad/s, rad/s,
m/s. Nothing assumes three shape coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

W_CONVERGENCE = 2.0  # w of (4.68)


def grid_axes(r_min: np.ndarray, r_max: np.ndarray, resolution: int | tuple[int, ...]
              ) -> list[np.ndarray]:
    """One equally spaced axis per shape coordinate spanning the shape limits."""
    r_min, r_max = np.asarray(r_min, float), np.asarray(r_max, float)
    res = np.broadcast_to(np.asarray(resolution, dtype=int), r_min.shape)
    if np.any(res < 2):
        raise ValueError(f"field resolution must be at least 2 per axis, got {resolution}")
    return [np.linspace(lo, hi, int(n)) for lo, hi, n in zip(r_min, r_max, res, strict=True)]


def control_velocity(
    shapes_hat: np.ndarray,
    points_hat: np.ndarray,
    pacing_at_points: np.ndarray,
    span: np.ndarray,
    speed_max: np.ndarray,
    w: float = W_CONVERGENCE,
    tree: cKDTree | None = None,
) -> np.ndarray:
    """C(α) of (4.70) for shapes (..., m) in r̂; returns physical shape velocity (..., m).

    points_hat (n, m): gait points equally spaced in arclength, in order along the gait.
    pacing_at_points (n,): v(ŝ) at each gait point (already clipped). span = r_max - r_min.
    """
    shapes_hat = np.asarray(shapes_hat, dtype=float)
    pts = np.asarray(points_hat, dtype=float)
    n = pts.shape[0]
    tree = tree or cKDTree(pts)
    flat = shapes_hat.reshape(-1, pts.shape[1])
    _, md = tree.query(flat)                                    # (4.65)
    B = pts[md] - flat                                          # (4.66)
    tang = pts[(md + 1) % n] - pts[(md - 1) % n]                # (4.67), central difference
    T = tang / np.linalg.norm(tang, axis=-1, keepdims=True)
    Cd = w * B + T                                              # (4.68)
    norm = np.linalg.norm(Cd, axis=-1, keepdims=True)
    # wB = -T exactly (a shape half a tangent-length "behind" the curve) has no direction;
    # fall back to the tangent there instead of dividing by zero.
    Chat = np.where(norm > 1e-12, Cd / np.maximum(norm, 1e-300), T)
    d = Chat * np.asarray(span, float)                          # r̂/s -> shape units/s
    gamma = np.max(np.abs(d / np.asarray(speed_max, float)), axis=-1, keepdims=True)  # (4.69)
    C = np.asarray(pacing_at_points, float)[md][:, None] * d / gamma                  # (4.70)
    return C.reshape(shapes_hat.shape)


def compute_field_grid(
    points_hat: np.ndarray,
    pacing_at_points: np.ndarray,
    r_min: np.ndarray,
    r_max: np.ndarray,
    speed_max: np.ndarray,
    resolution: int | tuple[int, ...] = 25,
    w: float = W_CONVERGENCE,
) -> np.ndarray:
    """The field sampled on the grid of :func:`grid_axes`: (N_1, ..., N_m, m), float64."""
    r_min, r_max = np.asarray(r_min, float), np.asarray(r_max, float)
    axes = grid_axes(r_min, r_max, resolution)
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    span = r_max - r_min
    return control_velocity((mesh - r_min) / span, points_hat, pacing_at_points, span,
                            speed_max, w)


@dataclass(frozen=True)
class ControlField:
    """A control field on a regular grid with a vectorised multilinear evaluator.

    ``grid`` (N_1, ..., N_m, m) holds C at the nodes of the axes spanning r_min..r_max.
    Shapes outside the box are clamped onto it (the field there points back inside).
    ``grid is None`` is the zero gait: C = 0 everywhere.
    """

    r_min: np.ndarray
    r_max: np.ndarray
    grid: np.ndarray | None

    @property
    def dim(self) -> int:
        return int(np.size(self.r_min))

    def evaluate(self, r: np.ndarray) -> np.ndarray:
        """Shape velocity (rad/s, rad/s, m/s) at shapes r (..., m) -> (..., m)."""
        r = np.asarray(r, dtype=float)
        m = self.dim
        if r.shape[-1:] != (m,):
            raise ValueError(f"shapes must have {m} coordinates in the last axis, got {r.shape}")
        if self.grid is None:
            return np.zeros_like(r)
        g = self.grid
        res = np.array(g.shape[:m])
        flat = r.reshape(-1, m)
        u = (flat - self.r_min) / (self.r_max - self.r_min) * (res - 1)
        finite = np.all(np.isfinite(u), axis=-1)
        u = np.clip(np.where(finite[:, None], u, 0.0), 0.0, res - 1)
        i0 = np.minimum(u.astype(np.int64), res - 2)
        f = u - i0
        strides = np.array([int(np.prod(res[k + 1:])) for k in range(m)])
        # 2^m cell corners at once: bits (2^m, m), weights are products of f or 1 - f.
        bits = (np.arange(1 << m)[:, None] >> np.arange(m)) & 1
        wgt = np.prod(np.where(bits[None], f[:, None, :], 1.0 - f[:, None, :]), axis=-1)
        idx = (i0 @ strides)[:, None] + bits @ strides
        out = np.einsum("nc,ncm->nm", wgt, g.reshape(-1, m)[idx])
        out[~finite] = 0.0  # a non-finite shape gets no motion (safe state), never NaN
        return out.reshape(r.shape)
