"""Time along a paced gait: the speed law of (4.69) on the limit cycle, and sampling.

On the gait the control direction is the unit r̂-tangent T̂; mapped to physical units it is
d = T̂ ⊙ (r_max - r_min), and the speed that saturates the most-utilised actuator moves r̂
at 1/γ per second with γ = max_i |d_i / u_i,max| (4.69). The pacing scales it, so
dŝ/dt = v(ŝ)/γ(ŝ), and the period is T = ∫ γ/v dŝ. Units: t in s, shapes in rad/rad/m.
"""

from __future__ import annotations

import numpy as np

from amoebot.shared.gaits import fourier


def paced_phase(
    coeffs: np.ndarray,
    pacing: np.ndarray,
    span: np.ndarray,
    speed_max: np.ndarray,
    n: int = 2048,
    clip: tuple[float, float] = (0.2, 1.0),
) -> dict[str, np.ndarray]:
    """Per-phase quantities on τ_j = 2πj/n, j = 0..n (closed): tau, s_hat, t, dt_dtau, v, gamma.

    coeffs (m, 2K+1) in r̂; pacing (2K'+1,). Vectorised over a leading batch of pacings
    (..., 2K'+1) too (then t, dt_dtau, v gain that leading shape).
    """
    tau, s = fourier.arclength(coeffs, n)
    total = float(s[-1])
    d1 = fourier.evaluate(coeffs, tau, 1)                        # dr̂/dτ
    speed = np.linalg.norm(d1, axis=-1)                          # dŝ/dτ
    T = d1 / np.maximum(speed, 1e-300)[:, None]
    gamma = np.max(np.abs(T * np.asarray(span) / np.asarray(speed_max)), axis=-1)   # (4.69)
    v = fourier.pacing(pacing, s, total, clip)                   # (..., n+1)
    dt_dtau = speed * gamma / v
    t = np.concatenate(
        [np.zeros((*v.shape[:-1], 1)),
         np.cumsum(0.5 * (dt_dtau[..., 1:] + dt_dtau[..., :-1]) * (tau[1] - tau[0]), axis=-1)],
        axis=-1,
    )
    return {"tau": tau, "s_hat": s, "total": np.array(total), "t": t, "dt_dtau": dt_dtau,
            "v": v, "gamma": gamma}


def period(coeffs: np.ndarray, pacing: np.ndarray, span: np.ndarray, speed_max: np.ndarray,
           n: int = 2048) -> float | np.ndarray:
    """Gait period in s at the given pacing."""
    t = paced_phase(coeffs, pacing, span, speed_max, n)["t"]
    return t[..., -1]


def sample_cycle(
    coeffs: np.ndarray,
    pacing: np.ndarray,
    r_min: np.ndarray,
    r_max: np.ndarray,
    speed_max: np.ndarray,
    dt: float = 0.01,
    cycles: int = 1,
    n: int = 4096,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paced gait sampled every dt for whole cycles: (t (k,), r (k, m), rdot (k, m)), SI.

    Starts at τ = 0 at t = 0. r is physical (rad, rad, m), rdot in rad/s, m/s.
    """
    r_min, r_max = np.asarray(r_min, float), np.asarray(r_max, float)
    span = r_max - r_min
    ph = paced_phase(coeffs, pacing, span, speed_max, n)
    T = float(ph["t"][-1])
    t = np.arange(0.0, cycles * T, dt)
    tau = np.interp(t % T, ph["t"], ph["tau"]) + 2 * np.pi * np.floor(t / T)
    dtau_dt = 1.0 / np.interp(t % T, ph["t"], ph["dt_dtau"])
    r = r_min + fourier.evaluate(coeffs, tau) * span
    rdot = fourier.evaluate(coeffs, tau, 1) * span * dtau_dt[:, None]
    return t, r, rdot
