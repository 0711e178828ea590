"""The joint Gauss-Newton of the coefficients with the lag and the mount's ring (nuisance.py),
on a synthetic regressor whose time shift is exact: it must come back to the true lag, ring
and coefficients from a start that is off in all of them."""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.shared.robot import COEFF_NAMES
from amoebot.sysid_rig.fit import lowpass
from amoebot.sysid_rig.mount import Mount
from amoebot.sysid_rig.nuisance import Nuisance, Sampling, initial_ring, refine
from amoebot.sysid_rig.solve import MODEL_FREE, Problem

FS = 1000.0
T = np.arange(0.0, 3.0, 1.0 / FS)
RHO = np.array([1.0, 4.0, 0.0, 0.0, 0.0, 170.0])  # the thesis' magnitudes
TRUE_RING = Mount(15.0, 0.05, 0.2)
TRUE_LAG = 0.5e-3


def regressor_at(lag: float, t0: float = 0.6, dur: float = 0.8) -> np.ndarray:
    """(n, 2, 6) smooth columns of one stroke, at the times T - lag (an exact shift)."""
    tau = np.clip((T - lag - t0) / dur, 0.0, 1.0)
    u = tau - np.sin(2 * np.pi * tau) / (2 * np.pi)
    v = (1 - np.cos(2 * np.pi * tau)) / dur
    w = 2 * np.pi * np.sin(2 * np.pi * tau) / dur**2 * ((tau > 0) & (tau < 1))
    c, s = np.cos(u), np.sin(u)
    q = 0.01 * v * np.abs(v)
    row0 = [0.1 * w * c, 0.05 * w * s, v * c, v * s, q * c, 0.3 * q * s]
    row1 = [0.1 * w * s, 0.1 * w * c, v * s, v * c, q * s, q * c]
    return np.stack([np.stack(row0, -1), np.stack(row1, -1)], 1)


