"""Step-wise free-swimming dynamics for the emulator (thesis §4.2.1, PHYSICS.md §4).

Units: pose g = (x m, y m, theta rad) in the tank frame, body velocity xi = (v_x m/s,
v_y m/s, omega rad/s), shape r = (a_L rad, a_R rad, D m), forces N, torques N m, s.

The shape r(t) is whatever the actuator plant delivers; only the body rows are integrated.
The state is the robot's momentum in the *world* frame, linear P = R(theta) p_lin and angular
L = p_theta + x P_y - y P_x about the tank origin, which change only by external forces
(drag, walls). The body momentum p = M_gg xi + M_gr rdot (from the Euler–Poincaré form
in PHYSICS.md §4) is recovered from them, so a drag-free robot conserves momentum exactly.

Speed: the model's Jacobians cost ~2 ms per shape (a geometry solve of both fins); the
emulator needs one every few ms at >= 20x real time. Each fin's element Jacobians depend
on its own angle and D only, so they are tabulated once on an (a, D) grid with the model's
own `jacobians` and interpolated bilinearly; the mass matrix and the drag force are then
the model's `mass_matrix(r, J)` and `drag_force(r, qdot, J)` (no second copy of the physics).
"""

from __future__ import annotations

import math

import numpy as np

from amoebot.shared.hydro import AmoebotModel


