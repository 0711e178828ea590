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
    """Root of L1(a, b) = 0 in b: the smallest feasible rear angle (front straight vanishes).

    b is small there (d << C), so the linearised root is an excellent start and three
    Newton steps reach machine precision.
    """
    ca = np.cos(a)
    b = d * (1.0 - ca) / (C - d * a)
    for _ in range(3):
        free = C - d * (a + b)
        N = free * np.sin(b) + d * (ca - np.cos(b))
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
    hi = np.full_like(lo, np.pi)
    sa, ca = np.sin(a_s), np.cos(a_s)
    # largest reachable D (L1 = 0 at b_lo) and smallest (rear folded back, b = pi)
    D_lo = d * (sa + np.sin(lo)) + (C - d * (a_s + lo)) * np.cos(lo)
    L1_pi = d * (1.0 + ca) / sa
    D_hi = L1_pi * ca + d * sa - (C - d * (a_s + np.pi) - L1_pi)
    ok &= (D_s <= D_lo) & (D_s >= D_hi) & np.isfinite(lo)
    # Start from the chord between the bracket ends, then bracketed Newton on D(a, b) = D.
    span = np.where(ok, D_lo - D_hi, 1.0)
    b = lo + (hi - lo) * np.clip((D_lo - D_s) / span, 0.0, 1.0)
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


def second_directional(sol: FinSolution, u_a, u_D, C: float, d: float):
    """Second derivatives of b and L1 along the shape direction (u_a, u_D): (b'', L1'').

    Implicit function theorem on F(a, b) = D(a, b) − D = 0 (F_D = −1, no D in F):
    b'' = −(F_aa u_a² + 2 F_ab u_a b' + F_bb b'²) / F_b. The second partials of the explicit
    functions D(a, b) and L1(a, b) come from central differences of their analytic first
    partials (per sample, not per point), accurate to ~1e-10 relative.
    """
    a, b = sol.a, sol.b
    u_a = np.asarray(u_a, dtype=float)
    u_D = np.asarray(u_D, dtype=float)
    ok = sol.feasible
    a = np.where(ok, a, 1.0)
    b = np.where(ok, b, 0.5)
    h = 1e-6
    _, _, _, L1a_p, L1b_p, _, _, Da_p, Db_p = _partials(a + h, b, C, d)
    _, _, _, L1a_m, L1b_m, _, _, Da_m, Db_m = _partials(a - h, b, C, d)
    _, _, _, L1a_bp, L1b_bp, _, _, Da_bp, Db_bp = _partials(a, b + h, C, d)
    _, _, _, L1a_bm, L1b_bm, _, _, Da_bm, Db_bm = _partials(a, b - h, C, d)
    _, _, _, _, L1_b, _, _, _, D_b = _partials(a, b, C, d)
    F_aa = (Da_p - Da_m) / (2 * h)
    F_bb = (Db_bp - Db_bm) / (2 * h)
    F_ab = 0.5 * ((Da_bp - Da_bm) + (Db_p - Db_m)) / (2 * h)
    L1_aa = (L1a_p - L1a_m) / (2 * h)
    L1_bb = (L1b_bp - L1b_bm) / (2 * h)
    L1_ab = 0.5 * ((L1a_bp - L1a_bm) + (L1b_p - L1b_m)) / (2 * h)
    b1 = sol.db_da * u_a + sol.db_dD * u_D
    b2 = -(F_aa * u_a**2 + 2 * F_ab * u_a * b1 + F_bb * b1**2) / D_b
    L1_2 = L1_aa * u_a**2 + 2 * L1_ab * u_a * b1 + L1_bb * b1**2 + L1_b * b2
    return np.where(ok, b2, 0.0), np.where(ok, L1_2, 0.0)


@dataclass(frozen=True)
class FinPoints:
    """Points along the fin at arclengths ``s`` (fin frame), with shape derivatives.

    ``pos`` (..., n, 2) in (u, v); ``phi`` (..., n) the tangent angle from the u axis;
    ``dpos_da``/``dpos_dD`` (..., n, 2) and ``dphi_da``/``dphi_dD`` (..., n). With a
    direction ``u`` = (u_a, u_D), also ``pos2`` (..., n, 2) and ``phi2`` (..., n): the
    second derivatives along u (for a motion with shape velocity u, the part of the point's
    acceleration that does not come from the shape acceleration).
    """

    s: np.ndarray
    pos: np.ndarray
    phi: np.ndarray
    dpos_da: np.ndarray
    dpos_dD: np.ndarray
    dphi_da: np.ndarray
    dphi_dD: np.ndarray
    pos2: np.ndarray | None = None
    phi2: np.ndarray | None = None


