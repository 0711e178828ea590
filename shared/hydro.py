"""Hydrodynamic element model of the AmoeBot (thesis §4.2, Fig. 4.8; PHYSICS.md §3).

The robot is cut into short elements: ``fin_elements`` along each tape fin and
``float_elements`` along the perimeter of each float half, all with the tape's six
densities (thesis 4.3.3), plus a rigid body with mass and yaw inertia at the body origin.
Element ``i`` has length ``ell_i``, body-frame position ``p_i(r)`` and tangent angle
``psi_i(r)``. Its velocity in its own frame is ``J_i(r) qdot`` with ``qdot = (xi, rdot)``,

    J_i = R(-psi_i) [[1, 0, -p_y, dp_x/dr],
                     [0, 1,  p_x, dp_y/dr]]                           (2 x 6)

and, dropping the small elements' rotational terms (4.7),

    M(r) = sum_i J_i^T diag(ell rho_m_x, ell rho_m_y) J_i + diag(m, m, I_z, 0, 0, 0)  (4.30)
    D_L  = sum_i J_i^T diag(ell rho_l_x, ell rho_l_y) J_i qdot                       (4.25)
    D_Q  = sum_i J_i^T diag(ell rho_q_x, ell rho_q_y) (v_i ⊙ |v_i|),  v_i = J_i qdot  (4.26)

with the sign correction of PHYSICS.md §3 (drag always opposes the element's motion).
Generalised coordinates are ordered (v_x, v_y, omega, da_L, da_R, dD); shapes are
(a_L, a_R, D) in (rad, rad, m); forces in N, torques in N m.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from amoebot.shared.errors import InfeasibleShapeError
from amoebot.shared.geometry import element_arclengths, fin_points, solve_fin
from amoebot.shared.robot import Coefficients, Robot

PARTS = ("left_fin", "right_fin", "floats", "body")


@dataclass(frozen=True)
class Elements:
    """Element states at shapes r (...): body-frame pose and its shape derivatives."""

    pos: np.ndarray  # (..., E, 2) m
    psi: np.ndarray  # (..., E) rad, tangent angle from the body x axis
    ell: np.ndarray  # (E,) m
    dpos: np.ndarray  # (..., E, 2, 3) d p / d r
    dpsi: np.ndarray  # (..., E, 3) d psi / d r
    feasible: np.ndarray  # (...) bool
    pos2: np.ndarray | None = None  # (..., E, 2) rdot^T (d²p/dr²) rdot, if rdot was given


def _straight(p0, p1, n):
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    f = (np.arange(n) + 0.5) / n
    mid = p0 + f[:, None] * (p1 - p0)
    ang = np.full(n, np.arctan2(p1[1] - p0[1], p1[0] - p0[0]))
    return mid, ang, np.full(n, np.hypot(*(p1 - p0)) / n)


def _ellipse_arc(A, B, t0, t1, n):
    """n equal-arclength elements on (A sin t, B cos t) for t from t0 to t1."""
    t = np.linspace(t0, t1, 4001)
    xy = np.stack([A * np.sin(t), B * np.cos(t)], -1)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    s_mid = (np.arange(n) + 0.5) * cum[-1] / n
    tm = np.interp(s_mid, cum, t)
    mid = np.stack([A * np.sin(tm), B * np.cos(tm)], -1)
    sign = np.sign(t1 - t0)
    ang = np.arctan2(-B * np.sin(tm) * sign, A * np.cos(tm) * sign)
    return mid, ang, np.full(n, cum[-1] / n)


def float_perimeter(robot: Robot, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elements around both float halves: midpoints (2n, 2), tangent angles, lengths.

    Each half is the part of the ellipse x²/A² + y²/B² <= 1 with |y| >= channel half-width
    and |x| <= cut (ROBOT.md). Its straight edges and its elliptic arc get elements in
    proportion to their lengths, so no element straddles a corner (second-order
    convergence in n).
    """
    A, B = robot.float_semi_axes_m
    w = robot.float_channel_half_width_m
    xw = min(robot.float_cut_x_m, A * np.sqrt(1.0 - (w / B) ** 2))
    yc = B * np.sqrt(max(0.0, 1.0 - (xw / A) ** 2))
    t0 = np.arcsin(xw / A)
    arc_len = _ellipse_arc(A, B, t0, -t0, 1)[2][0]
    pieces = [("line", (-xw, w), (xw, w))]
    if yc > w + 1e-12:
        pieces.append(("line", (xw, w), (xw, yc)))
    pieces.append(("arc", t0, -t0))
    if yc > w + 1e-12:
        pieces.append(("line", (-xw, yc), (-xw, w)))
    lengths = np.array(
        [arc_len if p[0] == "arc" else np.hypot(*np.subtract(p[2], p[1])) for p in pieces]
    )
    counts = np.maximum(1, np.round(n * lengths / lengths.sum()).astype(int))
    counts[np.argmax(lengths)] += n - counts.sum()
    mids, angs, ells = [], [], []
    for piece, k in zip(pieces, counts, strict=True):
        m_, a_, l_ = _straight(piece[1], piece[2], k) if piece[0] == "line" else _ellipse_arc(
            A, B, piece[1], piece[2], k
        )
        mids.append(m_)
        angs.append(a_)
        ells.append(l_)
    mid, ang, ell = np.concatenate(mids), np.concatenate(angs), np.concatenate(ells)
    # the right half is the mirror image y -> -y (angles mirror too)
    return (
        np.concatenate([mid, mid * np.array([1.0, -1.0])]),
        np.concatenate([ang, -ang]),
        np.concatenate([ell, ell]),
    )


