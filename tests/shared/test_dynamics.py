"""Momentum-aware dynamics: the invariants of PHYSICS.md §4."""

import numpy as np
import pytest

from amoebot.shared.dynamics import (
    FreeSwimmer,
    ShapeTrajectory,
    constraint_force,
    rotation,
    simulate_fixed,
    simulate_flow,
    simulate_free,
    simulate_rail,
)
from amoebot.shared.errors import FileFormatError
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients


def _gait(robot, phase=(0.0, 0.0, np.pi / 2), f=0.5, frac=0.35):
    mean = robot.denormalise([0.5, 0.5, 0.5])
    amp = (robot.r_max - robot.r_min) * frac
    return ShapeTrajectory.sinusoid(mean, amp, f, phase)


def _no_drag(robot):
    c = robot.coeffs("mass_quadratic")
    return AmoebotModel(robot, Coefficients(c.rho_m_x, c.rho_m_y))


def _world_momentum(res):
    out = []
    for g, p in zip(res.g, res.p, strict=True):
        pl = rotation(g[2]) @ p[:2]
        out.append([pl[0], pl[1], p[2] + g[0] * pl[1] - g[1] * pl[0]])
    return np.array(out)


def test_momentum_is_conserved_without_drag(robot):
    # an arbitrary, non-symmetric shape motion and a nonzero initial momentum
    traj = _gait(robot, phase=(0.0, 1.3, 2.1), f=0.7)
    res = simulate_free(_no_drag(robot), traj, 3.0, dt=0.005, xi0=(0.02, -0.01, 0.1))
    W = _world_momentum(res)
    assert np.abs(W).max() > 1e-2
    np.testing.assert_allclose(W, np.broadcast_to(W[0], W.shape), atol=1e-10)


def test_from_rest_equals_reconstruction_equation(robot):
    m = _no_drag(robot)
    res = simulate_free(m, _gait(robot, phase=(0.0, 1.3, 2.1)), 2.0, dt=0.005)
    M = m.mass_matrix(res.r)
    rhs = np.einsum("nij,nj->ni", M[:, :3, 3:], res.rdot)[..., None]
    xi_rec = -np.linalg.solve(M[:, :3, :3], rhs)[..., 0]
    assert np.abs(xi_rec).max() > 1e-3
    np.testing.assert_allclose(res.xi, xi_rec, atol=1e-12)


def test_slow_gait_approaches_the_motility_map(robot):
    """Mass and linear drag: slowing a gait down, xi -> A(r) rdot (the low-Re limit)."""
    lin, mq = robot.coeffs("linear"), robot.coeffs("mass_quadratic")
    m = AmoebotModel(robot, Coefficients(mq.rho_m_x, mq.rho_m_y, lin.rho_l_x, lin.rho_l_y))
    errs = []
    for f in (0.2, 0.05, 0.0125):
        traj = _gait(robot, f=f)
        res = simulate_free(m, traj, 1.0 / f, dt=0.0025 / f)
        pred = np.einsum("nij,nj->ni", m.motility_map(res.r), res.rdot)
        late = len(res.t) // 2
        errs.append(np.abs(res.xi[late:] - pred[late:]).max() / np.abs(pred).max())
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] / errs[2] > 3  # inertial lag shrinks in proportion to the gait frequency
    assert errs[2] < 0.05


def test_time_reversal_of_kinematic_motion(robot):
    """With only linear drag, the reversed gait retraces the forward motion exactly."""
    m = AmoebotModel(robot, robot.coeffs("linear"))
    r_t = _gait(robot, phase=(0.0, 0.9, 1.7))
    fwd_traj = ShapeTrajectory(lambda t: r_t(t))
    period = 2.0
    rev_traj = ShapeTrajectory(lambda t: (lambda a: (a[0], -a[1], a[2]))(r_t(period - t)))
    # motility map xi = A(r) rdot: integrate the kinematic reconstruction directly
    t = np.linspace(0, period, 4001)

    def net(traj):
        r, rd, _ = traj(t)
        xi = np.einsum("nij,nj->ni", m.motility_map(r), rd)
        g = np.zeros(3)
        dt = t[1] - t[0]
        for k in range(len(t) - 1):
            x = 0.5 * (xi[k] + xi[k + 1])
            g = g + np.r_[rotation(g[2] + 0.5 * dt * x[2]) @ x[:2], x[2]] * dt
        return g

    g_f, g_r = net(fwd_traj), net(rev_traj)
    # reversing the path undoes the motion: g_r = g_f^{-1}
    inv = np.r_[-rotation(-g_f[2]) @ g_f[:2], -g_f[2]]
    np.testing.assert_allclose(g_r, inv, atol=1e-6)


def test_mirror_symmetry_of_free_swimming(robot):
    m = AmoebotModel(robot)
    base = _gait(robot, phase=(0.0, 0.8, 1.9))
    mirrored = ShapeTrajectory(lambda t: tuple(x[..., [1, 0, 2]] for x in base(t)))
    a = simulate_free(m, base, 4.0, dt=0.01)
    b = simulate_free(m, mirrored, 4.0, dt=0.01)
    assert np.abs(a.g[:, 1]).max() > 1e-3
    np.testing.assert_allclose(b.g, a.g * np.array([1.0, -1.0, -1.0]), atol=1e-12)


def test_symmetric_gait_swims_straight(robot):
    res = simulate_free(AmoebotModel(robot), _gait(robot), 10.0, dt=0.01)
    assert abs(res.g[-1, 0]) > 0.02
    np.testing.assert_allclose(res.g[:, 1:], 0.0, atol=1e-12)


