"""SE(2) group operations for planar poses g = (x, y, θ) and body twists ξ = (v_x, v_y, ω).

Everything is vectorised over leading dimensions. The exponential is the exact closed form
(not a first-order step; PITFALLS: sysplotter #114), with a series near ω = 0.
Units: x, y in m (or m per unit of the integration variable for twists), θ in rad.
"""

from __future__ import annotations

import numpy as np


def _sinc_terms(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sin w / w, (1 - cos w) / w) with Taylor series near 0."""
    small = np.abs(w) < 1e-4
    ws = np.where(small, 1.0, w)
    w2 = w * w
    a = np.where(small, 1 - w2 / 6 + w2 * w2 / 120, np.sin(ws) / ws)
    b = np.where(small, w / 2 - w * w2 / 24, (1 - np.cos(ws)) / ws)
    return a, b


def exp(xi: np.ndarray) -> np.ndarray:
    """Group exponential of a twist (..., 3) -> pose (..., 3)."""
    xi = np.asarray(xi, dtype=float)
    vx, vy, w = xi[..., 0], xi[..., 1], xi[..., 2]
    a, b = _sinc_terms(w)
    return np.stack([a * vx - b * vy, b * vx + a * vy, w], axis=-1)


def log(g: np.ndarray) -> np.ndarray:
    """Inverse of :func:`exp` for |θ| < π: pose (..., 3) -> twist (..., 3)."""
    g = np.asarray(g, dtype=float)
    x, y, w = g[..., 0], g[..., 1], g[..., 2]
    a, b = _sinc_terms(w)
    det = a * a + b * b
    return np.stack([(a * x + b * y) / det, (-b * x + a * y) / det, w], axis=-1)


def compose(g1: np.ndarray, g2: np.ndarray) -> np.ndarray:
    """g1 ∘ g2 (g2 expressed in g1's frame), broadcasting over leading dimensions."""
    g1, g2 = np.asarray(g1, dtype=float), np.asarray(g2, dtype=float)
    c, s = np.cos(g1[..., 2]), np.sin(g1[..., 2])
    return np.stack(
        [
            g1[..., 0] + c * g2[..., 0] - s * g2[..., 1],
            g1[..., 1] + s * g2[..., 0] + c * g2[..., 1],
            g1[..., 2] + g2[..., 2],
        ],
        axis=-1,
    )


def inverse(g: np.ndarray) -> np.ndarray:
    g = np.asarray(g, dtype=float)
    c, s = np.cos(g[..., 2]), np.sin(g[..., 2])
    return np.stack(
        [-(c * g[..., 0] + s * g[..., 1]), s * g[..., 0] - c * g[..., 1], -g[..., 2]], axis=-1
    )


def product(gs: np.ndarray) -> np.ndarray:
    """Ordered product g_0 ∘ g_1 ∘ ... ∘ g_{n-1} along axis -2: (..., n, 3) -> (..., 3).

    A pairwise tree reduction: log2(n) vectorised compositions instead of n Python steps.
    Composition is associative, so the order of pairing does not change the result.
    """
    gs = np.asarray(gs, dtype=float)
    while gs.shape[-2] > 1:
        if gs.shape[-2] % 2:
            pad = np.zeros((*gs.shape[:-2], 1, 3))
            gs = np.concatenate([gs, pad], axis=-2)  # identity on the right
        gs = compose(gs[..., 0::2, :], gs[..., 1::2, :])
    return gs[..., 0, :]


def wrap_angle(theta: np.ndarray) -> np.ndarray:
    """Angle wrapped into [-π, π)."""
    return (np.asarray(theta) + np.pi) % (2 * np.pi) - np.pi
