"""Dynamic stage: paced gaits in the mass + quadratic-drag model, pacing optimisation.

The shape follows the gait with dŝ/dt = v(ŝ)/γ(ŝ) (4.69, timing.py), so every pacing
runs through the same phase grid τ; only dt/dτ differs. We therefore integrate the body
dynamics in τ rather than t, with the model evaluated ONCE per gait on the phase grid
(element Jacobians J, mass matrix M) and a whole batch of pacings advanced together:

    ξ = M_gg⁻¹ (p − M_gr ṙ),   ṗ = (ω p_y, −ω p_x, v_y p_x − v_x p_y) − D(r, (ξ, ṙ))_g,
    ġ = R(θ) ξ,                 d/dτ = (dt/dτ) d/dt,  ṙ = r'(τ) / (dt/dτ)

(PHYSICS.md §4: body momentum, SE(2) Euler–Poincaré; D = model.drag_force, the resistive
linear + quadratic drag). Classical RK4 on a fixed τ grid. Cycles repeat until the
displacement per cycle stops changing (the limit cycle). The build checks the result
against :func:`amoebot.shared.dynamics.simulate_free` (time domain, the model's own
integrator). Units: SI; displacement per cycle in the start-of-cycle body frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from amoebot.shared.gaits import fourier, se2
from amoebot.shared.hydro import AmoebotModel

PACING_CLIP = (0.2, 1.0)


class PhaseSimulator:
    """Batched simulation of one gait curve under many pacings."""

    def __init__(self, model: AmoebotModel, coeffs: np.ndarray, r_min: np.ndarray,
                 r_max: np.ndarray, speed_max: np.ndarray, n_steps: int = 192) -> None:
        self.model = model
        self.n = int(n_steps)
        self.h = 2 * np.pi / self.n
        r_min, r_max = np.asarray(r_min, float), np.asarray(r_max, float)
        span = r_max - r_min
        tau = np.arange(2 * self.n + 1) * (self.h / 2)                  # half-step nodes
        self.tau = tau
        d1 = fourier.evaluate(coeffs, tau, 1)                             # dr̂/dτ
        self.r = r_min + fourier.evaluate(coeffs, tau) * span
        self.dr = d1 * span                                               # dr/dτ
        speed = np.linalg.norm(d1, axis=-1)
        T = d1 / np.maximum(speed, 1e-300)[:, None]
        gamma = np.max(np.abs(T * span / np.asarray(speed_max, float)), axis=-1)  # (4.69)
        self.speed_gamma = speed * gamma             # dt/dτ = speed·γ / v
        tau_d, s_d = fourier.arclength(coeffs, 4096)
        self.total = float(s_d[-1])
        self.s_hat = np.interp(tau, tau_d, s_d)
        self.J = model.jacobians(self.r)                                   # (K, E, 2, 6)
        M = model.mass_matrix(self.r, J=self.J)
        self.Minv = np.linalg.inv(M[:, :3, :3])
        self.Mgr = M[:, :3, 3:]

    def dt_dtau(self, pacing: np.ndarray) -> np.ndarray:
        v = fourier.pacing(pacing, self.s_hat, self.total, PACING_CLIP)  # (B, K)
        return self.speed_gamma / v

    def period(self, pacing: np.ndarray) -> np.ndarray:
        f = self.dt_dtau(np.atleast_2d(pacing))
        return (self.h / 6) * (f[:, 0:-1:2] + 4 * f[:, 1::2] + f[:, 2::2]).sum(axis=-1)

    def _rhs(self, k: int, y: np.ndarray, dtdtau: np.ndarray) -> np.ndarray:
        p, th = y[:, :3], y[:, 5]
        rdot = self.dr[k][None, :] / dtdtau[:, None]                        # (B, m)
        xi = np.einsum("ij,bj->bi", self.Minv[k], p - rdot @ self.Mgr[k].T)
        qdot = np.concatenate([xi, rdot], axis=-1)
        Dg = self.model.drag_force(None, qdot, J=self.J[k])[:, :3]
        vx, vy, w = xi[:, 0], xi[:, 1], xi[:, 2]
        pdot = np.stack([w * p[:, 1], -w * p[:, 0], vy * p[:, 0] - vx * p[:, 1]], -1) - Dg
        c, s = np.cos(th), np.sin(th)
        gdot = np.stack([c * vx - s * vy, s * vx + c * vy, w], -1)
        return np.concatenate([pdot, gdot], axis=-1) * dtdtau[:, None]

    def run(self, pacing: np.ndarray, cycles: int | None = None, max_cycles: int = 12,
            tol: float = 1e-3) -> dict[str, np.ndarray]:
        """Simulate from rest until the displacement per cycle converges (or `cycles`).

        Returns g_cycle (B, 3) of the last cycle (start-of-cycle body frame), period (B,),
        cycles run, converged (B,) and the last cycle's body-velocity trace xi (B, n+1, 3).
        """
        pacing = np.atleast_2d(np.asarray(pacing, float))
        B = pacing.shape[0]
        f = self.dt_dtau(pacing)
        y = np.zeros((B, 6))
        prev = None
        h = self.h
        done = 0
        converged = np.zeros(B, bool)
        while True:
            g0 = y[:, 3:].copy()
            for j in range(self.n):
                k = 2 * j
                k1 = self._rhs(k, y, f[:, k])
                k2 = self._rhs(k + 1, y + 0.5 * h * k1, f[:, k + 1])
                k3 = self._rhs(k + 1, y + 0.5 * h * k2, f[:, k + 1])
                k4 = self._rhs(k + 2, y + h * k3, f[:, k + 2])
                y = y + (h / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
            done += 1
            gc = se2.compose(se2.inverse(g0), y[:, 3:])
            if prev is not None:
                scale = np.maximum(np.abs(gc).max(axis=-1), 1e-4)
                converged = np.abs(gc - prev).max(axis=-1) < tol * scale
            prev = gc
            if cycles is not None:
                if done >= cycles:
                    break
            elif (done >= 2 and converged.all()) or done >= max_cycles:
                break
        return {"g_cycle": gc, "period": self.period(pacing), "cycles": np.array(done),
                "converged": converged}


@dataclass
class PacingResult:
    pacing: np.ndarray
    g_cycle: np.ndarray
    period: float
    score: float
    constant_g_cycle: np.ndarray
    constant_period: float
    constant_score: float
    cycles: int
    nit: int


def optimise_pacing(
    sim: PhaseSimulator,
    weights: tuple[float, float, float],
    order: int = 4,
    starts: list[np.ndarray] | None = None,
    fd_step: float = 1e-3,
    maxiter: int = 25,
    on_iter: Callable[[], None] | None = None,
    on_start: Callable[[], None] | None = None,
) -> PacingResult:
    """Maximise weights·g_cycle / T over the pacing coefficients (thesis §4.3.3)."""
    w = np.asarray(weights, float)
    nc = fourier.n_coeffs(order)
    const = fourier.constant_pacing(1.0, order)
    ref = sim.run(const[None])
    # Fixed cycle count inside the optimiser: a smooth objective (no adaptive jumps).
    cycles = int(ref["cycles"])
    const_score = float(ref["g_cycle"][0] @ w / ref["period"][0])
    norm = max(abs(const_score), 1e-12)   # scale only: the objective keeps its sign
    cache: dict[bytes, tuple[float, np.ndarray]] = {}

    def evaluate(c: np.ndarray) -> tuple[float, np.ndarray]:
        key = c.tobytes()
        if key not in cache:
            batch = np.concatenate([c[None], c[None] + fd_step * np.eye(nc)], axis=0)
            out = sim.run(batch, cycles=cycles)
            s = out["g_cycle"] @ w / out["period"] / norm
            cache.clear()
            cache[key] = (float(s[0]), (s[1:] - s[0]) / fd_step)
            if on_iter:
                on_iter()
        return cache[key]

    if starts is None:
        starts = []
        for a1, b1 in ((0.0, 0.0), (0.4, 0.0), (0.0, 0.4), (-0.4, 0.0), (0.0, -0.4)):
            c = fourier.constant_pacing(0.9, order)
            c[1], c[2] = a1, b1
            starts.append(c)
    bounds = [(0.0, 1.5)] + [(-1.0, 1.0)] * (nc - 1)
    best_c, best_s, nit = const, const_score / norm, 0
    for c0 in starts:
        res = minimize(lambda c: -evaluate(c)[0], c0, jac=lambda c: -evaluate(c)[1],
                       method="L-BFGS-B", bounds=bounds, options={"maxiter": maxiter})
        s = evaluate(res.x)[0]
        nit += int(res.nit)
        if on_start:
            on_start()
        if s > best_s:
            best_c, best_s = res.x.copy(), s
    final = sim.run(best_c[None])
    return PacingResult(best_c, final["g_cycle"][0], float(final["period"][0]),
                        float(final["g_cycle"][0] @ w / final["period"][0]),
                        ref["g_cycle"][0], float(ref["period"][0]), const_score,
                        int(final["cycles"]), nit)
