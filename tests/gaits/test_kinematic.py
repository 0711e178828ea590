"""Kinematic stage: path-ordered displacement, metric cost, convergence, optimiser."""

import numpy as np
import pytest
from scipy.special import j1

from amoebot.shared.gaits import fourier, kinematic, symmetry
from amoebot.shared.gaits.surrogate import LinearDragSurrogate, model_motility
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import load_robot

ROBOT = load_robot()


def _area_motility(m):
    """ξ_x = r_1 ṙ_2 (so g_x = ∮ r_1 dr_2, the enclosed area); metric G = I."""

    def fn(r):
        A = np.zeros((*r.shape[:-1], 3, m))
        A[..., 0, 1] = r[..., 0]
        G = np.broadcast_to(np.eye(m), (*r.shape[:-1], m, m))
        return A, G

    return fn


def _circle(m, rho, centre=0.5):
    c = np.zeros((m, 9))
    c[:, 0] = centre
    c[0, 1] = rho
    c[1, 2] = rho
    return c


@pytest.mark.parametrize("m", [2, 3, 4])
def test_analytic_area_and_length(m):
    prob = kinematic.KinematicProblem(_area_motility(m), np.zeros(m), np.ones(m), 64)
    g, D = prob.displacement_and_cost(_circle(m, 0.3))
    assert g[0] == pytest.approx(np.pi * 0.09, rel=1e-12)
    assert abs(g[1]) < 1e-15 and abs(g[2]) < 1e-15
    assert D == pytest.approx(2 * np.pi * 0.3, rel=1e-12)
    # batched evaluation over leading dimensions
    gb, _ = prob.displacement_and_cost(np.stack([_circle(m, 0.1), _circle(m, 0.2)]))
    np.testing.assert_allclose(gb[:, 0], np.pi * np.array([0.01, 0.04]), rtol=1e-12)


def _amoebot_curve():
    c = np.zeros((3, 9))
    c[:, 0] = 0.5
    c[0, 1], c[1, 1], c[2, 2] = 0.35, 0.2, -0.35
    c[1, 2], c[0, 4] = 0.15, 0.05
    return c


@pytest.fixture(scope="module")
def exact():
    lin = AmoebotModel(ROBOT, ROBOT.coeffs("linear"))
    return kinematic.KinematicProblem(model_motility(lin), ROBOT.r_min, ROBOT.r_max, 128)


def test_displacement_converges_when_the_step_is_halved(exact):
    c = _amoebot_curve()
    n, rel, g2, D2 = kinematic.converged_steps(exact, c, n0=32)
    assert rel < 1e-3
    g_2n, D_2n = exact.displacement_and_cost(c, 2 * n)  # what it returns is g(2n), D(2n)
    assert np.array_equal(g2, g_2n) and D2 == D_2n
    g_n, _ = exact.displacement_and_cost(c, n)
    g_fine, _ = exact.displacement_and_cost(c, 8 * n)
    assert np.linalg.norm(g_n - g_fine) < 2e-3 * np.linalg.norm(g_fine)


def test_retraced_path_has_no_net_displacement(exact):
    """Scallop theorem: a reciprocal shape change (zero enclosed area) goes nowhere."""
    c = np.zeros((3, 9))
    c[:, 0] = 0.5
    c[:, 1] = (0.4, 0.2, -0.3)            # every coordinate ∝ cos τ: a line out and back
    g, _ = exact.displacement_and_cost(c)
    assert np.abs(g).max() < 1e-12


def test_symmetries_of_the_kinematic_displacement(exact):
    c = _amoebot_curve()
    g, D = exact.displacement_and_cost(c)
    for ops in (("T",), ("M",), ("M", "T")):
        g2, D2 = exact.displacement_and_cost(symmetry.transform_curve(c, ops))
        np.testing.assert_allclose(g2, symmetry.transform_displacement(g, ops), atol=1e-9)
        assert D2 == pytest.approx(D, rel=1e-9)


def test_surrogate_matches_the_model(exact):
    sur = LinearDragSurrogate(ROBOT, n=61)
    rng = np.random.default_rng(4)
    r = ROBOT.denormalise(rng.uniform(0, 1, (300, 3)))
    A1, G1 = sur.motility_and_metric(r)
    A2, G2 = exact.motility(r)
    assert np.abs(A1 - A2).max() < 0.05 * np.abs(A2).max()
    assert np.abs(G1 - G2).max() < 0.02 * np.abs(G2).max()
    fast = kinematic.KinematicProblem(sur.motility_and_metric, ROBOT.r_min, ROBOT.r_max, 128)
    for ops in ((), ("M",)):
        c = symmetry.transform_curve(_amoebot_curve(), ops)
        (g1, D1), (g2, D2) = fast.displacement_and_cost(c), exact.displacement_and_cost(c)
        assert np.linalg.norm(g1 - g2) < 0.01 * np.linalg.norm(g2)
        assert D1 == pytest.approx(D2, rel=5e-3)


def test_optimiser_improves_and_respects_limits_and_constraints():
    prob = kinematic.KinematicProblem(_area_motility(2), np.zeros(2), np.ones(2), 64)
    par = kinematic.full_parametrisation(2, 2)
    start = np.zeros((2, 5))
    start[:, 0] = 0.5
    start[0, 1] = start[1, 2] = 0.1
    obj = kinematic.forward_objective()
    res = kinematic.optimise(prob, obj, [start], par, maxiter=80)
    assert res.success
    assert res.efficiency > 2.0 * (np.pi * 0.01) / (2 * np.pi * 0.1)
    pts = fourier.evaluate(res.coeffs, np.linspace(0, 2 * np.pi, 400))
    assert pts.min() >= 0.0 and pts.max() <= 1.0
    half = kinematic.half_objective(0, res.g[0], "half")
    hres = kinematic.optimise(prob, half, [start], par, maxiter=80)
    assert hres.success
    assert hres.g[0] == pytest.approx(res.g[0] / 2, rel=1e-3)


def test_se2_exponential_is_what_integrates_rotation():
    """Pure rotation-coupled motion: ξ = (ṙ_1, 0, ṙ_2) around a circle closes exactly."""

    def fn(r):
        A = np.zeros((*r.shape[:-1], 3, 2))
        A[..., 0, 0] = 1.0
        A[..., 2, 1] = 1.0
        return A, np.broadcast_to(np.eye(2), (*r.shape[:-1], 2, 2))

    prob = kinematic.KinematicProblem(fn, np.zeros(2), np.ones(2), 256)
    rho = 0.3
    g, _ = prob.displacement_and_cost(_circle(2, rho))
    # θ = ρ sin τ, so y = -ρ ∮ sin(ρ sin τ) sin τ dτ = -2π ρ J1(ρ) and x = 0 exactly.
    exact_y = -2 * np.pi * rho * j1(rho)
    assert abs(g[0]) < 1e-12 and abs(g[2]) < 1e-12
    err256 = abs(g[1] - exact_y)
    assert err256 < 1e-4 * abs(exact_y)
    prob.n_steps = 512                # midpoint + exact exponential: second order
    err512 = abs(prob.displacement_and_cost(_circle(2, rho))[0][1] - exact_y)
    assert 3.5 < err256 / err512 < 4.5
    assert abs(g[1]) > 1e-3           # sideways motion that a commutative sum would miss