class JacobianTable:
    """Bilinear tables over (a, D) of each fin's element Jacobians and mass-matrix share.

    Built once from the model's own `jacobians` and `mass_matrix`: a fin's rows of J
    depend only on its angle and D, and M(r) is a sum over elements, so
    M(r) = M_left(a_L, D) + M_right(a_R, D) + M_floats+body (4.30).
    """

    def __init__(self, model: AmoebotModel, n_a: int = 49, n_D: int = 25) -> None:
        rb = model.robot
        self.model = model
        self.a = np.linspace(rb.r_min[0], rb.r_max[0], n_a)
        self.D = np.linspace(rb.r_min[2], rb.r_max[2], n_D)
        A, DD = np.meshgrid(self.a, self.D, indexing="ij")
        grid = np.stack([A, A, DD], axis=-1)          # r = (a, a, D): each fin at angle a
        J = model.jacobians(grid)                     # (n_a, n_D, E, 2, 6)
        n = model.n_fin if "left_fin" in model.parts else 0
        self.n = n
        self._floats = J[0, 0, 2 * n:].copy()         # shape-independent rows
        left, right, rest = (np.zeros_like(J) for _ in range(3))
        left[:, :, :n] = J[:, :, :n]
        right[:, :, n:2 * n] = J[:, :, n:2 * n]
        rest[:, :, 2 * n:] = J[:, :, 2 * n:]
        M0 = model.mass_matrix(grid, np.zeros_like(J))            # body only
        self.M_left = (model.mass_matrix(grid, left) - M0).reshape(n_a * n_D, 36)
        self.M_right = (model.mass_matrix(grid, right) - M0).reshape(n_a * n_D, 36)
        self.M_rest = model.mass_matrix(grid, rest)[0, 0]         # floats + body
        N = n_a * n_D
        # One table of rows [J_fin (flattened) | M_fin (6x6)]: left fins first, then right,
        # so that both fins are one gather and one weighted sum per step.
        J_left = J[:, :, :n].reshape(N, -1)
        J_right = J[:, :, n:2 * n].reshape(N, -1)
        self.rows = np.ascontiguousarray(np.block([[J_left, self.M_left],
                                                   [J_right, self.M_right]]))
        self.nJ = J_left.shape[1]
        self.N = N
        self.shape_J = (n, 2, 6)
        self._n_D = n_D
        self._a0, self._da = float(self.a[0]), float(self.a[1] - self.a[0])
        self._D0, self._dD = float(self.D[0]), float(self.D[1] - self.D[0])

    def _corners(self, a: float, D: float) -> tuple[list[int], list[float]]:
        na, nd = len(self.a), self._n_D
        ua = min(max((a - self._a0) / self._da, 0.0), na - 1.0)
        ud = min(max((D - self._D0) / self._dD, 0.0), nd - 1.0)
        i = min(int(ua), na - 2)
        j = min(int(ud), nd - 2)
        fa, fd = ua - i, ud - j
        k = i * nd + j
        return [k, k + nd, k + 1, k + nd + 1], [(1 - fa) * (1 - fd), fa * (1 - fd),
                                                (1 - fa) * fd, fa * fd]

    def __call__(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J (E, 2, 6), M (6, 6)) at one shape r (3,)."""
        a_l, a_r, D = (float(v) for v in r[:3])
        il, wl = self._corners(a_l, D)
        ir, wr = self._corners(a_r, D)
        W = np.zeros((2, 8))
        W[0, :4] = wl
        W[1, 4:] = wr
        both = W @ self.rows[il + [k + self.N for k in ir]]        # (2, nJ + 36)
        nJ = self.nJ
        J = np.concatenate([both[0, :nJ].reshape(self.shape_J),
                            both[1, :nJ].reshape(self.shape_J), self._floats])
        M = (both[0, nJ:] + both[1, nJ:]).reshape(6, 6) + self.M_rest
        return J, M


def _inv3(A: np.ndarray) -> np.ndarray:
    """Inverse of a 3x3 (the body block of M, symmetric positive definite) by cofactors:
    ~10x cheaper than np.linalg for one small matrix."""
    a, b, c = A[0]
    d, e, f = A[1]
    g, h, i = A[2]
    co = np.array([[e * i - f * h, c * h - b * i, b * f - c * e],
                   [f * g - d * i, a * i - c * g, c * d - a * f],
                   [d * h - e * g, b * g - a * h, a * e - b * d]])
    return co / (a * co[0, 0] + b * co[1, 0] + c * co[2, 0])


def rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


class FreeSwimmer:
    """The free robot: `step(dt, r, rdot)` advances the pose under the shape motion."""

    def __init__(self, model: AmoebotModel, g0: np.ndarray, table: JacobianTable | None = None
                 ) -> None:
        self.model = model
        self.table = table or JacobianTable(model)
        self.g = np.array(g0, dtype=float)
        self.P = np.zeros(2)     # world linear momentum (kg m/s)
        self.L = 0.0             # world angular momentum about the tank origin (kg m^2/s)
        self.xi = np.zeros(3)

    # body momentum <-> world momenta
    def body_momentum(self) -> np.ndarray:
        R = rot(self.g[2])
        p_lin = R.T @ self.P
        p_th = self.L - (self.g[0] * self.P[1] - self.g[1] * self.P[0])
        return np.array([p_lin[0], p_lin[1], p_th])

    def set_body_momentum(self, p: np.ndarray) -> None:
        R = rot(self.g[2])
        self.P = R @ p[:2]
        self.L = float(p[2] + self.g[0] * self.P[1] - self.g[1] * self.P[0])

    def velocity(self, r: np.ndarray, rdot: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray]:
        """(xi, M, J): body velocity from the momentum, xi = M_gg^-1 (p - M_gr rdot)."""
        J, M = self.table(r)
        xi = np.linalg.solve(M[:3, :3], self.body_momentum() - M[:3, 3:] @ rdot)
        return xi, M, J

    def step(self, dt: float, r: np.ndarray, rdot: np.ndarray) -> np.ndarray:
        """Advance dt (s) with the shape r, rdot held over the step. Returns xi.

        Scalar arithmetic for the 3-vectors (numpy's per-call cost dominates at this
        size); the drag is the model's `drag_force` on the tabulated Jacobians."""
        r = np.asarray(r, dtype=float)
        rdot = np.asarray(rdot, dtype=float)
        J, M = self.table(r)
        m = M[:3].tolist()
        mi = _inv3(M[:3, :3]).tolist()
        rd = rdot.tolist()
        b = [m[k][3] * rd[0] + m[k][4] * rd[1] + m[k][5] * rd[2] for k in range(3)]
        x, y, th = self.g.tolist()
        c, s = math.cos(th), math.sin(th)

        def xi_of(Px: float, Py: float, L: float) -> list[float]:
            # body momentum from the world momenta, then xi = M_gg^-1 (p - M_gr rdot)
            q = (c * Px + s * Py - b[0], -s * Px + c * Py - b[1], L - (x * Py - y * Px) - b[2])
            return [mi[k][0] * q[0] + mi[k][1] * q[1] + mi[k][2] * q[2] for k in range(3)]

        Px, Py, L = float(self.P[0]), float(self.P[1]), float(self.L)
        xi = xi_of(Px, Py, L)
        f0, f1, f2 = (-self.model.drag_force(r, np.array(xi + rd), J)[:3]).tolist()
        Fx, Fy = c * f0 - s * f1, s * f0 + c * f1
        # d/dt of world momenta = external forces (torque about the tank origin)
        Px, Py = Px + dt * Fx, Py + dt * Fy
        L = L + dt * (f2 + x * Fy - y * Fx)
        # pose with the velocity at the new momentum (semi-implicit Euler: stable drag)
        xi = xi_of(Px, Py, L)
        self.g = np.array([x + dt * (c * xi[0] - s * xi[1]), y + dt * (s * xi[0] + c * xi[1]),
                           th + dt * xi[2]])
        self.P = np.array([Px, Py])
        self.L = L
        self.xi = np.array(xi)
        return self.xi

    def apply_world_velocity(self, v_world: np.ndarray, r: np.ndarray, rdot: np.ndarray
                             ) -> None:
        """Contact: set the linear world velocity of the body origin (keeping omega) by
        changing the momentum by M_gg dxi, as an impulsive wall force would."""
        xi, M, _ = self.velocity(r, rdot)
        R = rot(self.g[2])
        new = xi.copy()
        new[:2] = R.T @ np.asarray(v_world, dtype=float)
        self.set_body_momentum(self.body_momentum() + M[:3, :3] @ (new - xi))
        self.xi = new

    def world_velocity(self) -> np.ndarray:
        return rot(self.g[2]) @ self.xi[:2]


