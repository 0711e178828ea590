"""Hydrodynamic elements: symmetry, pullbacks, motility map, convergence in element count."""

import numpy as np
import pytest

from amoebot.shared.errors import InfeasibleShapeError
from amoebot.shared.hydro import AmoebotModel

MIRROR = np.diag([1.0, -1.0, -1.0])  # (v_x, v_y, omega) under y -> -y


def test_mirror_symmetry_between_fins(robot, rng, random_shapes):
    m = AmoebotModel(robot)
    r = random_shapes(20)
    el = m.elements(r)
    el_sw = m.elements(r[:, [1, 0, 2]])
    n = m.n_fin
    left, right = el.pos[:, :n], el_sw.pos[:, n : 2 * n]
    np.testing.assert_allclose(right, left * np.array([1.0, -1.0]), atol=1e-14)
    # swapping the fins mirrors the mass matrix: P M(r) P = M(swap r)
    P = np.zeros((6, 6))
    P[:3, :3] = MIRROR
    P[3, 4] = P[4, 3] = P[5, 5] = 1.0
    np.testing.assert_allclose(P @ m.mass_matrix(r) @ P, m.mass_matrix(r[:, [1, 0, 2]]),
                               atol=1e-12)


def test_mass_matrix_is_symmetric_positive_definite(robot, rng, random_shapes):
    M = AmoebotModel(robot).mass_matrix(random_shapes(50))
    np.testing.assert_allclose(M, np.swapaxes(M, -1, -2), atol=1e-14)
    assert np.linalg.eigvalsh(M).min() > 0


def test_rigid_body_adds_its_mass_and_inertia(robot, rng, random_shapes):
    r = random_shapes(3)
    with_body = AmoebotModel(robot).mass_matrix(r)
    without = AmoebotModel(robot, parts=("left_fin", "right_fin", "floats")).mass_matrix(r)
    diff = with_body - without
    expect = np.zeros((6, 6))
    expect[0, 0] = expect[1, 1] = robot.body_mass_kg
    expect[2, 2] = robot.body_yaw_inertia_kg_m2
    np.testing.assert_allclose(diff, np.broadcast_to(expect, diff.shape), atol=1e-14)


def test_kinetic_energy_is_sum_of_element_energies(robot, rng, random_shapes):
    """qdot^T M qdot / 2 equals the element sum computed from finite-differenced motion."""
    m = AmoebotModel(robot, parts=("left_fin", "right_fin", "floats"))
    r = random_shapes(1)[0]
    qd = rng.normal(size=6) * np.array([0.1, 0.1, 0.5, 1.0, 1.0, 0.02])
    h = 1e-6
    el0 = m.elements(r)
    elh = m.elements(r + h * qd[3:])
    vx, vy, om = qd[:3]
    w = (elh.pos - el0.pos) / h + np.stack([vx - om * el0.pos[:, 1], vy + om * el0.pos[:, 0]], -1)
    t = np.stack([np.cos(el0.psi), np.sin(el0.psi)], -1)
    n = np.stack([-t[:, 1], t[:, 0]], -1)
    vt, vn = np.sum(t * w, -1), np.sum(n * w, -1)
    ke = 0.5 * np.sum(el0.ell * (m.rho[0] * vt**2 + m.rho[1] * vn**2))
    assert qd @ m.mass_matrix(r) @ qd / 2 == pytest.approx(ke, rel=1e-5)


def test_drag_opposes_motion_and_is_odd(robot, rng, random_shapes):
    m = AmoebotModel(robot)
    r = random_shapes(30)
    qd = rng.normal(size=(30, 6))
    f = m.drag_force(r, qd)
    assert (np.sum(f * qd, -1) > 0).all()  # dissipates power for any motion
    np.testing.assert_allclose(m.drag_force(r, -qd), -f)  # v|v| keeps the sign


def test_motility_map_needs_linear_coefficients(robot):
    with pytest.raises(ValueError, match="linear"):
        AmoebotModel(robot).motility_map(robot.denormalise([0.5, 0.5, 0.5]))


def test_motility_map_cancels_body_drag(robot, rng, random_shapes):
    m = AmoebotModel(robot, robot.coeffs("linear"))
    r = random_shapes(10)
    rd = rng.normal(size=(10, 3))
    xi = np.einsum("nij,nj->ni", m.motility_map(r), rd)
    f = m.drag_force(r, np.concatenate([xi, rd], -1))
    np.testing.assert_allclose(f[:, :3], 0.0, atol=1e-12)
    G = m.drag_metric(r)
    power = np.sum(f * np.concatenate([xi, rd], -1), -1)
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", rd, G, rd), power, rtol=1e-10)


def test_infeasible_shape_raises(robot):
    with pytest.raises(InfeasibleShapeError, match=r"D = 0\.4 m"):
        AmoebotModel(robot).mass_matrix(np.array([1.0, 1.0, 0.4]))


@pytest.mark.parametrize("quantity", ["mass", "motility"])
def test_converges_with_element_count(robot, quantity):
    r = np.array([[0.9, 1.4, 0.19], [1.5, 0.6, 0.23]])

    def value(n):
        coeffs = robot.coeffs("mass_quadratic" if quantity == "mass" else "linear")
        m = AmoebotModel(robot, coeffs, n_fin=n, n_float=n)
        return m.mass_matrix(r) if quantity == "mass" else m.motility_map(r)

    ref = value(1024)
    errs = [np.abs(value(n) - ref).max() / np.abs(ref).max() for n in (16, 64, 256)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[-1] < 1e-3
    assert errs[0] / errs[-1] > 50  # better than first order (16x per 16x elements)
