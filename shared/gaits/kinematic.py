"""Kinematic gait optimisation in the low-Reynolds (linear drag) model (thesis 4.57-4.61).

Net displacement per cycle is the path-ordered product of SE(2) exponentials of the body
velocity over n phase steps (midpoint rule, exact exponential):

    g = Π_j exp(A(r(τ_j+½)) r'(τ_j+½) Δτ),      ξ = A(r) ṙ  (PHYSICS.md §6)

which is second-order accurate; :func:`converged_steps` doubles n until halving the step
changes the displacement by less than 0.1 %. The cost is the metric arclength
D = ∮ sqrt(r'ᵀ G(r) r') dτ. Shapes are physical (rad, rad, m); curves live in r̂.
Optimiser: SLSQP with batched forward-difference gradients (all perturbed curves go to
the model in one call) and analytic Jacobians of the (linear) shape-limit constraints.
Nothing assumes three shape coordinates except the AmoeBot-specific starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from amoebot.shared.gaits import fourier, se2

MotilityFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass
class KinematicProblem:
    """Motility (r -> (A, G)), shape limits and the phase discretisation."""

    motility: MotilityFn
    r_min: np.ndarray
    r_max: np.ndarray
    n_steps: int = 128

    @property
    def span(self) -> np.ndarray:
        return np.asarray(self.r_max, float) - np.asarray(self.r_min, float)

    def displacement_and_cost(self, coeffs: np.ndarray, n_steps: int | None = None
                              ) -> tuple[np.ndarray, np.ndarray]:
        """coeffs (..., m, 2K+1) in r̂ -> (g (..., 3) per cycle in the start frame, D (...))."""
        n = int(n_steps or self.n_steps)
        tau = 2 * np.pi * (np.arange(n) + 0.5) / n
        h = 2 * np.pi / n
        r = np.asarray(self.r_min) + fourier.evaluate(coeffs, tau) * self.span
        dr = fourier.evaluate(coeffs, tau, 1) * self.span            # dr/dτ, physical
        A, G = self.motility(r)
        xi = np.einsum("...ij,...j->...i", A, dr) * h
        g = se2.product(se2.exp(xi))
        ds = np.sqrt(np.maximum(np.einsum("...i,...ij,...j->...", dr, G, dr), 0.0)) * h
        return g, ds.sum(axis=-1)


def converged_steps(prob: KinematicProblem, coeffs: np.ndarray, n0: int = 64,
                    tol: float = 1e-3, n_max: int = 4096) -> tuple[int, float]:
    """Smallest n = n0·2^k with |g(n) - g(n/2)| < tol |g(n)| (x, y and θ·scale together)."""
    n = n0
    g_prev, _ = prob.displacement_and_cost(coeffs, n)
    while n < n_max:
        g, _ = prob.displacement_and_cost(coeffs, 2 * n)
        rel = float(np.linalg.norm(g - g_prev) / max(np.linalg.norm(g), 1e-300))
        if rel < tol:
            return n, rel
        n, g_prev = 2 * n, g
    return n, rel


# ------------------------------------------------------------------ objectives

@dataclass
class Objective:
    """What to maximise: weights·(g_x, g_y, g_θ) / D, with optional equality targets."""

    name: str
    weights: tuple[float, float, float]
    equalities: list[tuple[int, float]] = field(default_factory=list)  # (component, target)


def forward_objective() -> Objective:
    return Objective("forward", (1.0, 0.0, 0.0))                        # (4.57)


def half_objective(component: int, full: float, name: str) -> Objective:
    w = [0.0, 0.0, 0.0]
    w[component] = 1.0
    return Objective(name, tuple(w), [(component, full / 2)])           # (4.58), (4.60)


def turn_objective() -> Objective:
    # (4.59); we also ask g_x = 0 so the turn is on the spot (distinct from steering).
    return Objective("turn", (0.0, 0.0, 1.0), [(0, 0.0)])


def steer_objective(gx_full: float, gth_full: float) -> Objective:
    return Objective("steer", (1.0 / gx_full, 0.0, 1.0 / gth_full))      # (4.61)


@dataclass
class Parametrisation:
    """coeffs = (E @ p).reshape(m, 2K+1): a linear map from free parameters p."""

    E: np.ndarray
    m: int
    order: int

    def coeffs(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        return (p @ self.E.T).reshape(*p.shape[:-1], self.m, fourier.n_coeffs(self.order))

    def params(self, coeffs: np.ndarray) -> np.ndarray:
        sol, *_ = np.linalg.lstsq(self.E, np.asarray(coeffs, float).reshape(-1), rcond=None)
        return sol


def full_parametrisation(m: int, order: int) -> Parametrisation:
    k = m * fourier.n_coeffs(order)
    return Parametrisation(np.eye(k), m, order)


def tied_parametrisation(m: int, order: int, groups: list[list[int]]) -> Parametrisation:
    """Coordinates in one group share their series (AmoeBot forward: a_L ≡ a_R)."""
    nc = fourier.n_coeffs(order)
    E = np.zeros((m * nc, len(groups) * nc))
    for gi, grp in enumerate(groups):
        for c in grp:
            E[c * nc:(c + 1) * nc, gi * nc:(gi + 1) * nc] = np.eye(nc)
    return Parametrisation(E, m, order)


@dataclass
class KinematicResult:
    coeffs: np.ndarray
    g: np.ndarray
    cost: float
    efficiency: float
    success: bool
    message: str
    nit: int
    start: int


def optimise(
    prob: KinematicProblem,
    objective: Objective,
    starts: list[np.ndarray],
    param: Parametrisation,
    n_check: int = 96,
    fd_step: float = 1e-6,
    maxiter: int = 60,
    on_iter: Callable[[], None] | None = None,
) -> KinematicResult:
    """Maximise the objective from each start (coeffs arrays); the best feasible wins."""
    m, order = param.m, param.order
    tau_c = 2 * np.pi * np.arange(n_check) / n_check
    Phi = fourier.basis(tau_c, order)                                    # (n_check, 2K+1)
    # r̂ at the check points is linear in p: L @ p, (n_check*m, P)
    nc = fourier.n_coeffs(order)
    L = np.einsum("nk,mkP->nmP", Phi, param.E.reshape(m, nc, -1)).reshape(n_check * m, -1)
    w = np.asarray(objective.weights, float)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    def evaluate(p: np.ndarray):
        key = p.tobytes()
        if key not in cache:
            P = p.size
            batch = np.concatenate([p[None], p[None] + fd_step * np.eye(P)], axis=0)
            g, D = prob.displacement_and_cost(param.coeffs(batch))
            eta = (g @ w) / D
            cache.clear()
            cache[key] = (eta[0], (eta[1:] - eta[0]) / fd_step, g[0], (g[1:] - g[0]) / fd_step)
            if on_iter:
                on_iter()
        return cache[key]

    scale = [1.0]

    def fun(p):
        return -evaluate(p)[0] / scale[0]

    def jac(p):
        return -evaluate(p)[1] / scale[0]

    cons = [
        {"type": "ineq", "fun": lambda p: L @ p, "jac": lambda p: L},
        {"type": "ineq", "fun": lambda p: 1.0 - L @ p, "jac": lambda p: -L},
    ]
    for comp, target in objective.equalities:
        gs = max(abs(target), 1e-3)
        cons.append({"type": "eq",
                     "fun": lambda p, c=comp, t=target, s=gs: (evaluate(p)[2][c] - t) / s,
                     "jac": lambda p, c=comp, s=gs: evaluate(p)[3][:, c] / s})
    best: KinematicResult | None = None
    for i, c0 in enumerate(starts):
        p0 = param.params(c0)
        scale[0] = max(abs(evaluate(p0)[0]), 1e-9)
        res = minimize(fun, p0, jac=jac, method="SLSQP", constraints=cons,
                       options={"maxiter": maxiter, "ftol": 1e-7})
        p = res.x
        coeffs = param.coeffs(p)
        g, D = prob.displacement_and_cost(coeffs)
        box = L @ p
        ok = bool(np.all(box >= -1e-6) and np.all(box <= 1 + 1e-6))
        for comp, target in objective.equalities:
            ok &= abs(g[comp] - target) <= 1e-3 * max(abs(target), 1e-3) + 1e-5
        eta = float(g @ w / D)
        cand = KinematicResult(coeffs, g, float(D), eta, ok, str(res.message), int(res.nit), i)
        if best is None or (cand.success, cand.efficiency) > (best.success, best.efficiency):
            best = cand
    assert best is not None
    return best