class ExactSwimmer:
    """The same interface on `amoebot.shared.dynamics.FreeSwimmer` (RK4 with the model's
    exact geometry every step; ~2.7 ms per 10 ms step, so about 3x real time). For checks
    and slow, faithful runs (`--physics exact`)."""

    def __init__(self, model: AmoebotModel, g0: np.ndarray) -> None:
        from amoebot.shared.dynamics import FreeSwimmer as ModelSwimmer

        self.model = model
        self._fs = ModelSwimmer(model, tuple(np.asarray(g0, dtype=float)))
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self.xi = np.zeros(3)

    @property
    def g(self) -> np.ndarray:
        return self._fs.g

    @g.setter
    def g(self, value: np.ndarray) -> None:
        self._fs.g = np.array(value, dtype=float)

    def step(self, dt: float, r: np.ndarray, rdot: np.ndarray) -> np.ndarray:
        r, rdot = np.asarray(r, dtype=float), np.asarray(rdot, dtype=float)
        r0, rd0 = self._last if self._last is not None else (r, rdot)
        self._fs.step(dt, r0, rd0, r, rdot)
        self._last = (r.copy(), rdot.copy())
        self.xi = np.array(self._fs.xi, dtype=float)
        return self.xi

    def world_velocity(self) -> np.ndarray:
        return rot(self.g[2]) @ self.xi[:2]

    def apply_world_velocity(self, v_world: np.ndarray, r: np.ndarray, rdot: np.ndarray
                             ) -> None:
        new = self.xi.copy()
        new[:2] = rot(self.g[2]).T @ np.asarray(v_world, dtype=float)
        self._fs.set_body_velocity(new, r, rdot)
        self.xi = new
