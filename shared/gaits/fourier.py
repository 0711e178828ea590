"""Fourier gait curves in the normalised shape space r̂ (thesis 4.62-4.64).

A gait is a closed curve r̂(τ), τ ∈ [0, 2π), each of its m coordinates a Fourier series
of order K. Coefficients are stored per coordinate in the layout
``[a0, a1, b1, a2, b2, ..., aK, bK]`` so an array of shape (..., m, 2K+1) describes a
batch of curves. Nothing here assumes m = 3 (PITFALLS: sysplotter broke on m != 2).

Units: r̂ is dimensionless (0..1 over the shape limits), τ is a phase in rad.
"""

from __future__ import annotations

import numpy as np


def n_coeffs(order: int) -> int:
    """Number of coefficients per coordinate for a series of the given order."""
    return 2 * int(order) + 1


def order_of(coeffs: np.ndarray) -> int:
    """Fourier order K of a coefficient array (..., 2K+1)."""
    n = np.shape(coeffs)[-1]
    if n % 2 != 1:
        raise ValueError(f"Fourier coefficient arrays need 2K+1 entries, got {n}")
    return (n - 1) // 2


def basis(tau: np.ndarray, order: int, derivative: int = 0) -> np.ndarray:
    """Basis [1, cos τ, sin τ, ..., cos Kτ, sin Kτ] (or its d-th τ-derivative), (n, 2K+1)."""
    tau = np.asarray(tau, dtype=float)
    k = np.arange(1, order + 1)
    kt = tau[..., None] * k
    c, s = np.cos(kt), np.sin(kt)
    # d/dτ cos kτ = -k sin kτ, d/dτ sin kτ = k cos kτ; apply `derivative` times.
    for _ in range(derivative):
        c, s = -k * s, k * c
    out = np.empty((*tau.shape, 2 * order + 1))
    out[..., 0] = 1.0 if derivative == 0 else 0.0
    out[..., 1::2] = c
    out[..., 2::2] = s
    return out


def evaluate(coeffs: np.ndarray, tau: np.ndarray, derivative: int = 0) -> np.ndarray:
    """Curve points (or τ-derivatives): coeffs (..., m, 2K+1), tau (n,) -> (..., n, m)."""
    coeffs = np.asarray(coeffs, dtype=float)
    phi = basis(tau, order_of(coeffs), derivative)
    return np.einsum("nk,...mk->...nm", phi, coeffs)


def fit(points: np.ndarray, order: int) -> np.ndarray:
    """Least-squares coefficients (m, 2K+1) of samples (n, m) taken at τ = 2πj/n."""
    points = np.asarray(points, dtype=float)
    n = points.shape[0]
    tau = 2 * np.pi * np.arange(n) / n
    sol, *_ = np.linalg.lstsq(basis(tau, order), points, rcond=None)
    return sol.T


def time_reversed(coeffs: np.ndarray) -> np.ndarray:
    """The same curve run backwards from the same start, τ -> -τ: every b_k flips sign."""
    out = np.array(coeffs, dtype=float, copy=True)
    out[..., 2::2] *= -1.0
    return out


def mirrored(coeffs: np.ndarray, permutation: tuple[int, ...]) -> np.ndarray:
    """Coordinates permuted (bilateral mirror of the AmoeBot: swap a_L and a_R = (1, 0, 2))."""
    coeffs = np.asarray(coeffs, dtype=float)
    return coeffs[..., list(permutation), :].copy()


def phase_shifted(coeffs: np.ndarray, shift: float) -> np.ndarray:
    """Coefficients of r̂(τ + shift)."""
    out = np.array(coeffs, dtype=float, copy=True)
    k = np.arange(1, order_of(out) + 1)
    a, b = out[..., 1::2].copy(), out[..., 2::2].copy()
    c, s = np.cos(k * shift), np.sin(k * shift)
    # a cos k(τ+δ) + b sin k(τ+δ) = (a c + b s) cos kτ + (b c - a s) sin kτ
    out[..., 1::2] = a * c + b * s
    out[..., 2::2] = b * c - a * s
    return out


def arclength(coeffs: np.ndarray, n: int = 2048) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative arclength in r̂ over τ: returns (tau (n+1,), s (..., n+1)) with s[0] = 0.

    The speed |dr̂/dτ| is a smooth periodic function, so the trapezoid rule on an equally
    spaced periodic grid is spectrally accurate for the total length.
    """
    tau = 2 * np.pi * np.arange(n + 1) / n
    speed = np.linalg.norm(evaluate(coeffs, tau, 1), axis=-1)
    seg = 0.5 * (speed[..., 1:] + speed[..., :-1]) * (2 * np.pi / n)
    s = np.concatenate([np.zeros((*speed.shape[:-1], 1)), np.cumsum(seg, axis=-1)], axis=-1)
    return tau, s


def equal_arclength_points(
    coeffs: np.ndarray, n_points: int, n_dense: int = 4096
) -> tuple[np.ndarray, np.ndarray, float]:
    """n points equally spaced in r̂-arclength from τ = 0 (thesis §4.3.4).

    Returns (points (n, m), s_hat (n,) arclength of each point, total arclength S).
    """
    coeffs = np.asarray(coeffs, dtype=float)
    tau, s = arclength(coeffs, n_dense)
    total = float(s[-1])
    if not total > 0:
        raise ValueError("gait curve has zero length")
    s_hat = total * np.arange(n_points) / n_points
    tau_pts = np.interp(s_hat, s, tau)
    return evaluate(coeffs, tau_pts), s_hat, total


def pacing(coeffs: np.ndarray, s_hat: np.ndarray, total: float,
           clip: tuple[float, float] = (0.2, 1.0)) -> np.ndarray:
    """Pacing v(ŝ) of (4.63), ω_s = 2π/Ŝ (4.64), clipped as the control loop clips it.

    coeffs (..., 2K+1), s_hat (n,) -> (..., n).
    """
    coeffs = np.asarray(coeffs, dtype=float)
    phi = basis(2 * np.pi * np.asarray(s_hat, dtype=float) / total, order_of(coeffs))
    v = np.einsum("nk,...k->...n", phi, coeffs)
    return np.clip(v, clip[0], clip[1])


def constant_pacing(value: float = 1.0, order: int = 4) -> np.ndarray:
    """Pacing coefficients of a constant v(ŝ) = value."""
    c = np.zeros(n_coeffs(order))
    c[0] = value
    return c