class AmoebotModel:
    """Elements, mass matrix, drag and motility map of the AmoeBot (or of one rig fin).

    ``parts`` chooses what the model contains; the system-identification rig is
    ``parts=("left_fin",)`` with ``fin_root`` at the fin's front connection relative to
    the load cell. Shapes always have three coordinates (a_L, a_R, D); unused ones are
    ignored. All methods broadcast over leading dimensions of ``r``.
    """

    def __init__(
        self,
        robot: Robot,
        coeffs: Coefficients | None = None,
        parts: Sequence[str] = PARTS,
        fin_root: tuple[float, float] | None = None,
        n_fin: int | None = None,
        n_float: int | None = None,
    ) -> None:
        unknown = set(parts) - set(PARTS)
        if unknown:
            raise ValueError(f"unknown model parts {sorted(unknown)}; choose from {PARTS}")
        self.robot = robot
        self.coeffs = coeffs if coeffs is not None else robot.coeffs("mass_quadratic")
        self.rho = self.coeffs.as_array()
        self.parts = tuple(parts)
        self.fin_root = tuple(fin_root) if fin_root is not None else robot.fin_root_m
        self.n_fin = int(n_fin or robot.fin_elements)
        self.n_float = int(n_float or robot.float_elements)
        self.C, self.d = robot.tape_length_m, robot.bend_radius_m
        self._s, ell_fin = element_arclengths(self.n_fin, self.C)
        self._fins = [p for p in ("left_fin", "right_fin") if p in self.parts]
        ells = [ell_fin] * len(self._fins)
        if "floats" in self.parts:
            self._float_pos, self._float_psi, ell_fl = float_perimeter(robot, self.n_float)
            ells.append(ell_fl)
        self.ell = np.concatenate(ells) if ells else np.zeros(0)
        self.body_mass = robot.body_mass_kg if "body" in self.parts else 0.0
        self.body_inertia = robot.body_yaw_inertia_kg_m2 if "body" in self.parts else 0.0

    def with_coeffs(self, coeffs: Coefficients) -> AmoebotModel:
        """The same geometry with other coefficients."""
        return AmoebotModel(
            self.robot, coeffs, self.parts, self.fin_root, self.n_fin, self.n_float
        )

    # -- geometry ---------------------------------------------------------------------

    def feasible(self, r) -> np.ndarray:
        """Mask of shapes where every fin in the model has a geometric solution."""
        r = np.asarray(r, dtype=float)
        ok = np.ones(r.shape[:-1], dtype=bool)
        for fin in self._fins:
            col = 0 if fin == "left_fin" else 1
            ok &= solve_fin(r[..., col], r[..., 2], self.C, self.d).feasible
        return ok

    def elements(self, r, check: bool = True, rdot=None) -> Elements:
        """Body-frame element poses at shapes ``r`` (..., 3) with their shape derivatives.

        With ``rdot`` also the second derivative of the positions along it (``pos2``), the
        curvature part of the elements' acceleration that the regressor needs.
        """
        r = np.asarray(r, dtype=float)
        lead = r.shape[:-1]
        pos, psi, dpos, dpsi, pos2 = [], [], [], [], []
        if rdot is not None:
            rdot = np.broadcast_to(np.asarray(rdot, dtype=float), r.shape)
        feasible = np.ones(lead, dtype=bool)
        x0, y0 = self.fin_root
        for fin in self._fins:
            left = fin == "left_fin"
            col = 0 if left else 1
            sol = solve_fin(r[..., col], r[..., 2], self.C, self.d)
            feasible &= sol.feasible
            direction = None if rdot is None else (rdot[..., col], rdot[..., 2])
            pts = fin_points(sol, self._s, self.C, self.d, direction)
            side = 1.0 if left else -1.0
            if rdot is not None:
                pos2.append(np.stack([-pts.pos2[..., 0], side * pts.pos2[..., 1]], -1))
            # fin frame (u rearward, v outward) -> body frame
            pos.append(np.stack([x0 - pts.pos[..., 0], side * (y0 + pts.pos[..., 1])], -1))
            psi.append(np.pi - side * pts.phi)
            dp = np.zeros((*lead, self.n_fin, 2, 3))
            dp[..., 0, col] = -pts.dpos_da[..., 0]
            dp[..., 1, col] = side * pts.dpos_da[..., 1]
            dp[..., 0, 2] = -pts.dpos_dD[..., 0]
            dp[..., 1, 2] = side * pts.dpos_dD[..., 1]
            ds = np.zeros((*lead, self.n_fin, 3))
            ds[..., col] = -side * pts.dphi_da
            ds[..., 2] = -side * pts.dphi_dD
            dpos.append(dp)
            dpsi.append(ds)
        if "floats" in self.parts:
            nf = len(self._float_psi)
            pos.append(np.broadcast_to(self._float_pos, (*lead, nf, 2)))
            psi.append(np.broadcast_to(self._float_psi, (*lead, nf)))
            dpos.append(np.zeros((*lead, nf, 2, 3)))
            dpsi.append(np.zeros((*lead, nf, 3)))
            if rdot is not None:
                pos2.append(np.zeros((*lead, nf, 2)))
        if check and not feasible.all():
            bad = r[~feasible][0] if lead else r
            raise InfeasibleShapeError(
                f"shape a_L = {bad[0]:.6g} rad, a_R = {bad[1]:.6g} rad, D = {bad[2]:.6g} m "
                "is outside the fin geometry's feasible region (a tape length would be "
                "negative)"
            )
        return Elements(
            pos=np.concatenate(pos, axis=-2),
            psi=np.concatenate(psi, axis=-1),
            ell=self.ell,
            dpos=np.concatenate(dpos, axis=-3),
            dpsi=np.concatenate(dpsi, axis=-2),
            feasible=feasible,
            pos2=np.concatenate(pos2, axis=-2) if rdot is not None else None,
        )

    def jacobians(self, r, el: Elements | None = None) -> np.ndarray:
        """Element Jacobians J_i(r), (..., E, 2, 6): (xi, rdot) -> element-frame velocity.

        J_i = R(-psi) [[1, 0, -p_y, dp_x/dr], [0, 1, p_x, dp_y/dr]], filled in place.
        """
        el = el if el is not None else self.elements(r)
        c, s = np.cos(el.psi), np.sin(el.psi)
        px, py = el.pos[..., 0], el.pos[..., 1]
        J = np.empty((*el.psi.shape, 2, 6))
        J[..., 0, 0] = c
        J[..., 0, 1] = s
        J[..., 0, 2] = s * px - c * py
        J[..., 1, 0] = -s
        J[..., 1, 1] = c
        J[..., 1, 2] = c * px + s * py
        dx, dy = el.dpos[..., 0, :], el.dpos[..., 1, :]
        J[..., 0, 3:] = c[..., None] * dx + s[..., None] * dy
        J[..., 1, 3:] = c[..., None] * dy - s[..., None] * dx
        return J

    # -- pullbacks --------------------------------------------------------------------

    def _pullback(self, J: np.ndarray, kx: float, ky: float) -> np.ndarray:
        """sum_i ell_i J_i^T diag(kx, ky) J_i as batched matrix products (..., 6, 6)."""
        J0, J1 = J[..., 0, :], J[..., 1, :]
        w = self.ell[:, None]
        return np.swapaxes(J0, -1, -2) @ (J0 * (kx * w)) + np.swapaxes(J1, -1, -2) @ (
            J1 * (ky * w)
        )

    def _body_mass(self, shape: tuple[int, ...]) -> np.ndarray:
        Mb = np.zeros((*shape, 6, 6))
        Mb[..., 0, 0] = Mb[..., 1, 1] = self.body_mass
        Mb[..., 2, 2] = self.body_inertia
        return Mb

    def mass_matrix(self, r, J: np.ndarray | None = None) -> np.ndarray:
        """M(r) (..., 6, 6) in kg, kg m, kg m² (4.5, 4.30) including the rigid body."""
        J = J if J is not None else self.jacobians(r)
        M = self._pullback(J, self.rho[0], self.rho[1])
        return M + self._body_mass(M.shape[:-2])

    def linear_drag_matrix(self, r, J: np.ndarray | None = None) -> np.ndarray:
        """sum_i J_i^T d_L,i J_i (..., 6, 6) of the linear drag coefficients (4.25)."""
        J = J if J is not None else self.jacobians(r)
        return self._pullback(J, self.rho[2], self.rho[3])

    def drag_force(self, r, qdot, J: np.ndarray | None = None) -> np.ndarray:
        """Resistive generalised force D_L + D_Q (..., 6) at shape r and velocity qdot."""
        J = J if J is not None else self.jacobians(r)
        v = np.einsum("...eij,...j->...ei", J, np.asarray(qdot, dtype=float))
        lin = self.rho[2:4]
        quad = self.rho[4:6]
        f = self.ell[:, None] * (lin * v + quad * v * np.abs(v))
        return np.einsum("...eij,...ei->...j", J, f)

    def motility_map(self, r, J: np.ndarray | None = None) -> np.ndarray:
        """Low-Reynolds motility map A(r) = -D_gg^-1 D_gr (..., 3, 3): xi = A(r) rdot.

        Uses the model's *linear* drag coefficients (the thesis' linear-only model).
        """
        if not np.any(self.rho[2:4] > 0):
            raise ValueError(
                "motility_map needs linear drag coefficients (rho_l_x, rho_l_y); this model "
                "has none: build it with robot.coeffs('linear')"
            )
        Dm = self.linear_drag_matrix(r, J)
        return -np.linalg.solve(Dm[..., :3, :3], Dm[..., :3, 3:])

    def drag_metric(self, r, J: np.ndarray | None = None) -> np.ndarray:
        """Drag power metric G = [A; I]^T D [A; I] (..., 3, 3) on shape velocities (W s²)."""
        Dm = self.linear_drag_matrix(r, J)
        A = -np.linalg.solve(Dm[..., :3, :3], Dm[..., :3, 3:])
        eye = np.broadcast_to(np.eye(3), A.shape)
        T = np.concatenate([A, eye], axis=-2)
        return np.swapaxes(T, -1, -2) @ Dm @ T
