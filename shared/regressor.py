"""Constraint forces linear in the six tape coefficients (thesis 4.36–4.43, PHYSICS.md §5).

For a body moving with velocity ``xi`` and acceleration ``xidot`` (zero on the fixed rig)
while the fins follow ``r(t)``, the generalised body force the constraint must supply is

    f_b = d/dt p − ad*_xi p + D_g,        p = sum_i (Pi_i, p_i × Pi_i) + p_body,

with Pi_i the element's momentum in body axes and ad*_xi p = (ω p_y, −ω p_x,
v_y p_x − v_x p_y) (SE(2) Euler–Poincaré, equivalent to 4.27's body rows). Every element
term is linear in one coefficient, so the columns below are the thesis' "trendlines"
(Fig. 4.7): the force each coefficient would produce alone at unit value. The rigid body's
own mass is not a coefficient and comes back as an offset.

Element acceleration needs the second shape derivative of element positions along the
motion, ``kappa = (d/dt ∂p/∂r) rdot``, which the geometry provides
(:func:`amoebot.shared.geometry.second_directional`).
"""

from __future__ import annotations

import numpy as np

from amoebot.shared.hydro import AmoebotModel


def _ad_star(xi: np.ndarray, p: np.ndarray) -> np.ndarray:
    vx, vy, om = xi[..., 0], xi[..., 1], xi[..., 2]
    return np.stack([om * p[..., 1], -om * p[..., 0], vy * p[..., 0] - vx * p[..., 1]], -1)


def _wrench(pos: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Sum over elements of (F_x, F_y, p × F) for element forces F (..., E, 2)."""
    tau = pos[..., 0] * F[..., 1] - pos[..., 1] * F[..., 0]
    return np.stack([F[..., 0].sum(-1), F[..., 1].sum(-1), tau.sum(-1)], -1)


def _prep(r, rdot, rddot, xi, xidot):
    r = np.asarray(r, dtype=float)
    rdot = np.asarray(rdot, dtype=float)
    rddot = np.asarray(rddot, dtype=float)
    xi = np.zeros(3) if xi is None else np.asarray(xi, dtype=float)
    xidot = np.zeros(3) if xidot is None else np.asarray(xidot, dtype=float)
    return np.broadcast_arrays(r, rdot, rddot, xi, xidot)


_CHUNK = 1024  # samples per pass: keeps the (samples x elements) temporaries in cache


def regressor(
    model: AmoebotModel,
    r,
    rdot,
    rddot,
    xi=None,
    xidot=None,
    *,
    return_offset: bool = False,
):
    """Regression matrix R (..., 3, 6) with f_b = R @ rho (+ offset), body frame.

    Rows (F_x, F_y, tau_z) in N, N, N m; columns in the order of ``COEFF_NAMES``
    (rho_m_x, rho_m_y, rho_l_x, rho_l_y, rho_q_x, rho_q_y). ``xi``/``xidot`` default to
    zero (fixed base). With ``return_offset`` also returns the rigid body's own
    contribution (..., 3), which does not depend on the coefficients.
    """
    r, rdot, rddot, xi, xidot = _prep(r, rdot, rddot, xi, xidot)
    lead = r.shape[:-1]
    flat = [x.reshape(-1, 3) for x in (r, rdot, rddot, xi, xidot)]
    n = flat[0].shape[0]
    R = np.empty((n, 3, 6))
    off = np.empty((n, 3))
    for i in range(0, n, _CHUNK):
        part = slice(i, i + _CHUNK)
        R[part], off[part] = _regressor(model, *(x[part] for x in flat))
    R, off = R.reshape(*lead, 3, 6), off.reshape(*lead, 3)
    return (R, off) if return_offset else R


def _regressor(model, r, rdot, rddot, xi, xidot):
    el = model.elements(r, rdot=rdot)
    P = el.dpos
    pdot = np.einsum("...eij,...j->...ei", P, rdot)
    psidot = np.einsum("...ej,...j->...e", el.dpsi, rdot)
    kappa = el.pos2  # (d/dt dp/dr) rdot: the curvature part of the element acceleration

    vx, vy, om = (xi[..., k, None] for k in range(3))
    ax, ay, al = (xidot[..., k, None] for k in range(3))
    px, py = el.pos[..., 0], el.pos[..., 1]
    acc = np.einsum("...eij,...j->...ei", P, rddot) + kappa
    # velocity of the element point through the water, and the rate of its body-axis
    # components
    w = np.stack([vx - om * py + pdot[..., 0], vy + om * px + pdot[..., 1]], -1)
    wd = np.stack(
        [
            ax - al * py - om * pdot[..., 1] + acc[..., 0],
            ay + al * px + om * pdot[..., 0] + acc[..., 1],
        ],
        -1,
    )
    c, s = np.cos(el.psi), np.sin(el.psi)
    t = np.stack([c, s], -1)
    n = np.stack([-s, c], -1)
    ell = el.ell[:, None]

    cols = []
    drag_cols = []
    for e, edot in ((t, psidot[..., None] * n), (n, -psidot[..., None] * t)):
        ve = np.sum(e * w, -1)[..., None]
        ved = (np.sum(edot * w, -1) + np.sum(e * wd, -1))[..., None]
        Pi = ell * e * ve
        Pid = ell * (edot * ve + e * ved)
        p_g = _wrench(el.pos, Pi)
        tau_rate = (
            pdot[..., 0] * Pi[..., 1]
            - pdot[..., 1] * Pi[..., 0]
            + px * Pid[..., 1]
            - py * Pid[..., 0]
        ).sum(-1)
        pdot_g = np.stack([Pid[..., 0].sum(-1), Pid[..., 1].sum(-1), tau_rate], -1)
        cols.append(pdot_g - _ad_star(xi, p_g))
        F_lin = ell * e * ve
        drag_cols.append((_wrench(el.pos, F_lin), _wrench(el.pos, F_lin * np.abs(ve))))
    R = np.stack(
        [cols[0], cols[1], drag_cols[0][0], drag_cols[1][0], drag_cols[0][1], drag_cols[1][1]],
        -1,
    )
    m, inertia = model.body_mass, model.body_inertia
    p_b = np.stack([m * xi[..., 0], m * xi[..., 1], inertia * xi[..., 2]], -1)
    pd_b = np.stack([m * xidot[..., 0], m * xidot[..., 1], inertia * xidot[..., 2]], -1)
    return R, pd_b - _ad_star(xi, p_b)