def observe(ring: Mount, lag: float, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    F = regressor_at(lag) @ RHO
    return ring.filter(F, FS) + noise * np.random.default_rng(seed).standard_normal(F.shape)


def smooth(x: np.ndarray) -> np.ndarray:
    return lowpass(x, 20.0, FS, 4)


ROWS = np.arange(100, len(T) - 100, 5)
SM = Sampling(smooth, ROWS, FS, detrend=False)
PROB = Problem(MODEL_FREE["mass_quadratic"], np.zeros(6))


@pytest.mark.parametrize("ref_off", [0.0, 0.1e-3])
def test_gauss_newton_recovers_lag_ring_and_coefficients(ref_off):
    """Two trials of the same stroke with different amplitudes; the regressor is given at a
    reference lag (exact, or 0.1 ms off) and the start is off in every nuisance parameter."""
    lag_ref = TRUE_LAG + ref_off
    Rs = [regressor_at(lag_ref), 0.6 * regressor_at(lag_ref)]
    Os = [observe(TRUE_RING, TRUE_LAG), 0.6 * observe(TRUE_RING, TRUE_LAG)]
    start = Nuisance(lag_ref + 0.3e-3, Mount(15.6, 0.07, 0.0), fit_lag=True)
    lin = refine(start, Rs, Os, SM, lag_ref, PROB)
    th = lin.theta
    # exact from the true reference; first order in the lag away from it (~1e-5 here)
    tol = 1e-7 if ref_off == 0 else 2e-4
    assert th.lag_s == pytest.approx(TRUE_LAG, abs=1e-9 if ref_off == 0 else 1e-7)
    assert th.ring.f0_hz == pytest.approx(15.0, rel=tol)
    assert th.ring.zeta == pytest.approx(0.05, rel=tol)
    assert th.ring.gain == pytest.approx(0.2, rel=tol)
    for i in (0, 1, 5):
        assert lin.rho[i] == pytest.approx(RHO[i], rel=tol), COEFF_NAMES[i]
    assert lin.iterations < 12  # converged, not stopped
    assert lin.names == ("lag_s", "gain", "f0_hz", "zeta")


def test_held_lag_and_no_ring_leave_nothing_to_refine():
    Rs = [regressor_at(TRUE_LAG)]
    Os = [observe(Mount(15.0, 0.05, 0.0), TRUE_LAG)]
    lin = refine(Nuisance(TRUE_LAG, None, fit_lag=False), Rs, Os, SM, TRUE_LAG, PROB)
    assert lin.names == () and lin.iterations == 0
    assert lin.rho[[0, 1, 5]] == pytest.approx(RHO[[0, 1, 5]], rel=1e-6)


def test_ring_too_weak_to_identify_keeps_its_frequency():
    """Without a ring in the data the gain goes to 0 and f0, zeta drop out of the step
    (they would be unidentifiable columns of zeros), instead of wandering."""
    Rs = [regressor_at(TRUE_LAG)]
    Os = [observe(Mount(15.0, 0.05, 0.0), TRUE_LAG, noise=1e-3)]
    lin = refine(Nuisance(TRUE_LAG, Mount(12.0, 0.05, 0.0)), Rs, Os, SM, TRUE_LAG, PROB)
    assert lin.theta.ring.gain < 0.02
    assert lin.theta.ring.f0_hz == 12.0
    assert lin.names == ("lag_s", "gain")
    assert np.isfinite(lin.rho).all()


def test_detrend_removes_each_trials_drift_and_nothing_else():
    """A force offset and slope (a gauge drifting since its tare) added to each trial,
    different per trial and channel: with the detrend the fit is as if they were not
    there; without it the coefficients move."""
    Rs = [regressor_at(TRUE_LAG), 0.6 * regressor_at(TRUE_LAG)]
    clean = [observe(Mount(15.0, 0.05, 0.0), TRUE_LAG), 0.6 * observe(Mount(15.0, 0.05, 0.0),
                                                                       TRUE_LAG)]
    ramps = [np.outer(np.ones_like(T), [0.02, -0.01]) + np.outer(T, [0.01, 0.004]),
             np.outer(np.ones_like(T), [-0.03, 0.02]) + np.outer(T, [-0.006, 0.01])]
    drifted = [o + r for o, r in zip(clean, ramps, strict=True)]
    start = Nuisance(TRUE_LAG, None, fit_lag=False)
    on = Sampling(smooth, ROWS, FS, detrend=True)
    ref = refine(start, Rs, clean, on, TRUE_LAG, PROB).rho
    assert refine(start, Rs, drifted, on, TRUE_LAG, PROB).rho == pytest.approx(ref, rel=1e-9,
                                                                             abs=1e-7)
    assert ref[[0, 1, 5]] == pytest.approx(RHO[[0, 1, 5]], rel=2e-3)  # a slope-like part
    off = refine(start, Rs, drifted, SM, TRUE_LAG, PROB).rho           # of R is lost, no more
    assert abs(off[0] / RHO[0] - 1) > 10 * abs(ref[0] / RHO[0] - 1)


def test_initial_ring_is_found_in_the_residual_of_a_ringless_fit():
    """No still-phase estimate: the grid over (f0, zeta) finds the ring the data hold to its
    2 % frequency step, with a gain close to the truth; data without a ring give none that
    matters (below the 1 % residual it must remove, or with a negligible gain)."""
    Rs = [regressor_at(TRUE_LAG), 0.6 * regressor_at(TRUE_LAG)]
    Os = [observe(TRUE_RING, TRUE_LAG), 0.6 * observe(TRUE_RING, TRUE_LAG)]
    ring = initial_ring(None, Rs, Os, SM, TRUE_LAG, PROB)
    assert ring.f0_hz == pytest.approx(15.0, rel=0.02)
    assert ring.gain == pytest.approx(0.2, rel=0.3)
    plain = [observe(Mount(15.0, 0.05, 0.0), TRUE_LAG, noise=1e-3, seed=s) for s in (1, 2)]
    none = initial_ring(None, Rs, plain, SM, TRUE_LAG, PROB)
    assert none is None or none.gain < 0.02
    # a still-phase estimate that is right is kept (its score beats the grid's neighbours)
    kept = initial_ring(Mount(15.0, 0.05, 0.0, 0.9), Rs, Os, SM, TRUE_LAG, PROB)
    assert (kept.f0_hz, kept.zeta, kept.fit_r2) == (15.0, 0.05, 0.9)
