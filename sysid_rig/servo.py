"""The fin's servo as a first-order lag 1 / (1 + s tau) behind its command.

A servo is not a pure delay: fitting the commanded shape of a 30 ms first-order servo with
a delay alone left -4 % in rho_m_y (docs/rig.md). The fit passes the commanded shape
through :func:`first_order`; the simulated rig moves its fin with :func:`first_order_servo`.
Units: s, and those of the shape.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy import signal

ShapeFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def first_order(u: np.ndarray, tau: float, fs: float) -> np.ndarray:
    """u (n, k) sampled at fs through 1 / (1 + s tau), at rest at u[0]: exact for u linear
    between samples, y_n = a y_(n-1) + (1 - c) u_n + (c - a) u_(n-1)."""
    a = math.exp(-1.0 / (fs * tau))
    c = fs * tau * (1 - a)
    return signal.lfilter([1 - c, c - a], [1, -a], u, axis=0, zi=(c * u[0])[None, :])[0]


def first_order_servo(fn: ShapeFn, tau: float, t0: float, t1: float,
                      dt: float = 1e-4) -> ShapeFn:
    """The shape of a servo following fn through 1 / (1 + s tau), at rest at fn(t0) before
    t0 and held at fn's response after t1. y' = (u - y) / tau and y'' = (u' - y') / tau
    come from the ODE itself, y from its exact solution for u linear across each dt."""
    tf = np.arange(t0, t1 + dt, dt)
    u, ud, _ = fn(tf)
    y = first_order(u, tau, 1.0 / dt)
    yd = (u - y) / tau
    ydd = (ud - yd) / tau

    def g(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        r, rd, rdd = fn(t)
        ins = (t >= tf[0]) & (t <= tf[-1])
        for out, src in ((r, y), (rd, yd), (rdd, ydd)):
            for k in range(out.shape[1]):
                out[ins, k] = np.interp(t[ins], tf, src[:, k])
        after = t > tf[-1]
        if after.any():
            r[after], rd[after], rdd[after] = y[-1], 0.0, 0.0
        return r, rd, rdd

    return g
