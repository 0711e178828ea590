"""Pose filter: filterpy Kalman filter with angle-wrapped residuals, Mahalanobis gating
and prediction through missed frames, then an RTS smoother over the whole clip.

Units: state x = (x m, y m, theta rad, vx m/s, vy m/s, omega rad/s) in the tank frame;
times in s (the frame timestamps, so a variable frame interval is handled); process noise
as white acceleration densities q_lin (m^2/s^3) and q_ang (rad^2/s^3); measurement noise
sigma (m, rad).

theta is kept continuous (unwrapped) inside the filter: each measured angle is moved by
a multiple of 2 pi to within pi of the prediction before the update, which is the same
as wrapping the residual z - H x into (-pi, pi].
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from filterpy.kalman import KalmanFilter, rts_smoother

# Chi-square 99.9 % quantile with 3 degrees of freedom: innovations beyond are outliers.
GATE_CHI2_3DOF = 16.266

DETECTED, PREDICTED, GATED, RESET = "detected", "predicted", "gated", "reset"


def wrap(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) into (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)


@dataclass
class FilterSettings:
    q_lin: float = 0.02          # m^2/s^3: the robot accelerates gently
    q_ang: float = 0.5           # rad^2/s^3
    sigma_pos: float = 0.002     # m per detection
    sigma_theta: float = 0.01    # rad per detection
    gate_chi2: float = GATE_CHI2_3DOF
    reset_after: int = 8         # consecutive gated detections -> re-initialise there


def _F(dt: float) -> np.ndarray:
    F = np.eye(6)
    F[0, 3] = F[1, 4] = F[2, 5] = dt
    return F


def _Q(dt: float, s: FilterSettings) -> np.ndarray:
    # Discrete white-noise acceleration model per axis.
    q = np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    Q = np.zeros((6, 6))
    for i, qi in enumerate((s.q_lin, s.q_lin, s.q_ang)):
        Q[np.ix_([i, i + 3], [i, i + 3])] = qi * q
    return Q


def estimate_measurement_noise(z: np.ndarray) -> tuple[float, float] | None:
    """Detection noise (sigma_pos m, sigma_theta rad) from second differences of
    consecutive detections: for white noise var(z[k+1] - 2 z[k] + z[k-1]) = 6 sigma^2,
    while the robot's own acceleration adds only a dt^2 (sub-mm at video rates). Robust
    (median absolute deviation); None with fewer than 10 consecutive triples."""
    z = np.asarray(z, dtype=float)
    ok = np.all(np.isfinite(z), axis=1)
    tri = ok[:-2] & ok[1:-1] & ok[2:]
    if tri.sum() < 10:
        return None
    d2 = z[2:] - 2 * z[1:-1] + z[:-2]
    d2[:, 2] = wrap(d2[:, 2])
    d2 = d2[tri]
    mad = np.median(np.abs(d2 - np.median(d2, axis=0)), axis=0)
    sig = 1.4826 * mad / np.sqrt(6.0)
    return float(np.sqrt(0.5 * (sig[0] ** 2 + sig[1] ** 2))), float(sig[2])


@dataclass
class FilterResult:
    x_filt: np.ndarray      # (n, 6)
    P_filt: np.ndarray      # (n, 6, 6)
    x_smooth: np.ndarray    # (n, 6)
    P_smooth: np.ndarray    # (n, 6, 6)
    quality: list[str]
    nis: np.ndarray         # (n,) normalised innovation squared (nan without detection)
    settings: FilterSettings | None = None   # as used (measurement noise possibly raised)


def run_filter(t: np.ndarray, z: np.ndarray, s: FilterSettings | None = None,
               adapt: bool = True) -> FilterResult:
    """Filter and smooth detections z (n, 3) (NaN rows = no detection) at times t (n,).
    With `adapt`, the measurement noise is raised to what the detections show (blurry,
    small or compressed markers are noisier than the defaults assume), so that gating
    rejects outliers, not ordinary detections."""
    from dataclasses import replace

    s = s or FilterSettings()
    if adapt:
        est = estimate_measurement_noise(z)
        if est is not None:
            s = replace(s, sigma_pos=max(s.sigma_pos, est[0]),
                        sigma_theta=max(s.sigma_theta, est[1]))
    t = np.asarray(t, dtype=float)
    z = np.asarray(z, dtype=float)
    n = len(t)
    if n == 0:
        raise ValueError("no frames to filter")
    have = np.all(np.isfinite(z), axis=1)
    if not have.any():
        raise ValueError("no detection in any frame")
    kf = KalmanFilter(dim_x=6, dim_z=3)
    kf.H = np.hstack([np.eye(3), np.zeros((3, 3))])
    kf.R = np.diag([s.sigma_pos ** 2, s.sigma_pos ** 2, s.sigma_theta ** 2])
    first = int(np.argmax(have))
    kf.x = np.concatenate([z[first], np.zeros(3)])
    # Unknown velocity at the start: a wide prior (0.5 m/s, 2 rad/s).
    kf.P = np.diag([s.sigma_pos ** 2, s.sigma_pos ** 2, s.sigma_theta ** 2, 0.25, 0.25, 4.0])
    P0 = kf.P.copy()
    xs = np.zeros((n, 6))
    Ps = np.zeros((n, 6, 6))
    Fs = np.zeros((n, 6, 6))
    Qs = np.zeros((n, 6, 6))
    quality = [PREDICTED] * n
    nis = np.full(n, np.nan)
    gated_run = 0
    for k in range(n):
        if k > 0:
            dt = max(t[k] - t[k - 1], 1e-6)
            Fs[k], Qs[k] = _F(dt), _Q(dt, s)
            kf.predict(F=Fs[k], Q=Qs[k])
        else:
            Fs[k], Qs[k] = np.eye(6), np.zeros((6, 6))
        if k < first:
            # Before the first detection: hold the first detection with its wide prior.
            xs[k], Ps[k] = kf.x, kf.P
            continue
        if have[k]:
            zk = z[k].copy()
            zk[2] = kf.x[2] + wrap(zk[2] - kf.x[2])   # angle-wrapped residual
            y = zk - kf.H @ kf.x
            S = kf.H @ kf.P @ kf.H.T + kf.R
            d2 = float(y @ np.linalg.solve(S, y))
            nis[k] = d2
            if k == first:
                quality[k] = DETECTED
            elif d2 <= s.gate_chi2:
                kf.update(zk)
                quality[k] = DETECTED
                gated_run = 0
            else:
                gated_run += 1
                quality[k] = GATED
                if gated_run >= s.reset_after:
                    # The filter, not the detections, is wrong (e.g. after a long
                    # occlusion): start again from this detection.
                    kf.x = np.concatenate([zk, np.zeros(3)])
                    kf.P = P0.copy()
                    quality[k] = RESET
                    gated_run = 0
        xs[k], Ps[k] = kf.x, kf.P
    # filterpy's smoother wants at index k the transition from k to k + 1 (Fs/Qs above
    # hold k - 1 to k); the last entry of each segment is unused. A reset starts a new
    # segment: smoothing across it would drag the earlier, wrong states toward the new
    # ones.
    x_smooth = xs.copy()
    P_smooth = Ps.copy()
    cuts = [first] + [k for k in range(first + 1, n) if quality[k] == RESET] + [n]
    for a, b in pairwise(cuts):
        F_next = np.concatenate([Fs[a + 1:b], np.eye(6)[None]])
        Q_next = np.concatenate([Qs[a + 1:b], np.zeros((1, 6, 6))])
        x_smooth[a:b], P_smooth[a:b], _, _ = rts_smoother(xs[a:b], Ps[a:b], F_next, Q_next)
    x_s, P_s = x_smooth[first:], P_smooth[first:]
    if first > 0:  # nothing is known before the first detection: hold the smoothed start
        x_smooth[:first] = x_s[0]
        P_smooth[:first] = P_s[0]
    return FilterResult(xs, Ps, x_smooth, P_smooth, quality, nis, s)