def test_constraint_force_vanishes_along_a_free_trajectory(robot):
    """The constrained formulation (regressor) and the free integrator agree: f_b = 0."""
    m = AmoebotModel(robot)
    traj = _gait(robot, phase=(0.0, 0.8, 1.9))
    dt = 0.001
    res = simulate_free(m, traj, 2.0, dt=dt)
    idx = np.arange(300, 1990, 37)
    r, rd, rdd = traj(res.t[idx])
    xid = (res.xi[idx + 1] - res.xi[idx - 1]) / (2 * dt)
    f = constraint_force(m, r, rd, rdd, res.xi[idx], xid)
    ref = np.abs(constraint_force(m, r, rd, rdd)).max(axis=0)
    # element crossings of the straight/arc joints make the force jump at isolated instants
    err = np.median(np.abs(f), axis=0) / ref
    assert (err < 1e-4).all()


def test_fixed_base_force_equals_element_momentum_rates(robot):
    """f_b = d/dt(sum of element momenta) + drag, with element velocities and momentum
    rates taken by finite differences of positions alone (no Jacobians)."""
    m = AmoebotModel(robot)
    traj = _gait(robot, phase=(0.0, 0.8, 1.9), f=0.8)
    t = np.linspace(0.3, 1.1, 9)
    h = 1e-4

    def elem_state(tt):
        r = traj(np.atleast_1d(tt))[0]
        el = m.elements(r)
        return el.pos[0], el.psi[0]

    def momentum_and_drag(tt):
        p_m, psi = elem_state(tt)
        vel = (elem_state(tt + h * 1e-2)[0] - elem_state(tt - h * 1e-2)[0]) / (2e-2 * h)
        tv = np.stack([np.cos(psi), np.sin(psi)], -1)
        nv = np.stack([-tv[:, 1], tv[:, 0]], -1)
        vt, vn = np.sum(tv * vel, -1), np.sum(nv * vel, -1)
        ell = m.ell
        Pi = ell[:, None] * (m.rho[0] * vt[:, None] * tv + m.rho[1] * vn[:, None] * nv)
        F = ell[:, None] * (
            (m.rho[2] * vt + m.rho[4] * vt * np.abs(vt))[:, None] * tv
            + (m.rho[3] * vn + m.rho[5] * vn * np.abs(vn))[:, None] * nv
        )

        def wrench(V):
            tau = np.sum(p_m[:, 0] * V[:, 1] - p_m[:, 1] * V[:, 0])
            return np.array([V[:, 0].sum(), V[:, 1].sum(), tau])

        return wrench(Pi), wrench(F)

    expect = []
    for tt in t:
        rate = (momentum_and_drag(tt + h)[0] - momentum_and_drag(tt - h)[0]) / (2 * h)
        expect.append(rate + momentum_and_drag(tt)[1])
    expect = np.array(expect)
    got = simulate_fixed(m, traj, t).force
    np.testing.assert_allclose(got, expect, atol=2e-4 * np.abs(expect).max())


def test_flow_and_rail_modes(robot):
    m = AmoebotModel(robot)
    traj = _gait(robot)
    t = np.linspace(0, 2, 201)
    still = ShapeTrajectory(lambda tt: (np.broadcast_to(robot.denormalise([0.5, 0.5, 0.5]),
                                                          (*np.shape(tt), 3)),
                                        np.zeros((*np.shape(tt), 3)),
                                        np.zeros((*np.shape(tt), 3))))
    # a robot held still in a flow feels only drag: F_x = -(drag along x) < 0 ... pushes back
    flow = simulate_flow(m, still, t, 0.05)
    drag = m.drag_force(still(t)[0], np.concatenate([flow.xi, np.zeros((len(t), 3))], -1))
    np.testing.assert_allclose(flow.force, drag[:, :3], atol=1e-12)
    assert (flow.force[:, 0] > 0).all()
    # rail: the spring force balances the mean thrust, and the rail holds y and theta
    rail = simulate_rail(m, traj, 12.0, k_spring=5.0, dt=0.005)
    assert np.abs(rail.g[:, 1:]).max() == 0
    late = rail.t > 6
    assert np.mean(rail.force[late, 0]) == pytest.approx(-5.0 * np.mean(rail.g[late, 0]))
    assert np.abs(rail.g[:, 0]).max() > 1e-4


def test_free_swimmer_steps_match_simulate_free(robot):
    m = AmoebotModel(robot)
    traj = _gait(robot, phase=(0.0, 0.8, 1.9))
    dt = 0.005
    ref = simulate_free(m, traj, 1.0, dt=dt, xi0=(0.0, 0.0, 0.0))
    r0, rd0, _ = traj(np.array([0.0]))
    sw = FreeSwimmer(m, r0=r0[0], rdot0=rd0[0])
    for k in range(len(ref.t) - 1):
        a, b = traj(np.array([ref.t[k], ref.t[k + 1]]))[:2]
        sw.step(dt, a[0], b[0], a[1], b[1])
    np.testing.assert_allclose(sw.g, ref.g[-1], atol=1e-6)


def test_shape_samples_are_validated():
    t = np.linspace(0, 1, 10)
    r = np.ones((10, 3))
    with pytest.raises(FileFormatError, match="increase"):
        ShapeTrajectory.from_samples(t[::-1], r)
    r[3, 1] = np.nan
    with pytest.raises(FileFormatError, match="NaN"):
        ShapeTrajectory.from_samples(t, r)


def test_step_halving_changes_displacement_little(robot):
    m = AmoebotModel(robot)
    a = simulate_free(m, _gait(robot), 10.0, dt=0.01)
    b = simulate_free(m, _gait(robot), 10.0, dt=0.005)
    assert abs(b.g[-1, 0] - a.g[-1, 0]) < 1e-3 * abs(b.g[-1, 0])
