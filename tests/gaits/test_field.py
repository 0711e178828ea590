"""Control fields (4.65-4.70): limits, interpolation, convergence onto the limit cycle."""

import numpy as np
import pytest

from amoebot.shared.gaits import fourier
from amoebot.shared.gaits.field import (
    ControlField,
    compute_field_grid,
    control_velocity,
    grid_axes,
)

rng = np.random.default_rng(3)


def _setup(m):
    """A tilted ellipse-like gait in r̂ with physical limits of mixed units."""
    c = np.zeros((m, 9))
    c[:, 0] = 0.5
    c[0, 1] = 0.3
    c[1, 2] = 0.3
    if m > 2:
        c[2:, 1] = 0.15
        c[2:, 4] = 0.05
    r_min = np.array([0.35, 0.35, 0.15, -1.0][:m])
    r_max = np.array([1.99, 1.99, 0.25, 1.0][:m])
    umax = np.array([2.5, 2.5, 0.0244, 0.7][:m])
    pts, s_hat, total = fourier.equal_arclength_points(c, 256)
    v = fourier.pacing(np.r_[0.7, 0.5, 0, 0, 0, 0, 0, 0, 0], s_hat, total)
    return c, r_min, r_max, umax, pts, v


@pytest.mark.parametrize("m", [2, 3, 4])
def test_no_actuator_exceeds_its_limit_anywhere(m):
    _c, r_min, r_max, umax, pts, v = _setup(m)
    res = 13 if m == 4 else 25
    grid = compute_field_grid(pts, v, r_min, r_max, umax, res)
    assert grid.shape == (res,) * m + (m,)
    util = np.abs(grid) / umax
    assert util.max() <= 1.0 + 1e-12
    # (4.69)-(4.70): the most-utilised actuator runs at exactly the pacing v(ŝ(φ_md))
    np.testing.assert_allclose(util.max(axis=-1).min(), v.min(), rtol=0.05)
    f = ControlField(r_min, r_max, grid)
    r = r_min + rng.uniform(-0.1, 1.1, (5000, m)) * (r_max - r_min)   # also outside the box
    assert (np.abs(f.evaluate(r)) / umax).max() <= 1.0 + 1e-12


@pytest.mark.parametrize("m", [2, 3, 4])
def test_multilinear_interpolation_is_exact_for_linear_fields(m):
    r_min, r_max = np.zeros(m), np.arange(1, m + 1, dtype=float)
    axes = grid_axes(r_min, r_max, 7)
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    Mlin = rng.normal(size=(m, m))
    f = ControlField(r_min, r_max, mesh @ Mlin.T + 1.0)
    r = r_min + rng.uniform(0, 1, (1000, m)) * (r_max - r_min)
    np.testing.assert_allclose(f.evaluate(r), r @ Mlin.T + 1.0, atol=1e-12)
    np.testing.assert_allclose(f.evaluate(mesh), mesh @ Mlin.T + 1.0, atol=1e-12)


def test_zero_gait_nan_and_shape_errors():
    f0 = ControlField(np.zeros(3), np.ones(3), None)
    np.testing.assert_array_equal(f0.evaluate(np.full((4, 2, 3), 0.3)), 0.0)
    _c, r_min, r_max, umax, pts, v = _setup(3)
    f = ControlField(r_min, r_max, compute_field_grid(pts, v, r_min, r_max, umax, 9))
    out = f.evaluate(np.array([[np.nan, 1.0, 0.2], [1.0, 1.0, 0.2]]))
    assert np.all(out[0] == 0.0) and np.all(np.isfinite(out))      # safe state, never NaN
    with pytest.raises(ValueError, match="3 coordinates"):
        f.evaluate(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="at least 2"):
        grid_axes(r_min, r_max, 1)


def test_on_the_gait_the_field_is_tangent_and_outside_it_converges():
    _c, r_min, r_max, umax, pts, v = _setup(3)
    span = r_max - r_min
    C = control_velocity(pts, pts, v, span, umax)
    tang = np.roll(pts, -1, 0) - np.roll(pts, 1, 0)
    Chat = C / span
    cos = np.sum(Chat * tang, -1) / np.linalg.norm(Chat, axis=-1) / np.linalg.norm(tang, axis=-1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)
    off = rng.uniform(0, 1, (500, 3))
    Cd = control_velocity(off, pts, v, span, umax) / span
    nearest = pts[np.argmin(np.linalg.norm(off[:, None] - pts[None], axis=-1), axis=1)]
    far = np.linalg.norm(nearest - off, axis=-1) > 0.05   # near it, circulation dominates
    assert far.sum() > 300
    assert np.all(np.sum(Cd * (nearest - off), -1)[far] > 0)   # toward the gait (4.66)


def _distance_to_curve(r_hat, c):
    dense = fourier.evaluate(c, np.linspace(0, 2 * np.pi, 4000, endpoint=False))
    return np.min(np.linalg.norm(r_hat[:, None, :] - dense[None], axis=-1), axis=1)


@pytest.mark.parametrize("m", [2, 3, 4])
def test_flow_from_random_starts_converges_onto_the_limit_cycle(m):
    c, r_min, r_max, umax, pts, v = _setup(m)
    res = 13 if m == 4 else 25
    f = ControlField(r_min, r_max, compute_field_grid(pts, v, r_min, r_max, umax, res))
    span = r_max - r_min
    # slowest r̂ speed on the gait: one cycle takes at most Ŝ / min|C/span| seconds
    S = fourier.arclength(c)[1][-1]
    Con = control_velocity(pts, pts, v, span, umax) / span
    T_cycle = S / np.linalg.norm(Con, axis=-1).min()
    r = r_min + rng.uniform(0.02, 0.98, (40, m)) * span
    dt = T_cycle / 800
    d0 = _distance_to_curve((r - r_min) / span, c)
    for k in range(3 * 800):                            # three cycles, midpoint (RK2) steps
        r = r + dt * f.evaluate(r + 0.5 * dt * f.evaluate(r))
        if k == 800:
            d1 = _distance_to_curve((r - r_min) / span, c)
    d3 = _distance_to_curve((r - r_min) / span, c)
    assert d0.max() > 0.1
    assert np.median(d1) < 0.02                         # most are on it within one cycle
    assert d3.max() < 0.02                              # all within three cycles
    # and they keep circulating along it (not stuck at a fixed point)
    assert np.linalg.norm(f.evaluate(r) / span, axis=-1).min() > 0.5 * np.linalg.norm(
        Con, axis=-1).min()
