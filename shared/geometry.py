"""Tape-fin geometry (thesis §4.3.1, eqs. 4.49–4.56), vectorised, with shape derivatives.

Fin frame: the front connection (servo) at the origin, the rear connection at (D, 0), the
u axis along the spine toward the rear, v toward the side the fin bulges. The front
straight of length L1 leaves at angle ``a`` from the spine, an arc of bend radius ``d``
turns clockwise through ``a + b`` (L2 = d(a+b), 4.54), and the rear straight L3 arrives at
the rear connection at angle ``b``. With L3 = C − L1 − L2 (4.53) the height condition
(4.56) gives L1 in closed form for a given b,

    L1 (sin a + sin b) = (C − d(a+b)) sin b + d cos a − d cos b,

and the spine condition (4.55) leaves one scalar equation D(a, b) = D in b. For fixed a,
D(a, b) decreases monotonically on the feasible interval b ∈ [b_lo(a), π), where b_lo is the
root of L1 = 0, so a bracketed Newton iteration converges for every sample at once
(no per-sample root finder). Shape derivatives follow from the implicit function theorem.

Units: lengths in m, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from amoebot.shared.errors import InfeasibleShapeError

_NEWTON_ITERS = 40
_TOL_M = 1e-14


@dataclass(frozen=True)
class FinSolution:
    """Solved fin shape for arrays of (a, D). Infeasible entries are zero, never NaN."""

    a: np.ndarray
    D: np.ndarray
    L1: np.ndarray
    L2: np.ndarray
    L3: np.ndarray
    b: np.ndarray
    feasible: np.ndarray
    dL1_da: np.ndarray
    dL1_dD: np.ndarray
    dL2_da: np.ndarray
    dL2_dD: np.ndarray
    dL3_da: np.ndarray
    dL3_dD: np.ndarray
    db_da: np.ndarray
    db_dD: np.ndarray


def _lengths(a, b, C, d):
    """L1, L3 and D as explicit functions of (a, b), with their partial derivatives."""
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    S = sa + sb
    free = C - d * (a + b)
    N = free * sb + d * ca - d * cb
    L1 = N / S
    L3 = free - L1
    Dv = L1 * ca + d * sa + d * sb + L3 * cb
    return sa, ca, sb, cb, S, N, free, L1, L3, Dv


def _partials(a, b, C, d):
    sa, ca, sb, cb, S, N, free, L1, L3, Dv = _lengths(a, b, C, d)
    S2 = S * S
    N_a = -d * (sb + sa)
    N_b = free * cb
    L1_a = (N_a * S - N * ca) / S2
    L1_b = (N_b * S - N * cb) / S2
    L3_a = -L1_a - d
    L3_b = -L1_b - d
    Dv_a = L1_a * ca - L1 * sa + d * ca + L3_a * cb
    Dv_b = L1_b * ca + d * cb + L3_b * cb - L3 * sb
    return L1, L3, Dv, L1_a, L1_b, L3_a, L3_b, Dv_a, Dv_b


def _b_lower(a, C, d):
    """Root of L1(a, b) = 0 in b: the smallest feasible rear angle (front straight vanishes)."""
    ca = np.cos(a)
    b = d * (1.0 - ca) / (C - d * a)
    for _ in range(8):
        free = C - d * (a + b)
        N = free * np.sin(b) + d * ca - d * np.cos(b)
        b = b - N / (free * np.cos(b))
    return b


def solve_fin(a, D, C: float, d: float, *, check: bool = False) -> FinSolution:
    """Solve (4.53–4.56) for (L1, L2, L3, b) at arrays of servo angle ``a`` and spine ``D``.

    ``C`` is the tape length and ``d`` the buckle bend radius (m). Returns a
    :class:`FinSolution` whose ``feasible`` mask marks points where all three lengths are
    non-negative and the equations hold; with ``check=True`` an infeasible point raises
    :class:`InfeasibleShapeError` instead.
    """
    a, D = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(D, dtype=float))
    shape = a.shape
    a = a.ravel()
    D = D.ravel()
    ok = np.isfinite(a) & np.isfinite(D) & (a > 0.0) & (a < np.pi) & (D > 0.0)
    a_s = np.where(ok, a, 1.0)
    D_s = np.where(ok, D, 0.2 * C)

    lo = _b_lower(a_s, C, d)
    hi = np.full_like(lo, np.pi - 1e-9)
    D_lo = _lengths(a_s, lo, C, d)[-1]  # largest reachable D (L1 = 0)
    D_hi = _lengths(a_s, hi, C, d)[-1]  # smallest D before the rear folds over
    ok &= (D_s <= D_lo) & (D_s >= D_hi) & np.isfinite(lo)
    # Start from the chord between the bracket ends, then bracketed Newton on D(a, b) = D.
    span = np.where(ok, D_lo - D_hi, 1.0)
    b = lo + (hi - lo) * np.clip((D_lo - D_s) / span, 0.0, 1.0)
    sa, ca = np.sin(a_s), np.cos(a_s)
    fixed = d * sa - D_s  # terms of D(a, b) - D that do not depend on b
    Cda = C - d * a_s
    for _ in range(_NEWTON_ITERS):
        sb, cb = np.sin(b), np.cos(b)
        S = sa + sb
        free = Cda - d * b
        N = free * sb + d * (ca - cb)
        L1 = N / S
        L3 = free - L1
        g = L1 * ca + d * sb + L3 * cb + fixed
        L1_b = (free * cb * S - N * cb) / (S * S)
        slope = L1_b * ca + d * cb - (L1_b + d) * cb - L3 * sb
        lo = np.where(g > 0, b, lo)
        hi = np.where(g > 0, hi, b)
        step = b - g / slope
        b = np.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi))
        if np.max(np.abs(np.where(ok, g, 0.0)), initial=0.0) < _TOL_M:
            break

    L1, L3, Dv, L1_a, L1_b, L3_a, L3_b, Dv_a, Dv_b = _partials(a_s, b, C, d)
    L2 = d * (a_s + b)
    ok &= (L1 >= -1e-12) & (L3 >= -1e-12) & (L2 >= 0) & (np.abs(Dv - D_s) < 1e-9)
    db_da = -Dv_a / Dv_b  # implicit function theorem on D(a, b) = D
    db_dD = 1.0 / Dv_b

    if check and not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise InfeasibleShapeError(
            f"fin shape a = {a[i]:.6g} rad, D = {D[i]:.6g} m has no solution of the tape "
            f"geometry (C = {C} m, d = {d} m): some tape length would be negative"
        )

    def out(x):
        return np.where(ok, x, 0.0).reshape(shape)

    return FinSolution(
        a=a.reshape(shape),
        D=D.reshape(shape),
        L1=out(np.maximum(L1, 0.0)),
        L2=out(L2),
        L3=out(np.maximum(L3, 0.0)),
        b=out(b),
        feasible=ok.reshape(shape),
        dL1_da=out(L1_a + L1_b * db_da),
        dL1_dD=out(L1_b * db_dD),
        dL2_da=out(d * (1.0 + db_da)),
        dL2_dD=out(d * db_dD),
        dL3_da=out(L3_a + L3_b * db_da),
        dL3_dD=out(L3_b * db_dD),
        db_da=out(db_da),
        db_dD=out(db_dD),
    )


@dataclass(frozen=True)
class FinPoints:
    """Points along the fin at arclengths ``s`` (fin frame), with shape derivatives.

    ``pos`` (..., n, 2) in (u, v); ``phi`` (..., n) the tangent angle from the u axis;
    ``dpos_da``/``dpos_dD`` (..., n, 2) and ``dphi_da``/``dphi_dD`` (..., n).
    """

    s: np.ndarray
    pos: np.ndarray
    phi: np.ndarray
    dpos_da: np.ndarray
    dpos_dD: np.ndarray
    dphi_da: np.ndarray
    dphi_dD: np.ndarray


def fin_points(sol: FinSolution, s, C: float, d: float) -> FinPoints:
    """Pose of the tape at arclengths ``s`` (m from the front connection, shape (n,))."""
    s = np.asarray(s, dtype=float)
    e = (Ellipsis, None)  # broadcast solution fields against the n points
    a, D, L1, L2, b = sol.a[e], sol.D[e], sol.L1[e], sol.L2[e], sol.b[e]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    da = np.ones_like(a)
    dL1 = (sol.dL1_da[e], sol.dL1_dD[e])
    dbq = (sol.db_da[e], sol.db_dD[e])
    daq = (da, np.zeros_like(a))
    dDq = (np.zeros_like(a), np.ones_like(a))

    seg1 = s <= L1
    seg3 = s >= L1 + L2
    # front straight
    p1 = np.stack([s * ca, s * sa], -1)
    # arc: heading phi = a - (s - L1)/d about the buckle centre
    phi_arc = a - (s - L1) / d
    cphi, sphi = np.cos(phi_arc), np.sin(phi_arc)
    centre = np.stack([L1 * ca + d * sa, L1 * sa - d * ca], -1)
    p2 = centre + d * np.stack([-sphi, cphi], -1)
    # rear straight, measured back from the rear connection at (D, 0)
    back = C - s
    p3 = np.stack([D - back * cb, back * sb], -1)

    pos = np.where(seg1[..., None], p1, np.where(seg3[..., None], p3, p2))
    phi = np.where(seg1, a, np.where(seg3, -b, phi_arc))

    dpos, dphi = [], []
    for q in range(2):
        # straight 1 depends on a only
        d1 = np.stack([-s * sa, s * ca], -1) * daq[q][..., None]
        # arc: position as a function of (a, L1); phi depends on both
        dphi_arc = daq[q] + dL1[q] / d
        dc = np.stack(
            [
                (dL1[q] * ca - L1 * sa * daq[q]) + d * ca * daq[q],
                (dL1[q] * sa + L1 * ca * daq[q]) + d * sa * daq[q],
            ],
            -1,
        )
        d2 = dc + d * np.stack([-cphi, -sphi], -1) * dphi_arc[..., None]
        # straight 3 depends on D and b
        d3 = np.stack([dDq[q] + back * sb * dbq[q], back * cb * dbq[q]], -1)
        dpos.append(np.where(seg1[..., None], d1, np.where(seg3[..., None], d3, d2)))
        dphi.append(np.where(seg1, daq[q], np.where(seg3, -dbq[q], dphi_arc)))

    return FinPoints(
        s=s,
        pos=pos,
        phi=phi,
        dpos_da=dpos[0],
        dpos_dD=dpos[1],
        dphi_da=dphi[0],
        dphi_dD=dphi[1],
    )


def element_arclengths(n: int, C: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint arclengths and lengths of ``n`` equal elements along a tape of length C."""
    ell = np.full(n, C / n)
    return (np.arange(n) + 0.5) * (C / n), ell
