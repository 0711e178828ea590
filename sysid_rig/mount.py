"""The load-cell mount's cantilever resonance: find it in the data and model it in the fit.

The thesis (§4.3.2) saw a sinusoidal ring in the rig's forces, excited by the motion, and
left it in the signal. A mount that rings is a second-order system between the fin's force
F and the reading: reading = H(s) F with H = 1 + g (G - 1), G = w0^2 / (s^2 + 2 zeta w0 s +
w0^2). Below resonance |H| ~ 1 + g (f / f0)^2, a mass-like distortion that biases exactly
the weak coefficient (rho_m_x) however the data are filtered. So:

1. after the motion ends the fin is still (F = 0) and what the sensor shows is the free
   ring: a damped sinusoid, fitted jointly over all trials (variable projection: w_d and
   sigma nonlinear, amplitudes linear) -> f0, zeta, the starting point of
2. the fit, which passes the regressor columns through the same H (a causal filter, like
   the mount) and estimates g, f0 and zeta with the coefficients (nuisance.py).
   Units: Hz, 1, 1.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal


@functools.lru_cache(maxsize=256)
def _second_order(f0_hz: float, zeta: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    w = 2 * np.pi * f0_hz
    return signal.bilinear([w * w], [1.0, 2 * zeta * w, w * w], fs)


@dataclass(frozen=True)
class Mount:
    f0_hz: float
    zeta: float
    gain: float = 0.0
    fit_r2: float = 0.0  # how much of the still-phase signal the damped sine explains

    def filter(self, x: np.ndarray, fs: float) -> np.ndarray:
        """H applied causally along axis 0 (x is a force or a stack of regressor columns)."""
        b, a = _second_order(self.f0_hz, self.zeta, fs)
        return x + self.gain * (signal.lfilter(b, a, x, axis=0) - x)

    def as_dict(self) -> dict[str, float]:
        return {"f0_hz": self.f0_hz, "zeta": self.zeta, "gain": self.gain,
                "ring_fit_r2": self.fit_r2}


def still_segments(rd_list: list[np.ndarray], obs_list: list[np.ndarray], fs: float,
                   max_s: float = 2.0) -> list[tuple[int, int, np.ndarray]]:
    """(trial, start index, readings) of the still phase after each trial's motion."""
    out = []
    for j, (rd, obs) in enumerate(zip(rd_list, obs_list, strict=True)):
        act = np.abs(rd).max(axis=1)
        moving = np.flatnonzero(act > 1e-3 * max(act.max(), 1e-300))
        if len(moving) == 0:
            continue
        k0 = moving[-1] + 1
        k1 = min(len(obs), k0 + int(max_s * fs))
        if k1 - k0 > int(0.2 * fs):
            out.append((j, k0, obs[k0:k1] - obs[k0:k1].mean(axis=0)))
    return out


def find_ring(segments: list[tuple[int, int, np.ndarray]], fs: float,
              f_lo: float = 2.0) -> Mount | None:
    """Fit one damped sinusoid (shared w_d, sigma; own amplitudes) to all still segments."""
    if not segments:
        return None
    # a light low-pass and decimation first: the ring is slow next to the sensor noise
    q = max(1, int(fs // 250))
    if q > 1:
        sos = signal.butter(4, 0.4 * fs / q, fs=fs, output="sos")
        segments = [(j, k0, signal.sosfiltfilt(sos, s, axis=0)[::q]) for j, k0, s in segments]
        fs = fs / q
    n = min(len(s) for _, _, s in segments)
    n = min(n, int(0.8 * fs))  # the first 0.8 s: a light mount ring has decayed by then
    segs = [s[:n] for _, _, s in segments[:20]]  # 20 rings are plenty
    t = np.arange(n) / fs
    # start from the spectral peak
    Y = np.concatenate(segs, axis=1)  # (n, trials*channels)

    yy = max(float(np.sum(Y**2)), 1e-300)

    def r2_scan(f_hz: np.ndarray, zeta: float) -> np.ndarray:
        """r2 of the best damped sinusoid at each frequency, all at once (2x2 normal eqs)."""
        w = 2 * np.pi * f_hz[:, None]
        env = np.exp(-zeta * w * t)
        B = np.stack([env * np.cos(w * t), env * np.sin(w * t)], -1)  # (F, n, 2)
        BtB = np.einsum("fni,fnj->fij", B, B)
        BtY = np.einsum("fni,nm->fim", B, Y)
        coef = np.linalg.solve(BtB + 1e-12 * np.eye(2), BtY)
        return np.einsum("fim,fim->f", coef, BtY) / yy

    # scan the frequency (damping 5 % to start): a ring stands out of the noise's r2 floor
    fr = np.arange(f_lo, 0.45 * fs, 0.25)
    if len(fr) < 8:
        return None
    r2s = r2_scan(fr, 0.05)
    k = int(np.argmax(r2s))
    if r2s[k] < 0.03 or r2s[k] < 3.0 * np.median(r2s):
        return None
    f_pk = float(fr[k])

    def resid(p: np.ndarray) -> np.ndarray:
        wd, sig = p
        env = np.exp(-sig * t)
        B = np.column_stack([env * np.cos(wd * t), env * np.sin(wd * t)])
        coef, *_ = np.linalg.lstsq(B, Y, rcond=None)
        return (Y - B @ coef).ravel()

    p0 = np.array([2 * np.pi * f_pk, 2 * np.pi * f_pk * 0.05])
    try:
        sol = optimize.least_squares(resid, p0, bounds=([2 * np.pi * f_lo, 0.0],
                                                        [np.pi * fs, 2 * np.pi * fs]),
                                     max_nfev=200)
    except ValueError:
        return None
    r2 = 1.0 - float(np.sum(sol.fun**2) / max(np.sum(Y**2), 1e-300))
    wd, sig = sol.x
    w0 = float(np.hypot(wd, sig))
    return Mount(w0 / (2 * np.pi), float(sig / w0), 0.0, r2)

