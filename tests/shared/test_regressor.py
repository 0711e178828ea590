"""Regressor: R rho reproduces the constraint force; columns are single-coefficient forces."""

import numpy as np

from amoebot.shared.dynamics import constraint_force
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.regressor import regressor
from amoebot.shared.robot import Coefficients


def _states(rng, robot, n):
    r = robot.r_min + rng.uniform(0.05, 0.95, (n, 3)) * (robot.r_max - robot.r_min)
    rd = rng.normal(size=(n, 3)) * np.array([1.0, 1.0, 0.01])
    rdd = rng.normal(size=(n, 3)) * np.array([3.0, 3.0, 0.03])
    xi = rng.normal(size=(n, 3)) * np.array([0.05, 0.05, 0.2])
    xid = rng.normal(size=(n, 3)) * np.array([0.1, 0.1, 0.5])
    return r, rd, rdd, xi, xid


def test_regressor_times_coefficients_equals_constraint_force(robot, rng):
    for parts in (("left_fin",), ("left_fin", "right_fin", "floats", "body")):
        r, rd, rdd, xi, xid = _states(rng, robot, 40)
        rho = rng.uniform(0.1, 200.0, 6)
        m = AmoebotModel(robot, Coefficients.from_array(rho), parts=parts)
        R, f0 = regressor(m, r, rd, rdd, xi, xid, return_offset=True)
        f = constraint_force(m, r, rd, rdd, xi, xid)
        np.testing.assert_allclose(R @ rho + f0, f, rtol=1e-9, atol=1e-12 * np.abs(f).max())


def test_each_column_is_the_force_of_that_coefficient_alone(robot, rng):
    r, rd, rdd, xi, xid = _states(rng, robot, 25)
    m = AmoebotModel(robot, parts=("left_fin", "right_fin", "floats"))
    R = regressor(m, r, rd, rdd, xi, xid)
    for j in range(6):
        unit = np.zeros(6)
        unit[j] = 1.0
        f = constraint_force(m.with_coeffs(Coefficients.from_array(unit)), r, rd, rdd, xi, xid)
        np.testing.assert_allclose(R[..., j], f, rtol=1e-12, atol=1e-14)


def test_drag_columns_match_the_drag_model(robot, rng):
    r, rd, rdd, xi, xid = _states(rng, robot, 25)
    m = AmoebotModel(robot)
    R = regressor(m, r, rd, rdd, xi, xid)
    D = m.drag_force(r, np.concatenate([xi, rd], -1))[:, :3]
    np.testing.assert_allclose(R[..., 2:] @ m.rho[2:], D, rtol=1e-12, atol=1e-15)


def test_momentum_rate_matches_mass_matrix_form(robot, rng):
    """Mass columns equal d/dt(M q̇)_g − ad*_ξ p by finite differences of M along time."""
    m = AmoebotModel(robot, parts=("left_fin", "right_fin", "floats"))
    r, rd, rdd, xi, xid = _states(rng, robot, 10)
    h = 1e-6

    def p_of(s):
        rs = r + s * rd + 0.5 * s * s * rdd
        q = np.concatenate([xi + s * xid, rd + s * rdd], -1)
        return np.einsum("nij,nj->ni", m.mass_matrix(rs)[:, :3, :], q)

    pdot = (p_of(h) - p_of(-h)) / (2 * h)
    p = p_of(0.0)
    ad = np.stack([xi[:, 2] * p[:, 1], -xi[:, 2] * p[:, 0], xi[:, 1] * p[:, 0] - xi[:, 0] * p[:, 1]], -1)
    R = regressor(m, r, rd, rdd, xi, xid)
    np.testing.assert_allclose(R[..., :2] @ m.rho[:2], pdot - ad, rtol=1e-6, atol=1e-8)


def test_fixed_base_has_no_rigid_body_term(robot, rng):
    r, rd, rdd, _, _ = _states(rng, robot, 5)
    _, f0 = regressor(AmoebotModel(robot), r, rd, rdd, return_offset=True)
    assert np.abs(f0).max() == 0.0