def fin_points(sol: FinSolution, s, C: float, d: float, direction=None) -> FinPoints:
    """Pose of the tape at arclengths ``s`` (m from the front connection, shape (n,)).

    The tape is material: the point at arclength s is the same piece of tape for every
    shape, moving from the front straight through the buckle arc as L1 changes.
    """
    s = np.asarray(s, dtype=float)
    e = (Ellipsis, None)  # broadcast solution fields against the n points
    a, D, L1, L2, b = sol.a[e], sol.D[e], sol.L1[e], sol.L2[e], sol.b[e]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    m1 = s <= L1
    m3 = s >= L1 + L2

    def pick(x1, x2, x3):
        return np.where(m1, x1, np.where(m3, x3, x2))

    back = C - s
    phi_arc = a - (s - L1) / d
    cp, sp = np.cos(phi_arc), np.sin(phi_arc)
    cx = L1 * ca + d * sa  # buckle centre
    cy = L1 * sa - d * ca
    pos = np.stack(
        [pick(s * ca, cx - d * sp, D - back * cb), pick(s * sa, cy + d * cp, back * sb)], -1
    )
    phi = pick(a, phi_arc, -b)

    dL1 = (sol.dL1_da[e], sol.dL1_dD[e])
    dbq = (sol.db_da[e], sol.db_dD[e])
    dpos, dphi = [], []
    for q in range(2):
        da = 1.0 if q == 0 else 0.0
        dD = 1.0 - da
        dphi_arc = da + dL1[q] / d
        dcx = dL1[q] * ca - L1 * sa * da + d * ca * da
        dcy = dL1[q] * sa + L1 * ca * da + d * sa * da
        dx = pick(-s * sa * da, dcx - d * cp * dphi_arc, dD + back * sb * dbq[q])
        dy = pick(s * ca * da, dcy - d * sp * dphi_arc, back * cb * dbq[q])
        dpos.append(np.stack([dx, dy], -1))
        dphi.append(pick(np.full_like(phi_arc, da), dphi_arc, -dbq[q]))

    pos2 = phi2 = None
    if direction is not None:
        u_a, u_D = (np.asarray(x, dtype=float) for x in direction)
        b2, L1_2 = second_directional(sol, u_a, u_D, C, d)
        u_a, u_D, b2, L1_2 = u_a[e], u_D[e], b2[e], L1_2[e]
        L1_1 = dL1[0] * u_a + dL1[1] * u_D
        b1 = dbq[0] * u_a + dbq[1] * u_D
        ph1 = u_a + L1_1 / d
        ph2 = L1_2 / d
        # buckle centre: c = L1 (ca, sa) + d (sa, -ca), with a'' = 0 along a straight line
        ccx = L1_2 * ca - 2 * L1_1 * sa * u_a - L1 * ca * u_a**2 - d * sa * u_a**2
        ccy = L1_2 * sa + 2 * L1_1 * ca * u_a - L1 * sa * u_a**2 + d * ca * u_a**2
        x2 = pick(
            -s * ca * u_a**2,
            ccx - d * cp * ph2 + d * sp * ph1**2,
            back * (cb * b1**2 + sb * b2),
        )
        y2 = pick(
            -s * sa * u_a**2,
            ccy - d * sp * ph2 - d * cp * ph1**2,
            back * (-sb * b1**2 + cb * b2),
        )
        pos2 = np.stack([x2, y2], -1)
        phi2 = pick(np.zeros_like(phi_arc), ph2, -b2)

    return FinPoints(
        s=s,
        pos=pos,
        phi=phi,
        dpos_da=dpos[0],
        dpos_dD=dpos[1],
        dphi_da=dphi[0],
        dphi_dD=dphi[1],
        pos2=pos2,
        phi2=phi2,
    )


def element_arclengths(n: int, C: float) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint arclengths and lengths of ``n`` equal elements along a tape of length C."""
    ell = np.full(n, C / n)
    return (np.arange(n) + 0.5) * (C / n), ell
