"""Fourier gait curves and SE(2) maths: dimension-agnostic, exact exponential, loop closure."""

import numpy as np
import pytest
from scipy.linalg import expm

from amoebot.shared.gaits import fourier, se2

rng = np.random.default_rng(7)


def _random_coeffs(m, order=4, scale=0.2):
    c = rng.normal(0, scale, (m, fourier.n_coeffs(order)))
    c[:, 0] = 0.5
    return c


@pytest.mark.parametrize("m", [2, 3, 4])
def test_derivative_matches_finite_difference(m):
    c = _random_coeffs(m)
    tau = np.linspace(0, 2 * np.pi, 50)
    h = 1e-6
    fd = (fourier.evaluate(c, tau + h) - fourier.evaluate(c, tau - h)) / (2 * h)
    assert fourier.evaluate(c, tau).shape == (50, m)
    np.testing.assert_allclose(fourier.evaluate(c, tau, 1), fd, atol=1e-7)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_curve_closes_and_fit_round_trips(m):
    c = _random_coeffs(m)
    ends = fourier.evaluate(c, np.array([0.0, 2 * np.pi]))
    np.testing.assert_allclose(ends[0], ends[1], atol=1e-12)          # loop closure
    samples = fourier.evaluate(c, 2 * np.pi * np.arange(64) / 64)
    np.testing.assert_allclose(fourier.fit(samples, 4), c, atol=1e-12)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_time_reversal_runs_the_same_points_backwards(m):
    c = _random_coeffs(m)
    tau = np.linspace(0, 2 * np.pi, 33)
    np.testing.assert_allclose(fourier.evaluate(fourier.time_reversed(c), tau),
                               fourier.evaluate(c, -tau), atol=1e-12)


def test_mirror_and_phase_shift():
    c = _random_coeffs(3)
    tau = np.linspace(0, 2 * np.pi, 17)
    np.testing.assert_allclose(fourier.evaluate(fourier.mirrored(c, (1, 0, 2)), tau),
                               fourier.evaluate(c, tau)[:, [1, 0, 2]])
    np.testing.assert_allclose(fourier.evaluate(fourier.phase_shifted(c, 0.7), tau),
                               fourier.evaluate(c, tau + 0.7), atol=1e-12)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_equal_arclength_points(m):
    c = _random_coeffs(m, scale=0.1)
    pts, s_hat, total = fourier.equal_arclength_points(c, 1000)
    closed = np.concatenate([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=-1)
    assert seg.sum() == pytest.approx(total, rel=1e-3)
    assert np.std(seg) / np.mean(seg) < 0.01
    np.testing.assert_allclose(s_hat, total * np.arange(1000) / 1000)


def test_circle_arclength_is_exact():
    c = np.zeros((2, 9))
    c[0, 1] = c[1, 2] = 0.3
    _, s = fourier.arclength(c, 256)
    assert s[-1] == pytest.approx(2 * np.pi * 0.3, rel=1e-12)


def test_pacing_is_clipped_exactly_like_the_control_loop():
    c = np.zeros(9)
    c[0], c[1] = 0.6, 1.0                       # 0.6 + cos: spans -0.4 .. 1.6
    s = np.linspace(0, 2.0, 1001)
    v = fourier.pacing(c, s, 2.0)
    raw = 0.6 + np.cos(2 * np.pi * s / 2.0)
    np.testing.assert_array_equal(v, np.clip(raw, 0.2, 1.0))
    assert v.min() == 0.2 and v.max() == 1.0


def _hat(xi):
    vx, vy, w = xi
    return np.array([[0, -w, vx], [w, 0, vy], [0, 0, 0.0]])


def _mat(g):
    c, s = np.cos(g[2]), np.sin(g[2])
    return np.array([[c, -s, g[0]], [s, c, g[1]], [0, 0, 1.0]])


@pytest.mark.parametrize("xi", [(0.3, -0.2, 1.1), (0.1, 0.05, 1e-9), (0.0, 0.0, 0.0),
                                (-0.4, 0.3, -2.5), (0.2, 0.1, 3e-5)])
def test_exp_matches_matrix_exponential(xi):
    np.testing.assert_allclose(_mat(se2.exp(np.array(xi))), expm(_hat(xi)), atol=1e-12)


def test_log_inverts_exp_and_compose_matches_matrices():
    xi = rng.normal(0, 0.8, (20, 3))
    np.testing.assert_allclose(se2.log(se2.exp(xi)), xi, atol=1e-10)
    g1, g2 = se2.exp(xi[:10]), se2.exp(xi[10:])
    for a, b, ab in zip(g1, g2, se2.compose(g1, g2), strict=True):
        np.testing.assert_allclose(_mat(ab), _mat(a) @ _mat(b), atol=1e-12)
    np.testing.assert_allclose(se2.compose(g1, se2.inverse(g1)), 0 * g1, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 7, 64, 100])
def test_product_is_the_ordered_product(n):
    gs = se2.exp(rng.normal(0, 0.5, (n, 3)))
    M = np.eye(3)
    for g in gs:
        M = M @ _mat(g)
    np.testing.assert_allclose(_mat(se2.product(gs)), M, atol=1e-12)


def test_constant_twist_integrates_exactly():
    xi = np.array([0.2, -0.1, 1.3])
    steps = se2.exp(np.tile(xi / 50, (50, 1)))
    np.testing.assert_allclose(se2.product(steps), se2.exp(xi), atol=1e-12)


def test_reciprocal_loop_has_no_net_motion():
    """Going out and back along the same path (zero enclosed area) closes exactly."""
    xi = rng.normal(0, 0.3, (40, 3))
    out_and_back = np.concatenate([se2.exp(xi), se2.exp(-xi[::-1])])
    np.testing.assert_allclose(se2.product(out_and_back), 0.0, atol=1e-12)
