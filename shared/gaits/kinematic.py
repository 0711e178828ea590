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
                    tol: float = 1e-3, n_max: int = 4096
                    ) -> tuple[int, float, np.ndarray, float]:
    """Smallest n = n0·2^k with |g(2n) - g(n)| < tol |g(2n)| (x, y and θ together), the
    relative change, and (g, D) at 2n: the finer of the two, already computed."""
    n = n0
    g_prev, _ = prob.displacement_and_cost(coeffs, n)
    while n < n_max:
        g, D = prob.displacement_and_cost(coeffs, 2 * n)
        rel = float(np.linalg.norm(g - g_prev) / max(np.linalg.norm(g), 1e-300))
        if rel < tol:
            return n, rel, g, D
        n, g_prev = 2 * n, g
    g, D = prob.displacement_and_cost(coeffs, 2 * n)
    return n, rel, g, D


# ------------------------------------------------------------------ objectives

@dataclass
class Objective:
    """What to maximise: weights·(g_x, g_y, g_θ) / D, with optional equality targets."""

    name: str
    weights: tuple[float, float, float]
    equalities: list[tuple[int, float]] = field(default_factory=list)  # (component, target)
    inequalities: list[tuple[int, float]] = field(default_factory=list)  # (component, lower)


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
    # (4.61); both components must keep their sign (forward AND counter-clockwise).
    return Objective("steer", (1.0 / gx_full, 0.0, 1.0 / gth_full), [],
                     [(0, 0.0), (2, 0.0)])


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


def shrink_about_centre(coeffs: np.ndarray, f: float) -> np.ndarray:
    """The curve scaled by f about r̂ = 1/2 (the constant term is the last axis' first)."""
    out = np.array(coeffs, float) * f
    out[..., 0] += 0.5 * (1 - f)
    return out


def fit_in_box(coeffs: np.ndarray, n: int = 4096, margin: float = 1e-5
               ) -> tuple[np.ndarray, float]:
    """(coeffs, factor): the curve scaled about r̂ = 1/2 so it lies in [0, 1] (factor ≤ 1).

    Sampled at n phases and kept `margin` inside, which covers the peaks between samples.
    """
    dense = fourier.evaluate(coeffs, 2 * np.pi * np.arange(n) / n)
    dev = np.abs(dense - 0.5).max()
    if dev <= 0.5 - margin:
        return coeffs, 1.0
    f = (0.5 - margin) / dev
    return shrink_about_centre(coeffs, f), float(f)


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
    n_check: int = 256,
    ks_rho: float = 800.0,
    fd_step: float = 1e-6,
    maxiter: int = 60,
    on_iter: Callable[[], None] | None = None,
    on_start: Callable[[], None] | None = None,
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

    # Shape limits: r̂ in [0, 1] at n_check phases, aggregated per coordinate and side by
    # a Kreisselmeier-Steinhauser soft minimum (never above the true minimum), so SLSQP
    # sees 2m smooth constraints instead of 2 m n_check.
    Lc = L.reshape(n_check, m, -1)

    def _ks(p, sign):
        x = np.einsum("nmP,P->nm", Lc, p)
        y = x if sign > 0 else 1.0 - x
        y0 = y.min(axis=0)
        e = np.exp(-ks_rho * (y - y0))
        val = y0 - np.log(e.sum(axis=0)) / ks_rho
        wts = e / e.sum(axis=0)
        grad = sign * np.einsum("nm,nmP->mP", wts, Lc)
        return val, grad

    cons = [
        {"type": "ineq", "fun": lambda p: _ks(p, 1)[0], "jac": lambda p: _ks(p, 1)[1]},
        {"type": "ineq", "fun": lambda p: _ks(p, -1)[0], "jac": lambda p: _ks(p, -1)[1]},
    ]
    for comp, target in objective.equalities:
        gs = max(abs(target), 1e-3)
        cons.append({"type": "eq",
                     "fun": lambda p, c=comp, t=target, s=gs: (evaluate(p)[2][c] - t) / s,
                     "jac": lambda p, c=comp, s=gs: evaluate(p)[3][:, c] / s})
    for comp, lower in objective.inequalities:
        cons.append({"type": "ineq", "fun": lambda p, c=comp, lo=lower: evaluate(p)[2][c] - lo,
                     "jac": lambda p, c=comp: evaluate(p)[3][:, c]})

    def satisfies(g: np.ndarray) -> bool:
        """Equalities within 1 % of the target (or 0.1 mm / 0.1 mrad), inequalities hold."""
        ok = True
        for comp, target in objective.equalities:
            ok &= bool(abs(g[comp] - target) <= 0.01 * abs(target) + 1e-4)
        for comp, lower in objective.inequalities:
            ok &= bool(g[comp] >= lower - 1e-9)
        return ok

    def admissible(p: np.ndarray, g: np.ndarray) -> bool:
        x = L @ p
        return bool(x.min() >= 0.0 and x.max() <= 1.0) and satisfies(g)

    best: KinematicResult | None = None
    for i, c0 in enumerate(starts):
        p0 = param.params(c0)
        scale[0] = max(abs(evaluate(p0)[0]), 1e-9)
        seen: list = [None, -np.inf]            # best admissible iterate of this start

        def watch(p, seen=seen):
            eta, _, g, _ = evaluate(p)
            if eta > seen[1] and admissible(p, g):
                seen[0], seen[1] = p.copy(), eta

        watch(p0)
        res = minimize(fun, p0, jac=jac, method="SLSQP", constraints=cons, callback=watch,
                       options={"maxiter": maxiter, "ftol": 1e-7})
        watch(res.x)
        # Candidates: the best admissible iterate, and the last iterate shrunk about the
        # centre of r̂ just enough to fit the limits (an unconverged SLSQP run ends
        # slightly outside them). Admissible ones win, then the better efficiency.
        options = [param.coeffs(seen[0])] if seen[0] is not None else []
        options.append(param.coeffs(res.x))
        cand = None
        for coeffs in options:
            coeffs = fit_in_box(coeffs)[0]          # exact limits between check points too
            g, D = prob.displacement_and_cost(coeffs)
            ok = satisfies(g)
            eta = float(g @ w / D)
            c = KinematicResult(coeffs, g, float(D), eta, ok, str(res.message), int(res.nit), i)
            if cand is None or (c.success, c.efficiency) > (cand.success, cand.efficiency):
                cand = c
        if on_start:
            on_start()
        if best is None or (cand.success, cand.efficiency) > (best.success, best.efficiency):
            best = cand
    assert best is not None
    return best
