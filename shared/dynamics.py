"""Momentum-aware dynamics of the free robot and of constrained experiments (PHYSICS.md §4).

The fins are position-controlled, so the shape r(t) is prescribed and only the body is
integrated. State: world pose g = (x, y, θ) and body momentum p = M_gg ξ + M_gr ṙ, with the
SE(2) Euler–Poincaré equation

    ṗ = ad*_ξ p − D_g(ξ, ṙ) + f_b,    ξ = M_gg⁻¹ (p − M_gr ṙ),    ġ = R(θ) ξ,

ad*_ξ p = (ω p_y, −ω p_x, v_y p_x − v_x p_y). Integrating p rather than ξ needs no shape
derivative of M. Fixed-step RK4 keeps runs deterministic; the model is evaluated for a
whole block of steps at once (it is vectorised over time), so the Python loop only does
3-vector arithmetic and the per-element drag sum.

Units: s, m, rad, kg m/s (momentum), N, N m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from amoebot.shared.errors import FileFormatError
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.regressor import regressor

ShapeFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


class ShapeTrajectory:
    """A prescribed shape r(t) with its first two derivatives, (..., 3) per time."""

    def __init__(self, fn: ShapeFn, t_start: float = 0.0, t_end: float = np.inf) -> None:
        self._fn = fn
        self.t_start = float(t_start)
        self.t_end = float(t_end)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        r, rd, rdd = self._fn(t)
        return np.asarray(r), np.asarray(rd), np.asarray(rdd)

    @classmethod
    def from_samples(cls, t, r) -> ShapeTrajectory:
        """Interpolate samples (t (n,), r (n, 3)) with a C² cubic spline."""
        t = np.asarray(t, dtype=float)
        r = np.asarray(r, dtype=float)
        if t.ndim != 1 or r.shape != (len(t), 3):
            raise FileFormatError(
                f"shape samples need t (n,) and r (n, 3); got {t.shape} and {r.shape}"
            )
        if len(t) < 4:
            raise FileFormatError("shape samples: need at least 4 samples")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
            raise FileFormatError("shape samples contain NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            raise FileFormatError("shape samples: t (s) must increase strictly")
        spline = CubicSpline(t, r, axis=0)
        d1, d2 = spline.derivative(1), spline.derivative(2)

        def fn(tt):
            tt = np.clip(tt, t[0], t[-1])
            return spline(tt), d1(tt), d2(tt)

        return cls(fn, t[0], t[-1])

    @classmethod
    def sinusoid(
        cls, mean, amplitude, frequency_hz: float, phase=(0.0, 0.0, 0.0)
    ) -> ShapeTrajectory:
        """r_k(t) = mean_k + amplitude_k sin(2π f t + phase_k)."""
        mean, amp, ph = (np.asarray(x, dtype=float) for x in (mean, amplitude, phase))
        w = 2 * np.pi * frequency_hz

        def fn(t):
            arg = w * t[..., None] + ph
            return mean + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)

        return cls(fn)


@dataclass(frozen=True)
class SimResult:
    """Time series of a simulation; all arrays share the first axis (time, s)."""

    t: np.ndarray  # (n,) s
    g: np.ndarray  # (n, 3) world pose x, y (m), theta (rad)
    xi: np.ndarray  # (n, 3) body velocity v_x, v_y (m/s), omega (rad/s)
    p: np.ndarray  # (n, 3) body momentum (kg m/s, kg m/s, kg m²/s)
    r: np.ndarray  # (n, 3) shape a_L, a_R (rad), D (m)
    rdot: np.ndarray  # (n, 3) shape velocity
    force: np.ndarray | None = None  # (n, 3) constraint force on the body, where constrained


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _block(model: AmoebotModel, r, rdot, rows: np.ndarray):
    """Everything the RK stages need at shapes r (n, 3), computed in one vectorised pass.

    Element Jacobians are flattened to (n, 2E, 3) and cut to the rows that feel drag, so
    that a stage is two small matrix products: v = Jg xi + Jr rdot, drag = Jg^T f(v).
    """
    J = model.jacobians(r)
    M = model.mass_matrix(r, J)
    n, E = J.shape[0], J.shape[1]
    Minv = np.linalg.inv(M[:, :3, :3])
    Mgr_rdot = np.einsum("nij,nj->ni", M[:, :3, 3:], rdot)
    Jg = np.ascontiguousarray(J[..., :3].reshape(n, 2 * E, 3)[:, rows])
    JgT = np.ascontiguousarray(np.swapaxes(Jg, 1, 2))
    Jr_rdot = np.einsum("neij,nj->nei", J[..., 3:], rdot).reshape(n, 2 * E)[:, rows]
    return Minv, Mgr_rdot, Jg, JgT, Jr_rdot


class _Rhs:
    """Right-hand side of (g, p) for one precomputed shape sample."""

    def __init__(self, model: AmoebotModel) -> None:
        ell = np.repeat(model.ell, 2)
        w_lin = ell * np.tile(model.rho[2:4], len(model.ell))
        w_quad = ell * np.tile(model.rho[4:6], len(model.ell))
        # element-velocity rows (2 per element) that feel any drag: with the thesis'
        # coefficients only the lateral ones do, which halves the work of every stage
        self.rows = np.flatnonzero((w_lin != 0) | (w_quad != 0))
        self.w_lin, self.w_quad = w_lin[self.rows], w_quad[self.rows]
        self.has_lin = bool(np.any(self.w_lin))
        self.has_quad = bool(np.any(self.w_quad))

    def element_force(self, v: np.ndarray) -> np.ndarray:
        """Drag of each element row at its velocity v (linear and v|v| terms)."""
        if self.has_quad:
            f = self.w_quad * v * np.abs(v)
            if self.has_lin:
                f += self.w_lin * v
            return f
        return self.w_lin * v

    def stage(self, p0, p1, p2, Mi, gr, Jg, JgT, Jr_rdot):
        """One stage in plain floats: (v_x, v_y, omega, pdot_x, pdot_y, pdot_theta).

        ``Mi`` is M_gg⁻¹ flattened to 9 floats, ``gr`` = M_gr ṙ; only the element sums
        use numpy, so the small 3-vector algebra costs no array allocations.
        """
        q0, q1, q2 = p0 - gr[0], p1 - gr[1], p2 - gr[2]
        vx = Mi[0] * q0 + Mi[1] * q1 + Mi[2] * q2
        vy = Mi[3] * q0 + Mi[4] * q1 + Mi[5] * q2
        om = Mi[6] * q0 + Mi[7] * q1 + Mi[8] * q2
        v = Jg.dot((vx, vy, om))
        v += Jr_rdot
        d0, d1, d2 = JgT.dot(self.element_force(v)).tolist()
        return vx, vy, om, om * p1 - d0, -om * p0 - d1, vy * p0 - vx * p1 - d2

    def __call__(self, theta, p, Minv, Mgr_rdot, Jg, JgT, Jr_rdot, f_ext=None):
        xi = Minv @ (p - Mgr_rdot)
        v = Jg @ xi + Jr_rdot
        vx, vy, om = xi.tolist()
        p0, p1, _ = p.tolist()
        d0, d1, d2 = (JgT @ self.element_force(v)).tolist()
        pdot = np.array([om * p1 - d0, -om * p0 - d1, vy * p0 - vx * p1 - d2])
        if f_ext is not None:
            pdot = pdot + f_ext
        c, s = math.cos(theta), math.sin(theta)
        gdot = np.array([c * vx - s * vy, s * vx + c * vy, om])
        return gdot, pdot, xi


def simulate_free(
    model: AmoebotModel,
    traj: ShapeTrajectory,
    t_end: float,
    dt: float = 0.005,
    g0=(0.0, 0.0, 0.0),
    xi0=None,
    t_start: float | None = None,
    block: int = 500,
) -> SimResult:
    """Integrate the free-swimming robot (f_b = 0) under the prescribed shape ``traj``.

    Fixed-step RK4 with step ``dt`` (s) from ``t_start`` (default: the trajectory's start)
    to ``t_end``, from pose ``g0``. By default the robot and water start at rest (zero body
    momentum, so ξ(0) is the reconstruction −M_gg⁻¹ M_gr ṙ(0)); ``xi0`` sets ξ(0) instead.
    """
    t0 = traj.t_start if t_start is None else float(t_start)
    if not np.isfinite(t0):
        t0 = 0.0
    n = int(round((t_end - t0) / dt))
    if n < 1:
        raise ValueError(f"simulate_free: t_end ({t_end} s) must exceed the start ({t0} s)")
    ts = t0 + dt * np.arange(n + 1)
    rhs = _Rhs(model)
    rows = rhs.rows

    r0, rd0, _ = traj(np.array([t0]))
    M0 = model.mass_matrix(r0)[0]
    g = np.array(g0, dtype=float)
    if xi0 is None:
        p = np.zeros(3)
        xi_start = -np.linalg.solve(M0[:3, :3], M0[:3, 3:] @ rd0[0])
    else:
        xi_start = np.asarray(xi0, dtype=float)
        p = M0[:3, :3] @ xi_start + M0[:3, 3:] @ rd0[0]

    G = np.empty((n + 1, 3))
    P = np.empty((n + 1, 3))
    XI = np.empty((n + 1, 3))
    G[0], P[0] = g, p
    XI[0] = xi_start
    stage = rhs.stage
    x, y, th = g.tolist()
    p0, p1, p2 = p.tolist()
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0
    for k0 in range(0, n, block):
        k1 = min(n, k0 + block)
        # samples at t_k, t_k + dt/2, ..., t_k1: even indices are steps, odd are midpoints
        tt = t0 + dt * np.arange(2 * k0, 2 * k1 + 1) / 2.0
        r, rd, _ = traj(tt)
        Minv, Mgr, Jg, JgT, Jr = _block(model, r, rd, rows)
        Ml, Gl = Minv.reshape(len(tt), 9).tolist(), Mgr.tolist()
        for k in range(k0, k1):
            i = 2 * (k - k0)
            a = (Ml[i], Gl[i], Jg[i], JgT[i], Jr[i])
            m = (Ml[i + 1], Gl[i + 1], Jg[i + 1], JgT[i + 1], Jr[i + 1])
            b = (Ml[i + 2], Gl[i + 2], Jg[i + 2], JgT[i + 2], Jr[i + 2])
            # RK4 on (p, g); the pose enters only through theta in g-dot
            u1, v1, w1, a0, a1, a2 = stage(p0, p1, p2, *a)
            c, sn = math.cos(th), math.sin(th)
            gx1, gy1 = c * u1 - sn * v1, sn * u1 + c * v1
            u2, v2, w2, b0, b1, b2 = stage(p0 + h2 * a0, p1 + h2 * a1, p2 + h2 * a2, *m)
            c, sn = math.cos(th + h2 * w1), math.sin(th + h2 * w1)
            gx2, gy2 = c * u2 - sn * v2, sn * u2 + c * v2
            u3, v3, w3, c0, c1, c2 = stage(p0 + h2 * b0, p1 + h2 * b1, p2 + h2 * b2, *m)
            c, sn = math.cos(th + h2 * w2), math.sin(th + h2 * w2)
            gx3, gy3 = c * u3 - sn * v3, sn * u3 + c * v3
            u4, v4, w4, d0, d1, d2 = stage(p0 + h * c0, p1 + h * c1, p2 + h * c2, *b)
            c, sn = math.cos(th + h * w3), math.sin(th + h * w3)
            gx4, gy4 = c * u4 - sn * v4, sn * u4 + c * v4
            x += h6 * (gx1 + 2 * gx2 + 2 * gx3 + gx4)
            y += h6 * (gy1 + 2 * gy2 + 2 * gy3 + gy4)
            th += h6 * (w1 + 2 * w2 + 2 * w3 + w4)
            p0 += h6 * (a0 + 2 * b0 + 2 * c0 + d0)
            p1 += h6 * (a1 + 2 * b1 + 2 * c1 + d1)
            p2 += h6 * (a2 + 2 * b2 + 2 * c2 + d2)
            G[k + 1] = (x, y, th)
            P[k + 1] = (p0, p1, p2)
            Mi, gr = b[0], b[1]
            q0, q1, q2 = p0 - gr[0], p1 - gr[1], p2 - gr[2]
            XI[k + 1] = (
                Mi[0] * q0 + Mi[1] * q1 + Mi[2] * q2,
                Mi[3] * q0 + Mi[4] * q1 + Mi[5] * q2,
                Mi[6] * q0 + Mi[7] * q1 + Mi[8] * q2,
            )
    r_all, rd_all, _ = traj(ts)
    return SimResult(t=ts, g=G, xi=XI, p=P, r=r_all, rdot=rd_all)


class FreeSwimmer:
    """Step-by-step free swimming for an emulator whose shape comes from an actuator plant.

    ``step(dt, r0, rdot0, r1, rdot1)`` advances one RK4 step with the shape interpolated
    between the two given samples by a cubic Hermite curve; ``f_ext`` (body frame, N, N,
    N m) adds external forces such as wall contact.
    """

    def __init__(self, model: AmoebotModel, g0=(0.0, 0.0, 0.0), r0=None, rdot0=None) -> None:
        self.model = model
        self.g = np.array(g0, dtype=float)
        r0 = np.asarray(r0 if r0 is not None else model.robot.denormalise([0.5, 0.5, 0.5]))
        rdot0 = np.zeros(3) if rdot0 is None else np.asarray(rdot0, float)
        M0 = model.mass_matrix(r0)
        self.p = M0[:3, 3:] @ rdot0
        self.xi = np.zeros(3)
        self._rhs = _Rhs(model)
        self._rows = self._rhs.rows

    def step(self, dt: float, r0, rdot0, r1, rdot1, f_ext=None) -> None:
        r0, rd0, r1, rd1 = (np.asarray(x, dtype=float) for x in (r0, rdot0, r1, rdot1))
        r_mid = 0.5 * (r0 + r1) + dt / 8.0 * (rd0 - rd1)
        rd_mid = 1.5 * (r1 - r0) / dt - 0.25 * (rd0 + rd1)
        Minv, Mgr, Jg, JgT, Jr = _block(
            self.model, np.stack([r0, r_mid, r1]), np.stack([rd0, rd_mid, rd1]), self._rows
        )
        g, p, rhs = self.g, self.p, self._rhs
        a = (Minv[0], Mgr[0], Jg[0], JgT[0], Jr[0], f_ext)
        m = (Minv[1], Mgr[1], Jg[1], JgT[1], Jr[1], f_ext)
        b = (Minv[2], Mgr[2], Jg[2], JgT[2], Jr[2], f_ext)
        k1g, k1p, _ = rhs(g[2], p, *a)
        k2g, k2p, _ = rhs(g[2] + 0.5 * dt * k1g[2], p + 0.5 * dt * k1p, *m)
        k3g, k3p, _ = rhs(g[2] + 0.5 * dt * k2g[2], p + 0.5 * dt * k2p, *m)
        k4g, k4p, _ = rhs(g[2] + dt * k3g[2], p + dt * k3p, *b)
        self.g = g + dt / 6.0 * (k1g + 2 * k2g + 2 * k3g + k4g)
        self.p = p + dt / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p)
        self.xi = Minv[2] @ (self.p - Mgr[2])

    def set_body_velocity(self, xi, r, rdot) -> None:
        """Replace the body velocity (e.g. after a wall contact removed its normal part)."""
        M = self.model.mass_matrix(np.asarray(r, float))
        self.xi = np.asarray(xi, dtype=float)
        self.p = M[:3, :3] @ self.xi + M[:3, 3:] @ np.asarray(rdot, float)


def constraint_force(model: AmoebotModel, r, rdot, rddot, xi=None, xidot=None) -> np.ndarray:
    """Body-frame force/torque (..., 3) the constraint exerts on the robot (N, N, N m).

    With ``xi = xidot = 0`` this is the fixed base of the rig: f_b = d/dt(M_gr ṙ) + D_g
    (PHYSICS.md §4.4), what a load cell between base and robot measures.
    """
    R, offset = regressor(model, r, rdot, rddot, xi, xidot, return_offset=True)
    return np.einsum("...ij,j->...i", R, model.rho) + offset


def simulate_fixed(model: AmoebotModel, traj: ShapeTrajectory, t) -> SimResult:
    """Fixed base (the rig): ξ = 0; returns the constraint force at times ``t``."""
    t = np.asarray(t, dtype=float)
    r, rd, rdd = traj(t)
    z = np.zeros((len(t), 3))
    f = constraint_force(model, r, rd, rdd)
    M = model.mass_matrix(r)
    p = np.einsum("nij,nj->ni", M[:, :3, 3:], rd)
    return SimResult(t=t, g=z.copy(), xi=z.copy(), p=p, r=r, rdot=rd, force=f)


def simulate_flow(model: AmoebotModel, traj: ShapeTrajectory, t, speed: float) -> SimResult:
    """Held in a flow tank: constant body velocity (U, 0, 0) through the water."""
    t = np.asarray(t, dtype=float)
    r, rd, rdd = traj(t)
    xi = np.zeros((len(t), 3))
    xi[:, 0] = speed
    f = constraint_force(model, r, rd, rdd, xi, np.zeros_like(xi))
    M = model.mass_matrix(r)
    p = np.einsum("nij,nj->ni", M[:, :3, :3], xi) + np.einsum("nij,nj->ni", M[:, :3, 3:], rd)
    g = np.zeros((len(t), 3))
    g[:, 0] = speed * (t - t[0])
    return SimResult(t=t, g=g, xi=xi, p=p, r=r, rdot=rd, force=f)


def simulate_rail(
    model: AmoebotModel,
    traj: ShapeTrajectory,
    t_end: float,
    k_spring: float,
    dt: float = 0.002,
    t_start: float | None = None,
) -> SimResult:
    """On a rail along x held by a spring of stiffness ``k_spring`` (N/m) (thesis 4.40).

    Integrates x with p_x = M_xx ẋ + M_xr ṙ, ṗ_x = −D_x − k x (RK4); the returned force is
    (−k x, rail reaction F_y, rail reaction τ_z).
    """
    t0 = traj.t_start if t_start is None else float(t_start)
    if not np.isfinite(t0):
        t0 = 0.0
    n = int(round((t_end - t0) / dt))
    ts = t0 + dt * np.arange(n + 1)
    tt = t0 + dt * np.arange(2 * n + 1) / 2.0
    r, rd, _ = traj(tt)
    J = model.jacobians(r)
    M = model.mass_matrix(r, J)
    mxx = M[:, 0, 0]
    mxr = np.einsum("nj,nj->n", M[:, 0, 3:], rd)

    def f(i, x, px):
        xdot = (px - mxr[i]) / mxx[i]
        q = np.concatenate([[xdot, 0.0, 0.0], rd[i]])
        return xdot, -model.drag_force(r[i], q, J[i])[0] - k_spring * x

    x = 0.0
    px = mxr[0]
    X = np.empty(n + 1)
    V = np.empty(n + 1)
    X[0], V[0] = x, 0.0
    for k in range(n):
        i = 2 * k
        a1, b1 = f(i, x, px)
        a2, b2 = f(i + 1, x + 0.5 * dt * a1, px + 0.5 * dt * b1)
        a3, b3 = f(i + 1, x + 0.5 * dt * a2, px + 0.5 * dt * b2)
        a4, b4 = f(i + 2, x + dt * a3, px + dt * b3)
        x += dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        px += dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        X[k + 1], V[k + 1] = x, (px - mxr[i + 2]) / mxx[i + 2]
    r_s, rd_s, rdd_s = traj(ts)
    xi = np.zeros((n + 1, 3))
    xi[:, 0] = V
    acc = np.zeros_like(xi)
    acc[:, 0] = np.gradient(V, ts)
    f_all = constraint_force(model, r_s, rd_s, rdd_s, xi, acc)
    f_all[:, 0] = -k_spring * X
    g = np.zeros((n + 1, 3))
    g[:, 0] = X
    Ms = model.mass_matrix(r_s)
    p = np.einsum("nij,nj->ni", Ms[:, :3, :3], xi) + np.einsum("nij,nj->ni", Ms[:, :3, 3:], rd_s)
    return SimResult(t=ts, g=g, xi=xi, p=p, r=r_s, rdot=rd_s, force=f_all)
