"""Tape-fin geometry (thesis 4.49–4.56): constraints, derivatives, arclength, endpoints."""

import numpy as np
import pytest

from amoebot.shared.errors import InfeasibleShapeError
from amoebot.shared.geometry import fin_points, solve_fin

C, d = 0.3048, 0.0127


def _sample(rng, n=2000):
    return rng.uniform(0.3, 2.4, n), rng.uniform(0.12, 0.27, n)


def test_constraint_equations_hold(rng):
    a, D = _sample(rng)
    s = solve_fin(a, D, C, d)
    assert s.feasible.all()
    L1, L2, L3, b = s.L1, s.L2, s.L3, s.b
    h1, h3 = np.hypot(L1, d), np.hypot(L3, d)
    ac, bc = a - np.arctan2(d, L1), b - np.arctan2(d, L3)
    assert np.abs(L1 + L2 + L3 - C).max() < 1e-12  # (4.53)
    assert np.abs(L2 - d * (a + b)).max() < 1e-12  # (4.54)
    assert np.abs(h1 * np.cos(ac) + h3 * np.cos(bc) - D).max() < 1e-12  # (4.55)
    assert np.abs(h1 * np.sin(ac) - h3 * np.sin(bc)).max() < 1e-12  # (4.56)
    assert (L1 >= 0).all() and (L2 >= 0).all() and (L3 >= 0).all()


def test_derivatives_match_central_differences(rng):
    a, D = _sample(rng, 300)
    s = solve_fin(a, D, C, d)
    h = 1e-6
    for name in ("L1", "L2", "L3", "b"):
        fa = (getattr(solve_fin(a + h, D, C, d), name) - getattr(solve_fin(a - h, D, C, d), name))
        fD = (getattr(solve_fin(a, D + h, C, d), name) - getattr(solve_fin(a, D - h, C, d), name))
        np.testing.assert_allclose(getattr(s, f"d{name}_da"), fa / (2 * h), atol=1e-7)
        np.testing.assert_allclose(getattr(s, f"d{name}_dD"), fD / (2 * h), atol=1e-7)


def test_point_derivatives_match_central_differences(rng):
    a, D = _sample(rng, 200)
    s_arc = np.linspace(0.001, C - 0.001, 37)
    pts = fin_points(solve_fin(a, D, C, d), s_arc, C, d)
    h = 1e-6
    for q, (da, dD) in enumerate(((h, 0.0), (0.0, h))):
        up = fin_points(solve_fin(a + da, D + dD, C, d), s_arc, C, d)
        dn = fin_points(solve_fin(a - da, D - dD, C, d), s_arc, C, d)
        fd_pos = (up.pos - dn.pos) / (2 * h)
        fd_phi = (up.phi - dn.phi) / (2 * h)
        an_pos = pts.dpos_da if q == 0 else pts.dpos_dD
        an_phi = pts.dphi_da if q == 0 else pts.dphi_dD
        # points right at a segment joint have one-sided derivatives; skip those few
        ok = np.abs(fd_phi - an_phi) < 1e-3
        assert ok.mean() > 0.97
        np.testing.assert_allclose(an_pos[ok], fd_pos[ok], atol=1e-6)


def test_arclength_equals_tape_length_and_endpoints(rng):
    a, D = _sample(rng, 50)
    s = solve_fin(a, D, C, d)
    pts = fin_points(s, np.linspace(0, C, 20001), C, d).pos
    seg = np.diff(pts, axis=-2)
    length = np.hypot(seg[..., 0], seg[..., 1]).sum(-1)
    np.testing.assert_allclose(length, C, rtol=1e-6)
    np.testing.assert_allclose(pts[:, 0], 0.0, atol=1e-15)  # front connection
    np.testing.assert_allclose(pts[:, -1, 0], D, atol=1e-12)  # rear connection at (D, 0)
    np.testing.assert_allclose(pts[:, -1, 1], 0.0, atol=1e-12)
    # the tangent is continuous: no kink at the straight/arc joints
    tang = seg / np.linalg.norm(seg, axis=-1, keepdims=True)
    cosang = np.sum(tang[:, 1:] * tang[:, :-1], -1)
    assert cosang.min() > 0.999


def test_infeasible_points_are_masked_never_nan():
    a = np.array([1.0, 1.0, np.nan, -0.2, 1.0])
    D = np.array([0.2, 0.5, 0.2, 0.2, np.inf])
    s = solve_fin(a, D, C, d)
    assert s.feasible.tolist() == [True, False, False, False, False]
    for name in ("L1", "L2", "L3", "b", "dL1_da", "db_dD"):
        assert np.isfinite(getattr(s, name)).all()
        assert (getattr(s, name)[~s.feasible] == 0).all()


def test_scalar_check_raises_clear_error():
    with pytest.raises(InfeasibleShapeError, match=r"a = 1 rad, D = 0.5 m"):
        solve_fin(1.0, 0.5, C, d, check=True)


def test_vectorised_shape_is_preserved(rng):
    a = rng.uniform(0.5, 2.0, (4, 5))
    s = solve_fin(a, 0.2, C, d)
    assert s.L1.shape == (4, 5) and s.feasible.shape == (4, 5)


def test_second_directional_derivatives_match_finite_differences(rng):
    n = 200
    a, D = _sample(rng, n)
    ua, uD = rng.normal(size=n), rng.normal(size=n) * 0.05
    s_arc = (np.arange(40) + 0.5) * C / 40
    pts = fin_points(solve_fin(a, D, C, d), s_arc, C, d, (ua, uD))
    h = 1e-4
    up = fin_points(solve_fin(a + h * ua, D + h * uD, C, d), s_arc, C, d)
    dn = fin_points(solve_fin(a - h * ua, D - h * uD, C, d), s_arc, C, d)
    fd_pos = (up.pos - 2 * pts.pos + dn.pos) / h**2
    fd_phi = (up.phi - 2 * pts.phi + dn.phi) / h**2
    ok = np.abs(fd_phi - pts.phi2) < 1e-2  # not straddling a straight/arc joint
    assert ok.mean() > 0.97
    scale = np.abs(pts.pos2).max()
    np.testing.assert_allclose(pts.pos2[ok], fd_pos[ok], atol=1e-5 * scale)
