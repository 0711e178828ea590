"""The done-criterion of the rig: a simulated session of the thesis' primitive gives back the
true coefficients (thesis values and another set) within 2 % without noise and within 10 %
with realistic noise, drift, servo lag and the mount's ring; the bootstrap covers the truth.

For a coefficient whose true value is zero (the thesis' rho_q_x) "within x %" means its
fitted force is at most x % of the measured force (RMS): there is no relative error of 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.shared.robot import COEFF_NAMES
from amoebot.sysid_rig.fit import FitOptions, fit_session
from amoebot.sysid_rig.session import read_session
from amoebot.sysid_rig.solve import FitError


def _check(res, true, tol):
    est = res.coeffs.as_array()
    tru = true.as_array()
    R = np.concatenate([r.reshape(-1, 6) for r in res.R])
    O = np.concatenate([o.reshape(-1) for o in res.O])
    o_rms = np.sqrt(np.mean(O**2))
    report = {}
    for n in res.free:
        i = COEFF_NAMES.index(n)
        if tru[i] > 0:
            err = abs(est[i] / tru[i] - 1)
        else:
            err = abs(est[i]) * np.sqrt(np.mean(R[:, i] ** 2)) / o_rms
        report[n] = err
    bad = {n: round(e, 4) for n, e in report.items() if e > tol}
    assert not bad, f"outside {tol:.0%}: {bad} (estimate {est}, truth {tru})"
    return report


@pytest.mark.parametrize("which", ["thesis", "other"])
def test_noiseless_recovery_within_2_percent(robot, sessions, which, other_coeffs):
    true = robot.coeffs() if which == "thesis" else other_coeffs
    res = fit_session(read_session(sessions(f"{which}_clean")), robot, FitOptions(bootstrap=50))
    _check(res, true, 0.02)
    assert res.quality["validation"]["r2"]["thrust"] > 0.999
    assert res.quality["validation"]["r2"]["lateral"] > 0.999
    assert abs(res.quality["lag_s"] - 0.0005) < 2e-4  # the simulated 0.5 ms receive latency


def _covers(res, true):
    tru = true.as_array()
    for n in res.free:
        i = COEFF_NAMES.index(n)
        lo, hi = res.ci95[i]
        assert lo <= tru[i] <= hi or (tru[i] == 0 and lo == 0), (n, lo, hi, tru[i])
        assert hi > lo or tru[i] == 0


@pytest.mark.parametrize("which", ["thesis", "other"])
def test_noisy_recovery_within_10_percent_and_covered(robot, sessions, which, other_coeffs):
    """Noise, bias, drift, the servo's lag and the mount's ring (15 Hz, zeta 0.05, a fifth of
    the force): every coefficient within 10 % (rho_m_x, which the sweep barely excites, is
    the one near it; the others are within 0.3 %), and the bootstrap interval covers the
    truth because each replicate re-estimates the lag and the ring with the coefficients."""
    true = robot.coeffs() if which == "thesis" else other_coeffs
    res = fit_session(read_session(sessions(f"{which}_noisy")), robot, FitOptions())
    errs = _check(res, true, 0.10)
    assert all(e <= 0.01 for n, e in errs.items() if n != "rho_m_x"), errs
    _covers(res, true)
    q = res.quality
    # the reported interval holds both of its parts, and the jackknife part is symmetric
    # about the estimate (unless clipped at zero)
    for n in res.free:
        i = COEFF_NAMES.index(n)
        (blo, bhi), (jlo, jhi) = q["intervals"]["bootstrap"][n], q["intervals"]["jackknife_t"][n]
        assert res.ci95[i, 0] == min(blo, jlo) and res.ci95[i, 1] == max(bhi, jhi)
        v = res.coeffs.as_array()[i]
        if jlo > 0:
            assert v - jlo == pytest.approx(jhi - v, rel=1e-9)
    # the 0.5 ms receive latency (the measured shape already lags the command) and the ring
    assert abs(q["lag_s"] - 0.0005) < 1.5e-4
    ring = q["mount"]["resonance"]
    assert ring["f0_hz"] == pytest.approx(15.0, rel=0.005)
    assert ring["zeta"] == pytest.approx(0.05, rel=0.1)
    assert ring["gain"] == pytest.approx(0.2, rel=0.1)
    lag = q["nuisance"]["lag_s"]
    assert lag["ci95"][0] < lag["value"] < lag["ci95"][1] and 0 < lag["std"] < 2e-4
    assert q["validation"]["r2"]["thrust"] > 0.98


def test_bootstrap_interval_covers_the_truth_without_ring(robot, sessions):
    """Noise, drift and tare only: the ring search finds nothing and the interval still
    covers."""
    res = fit_session(read_session(sessions("thesis_noise_only")), robot, FitOptions())
    _check(res, robot.coeffs(), 0.10)
    _covers(res, robot.coeffs())


def test_fixed_nuisance_interval_is_too_narrow(robot, sessions):
    """Why the replicates re-estimate the lag and ring: holding them at the estimate (the
    bootstrap of rho alone) gives a narrower interval for rho_m_y than the one that
    carries their uncertainty (benchmarks/rig_coverage.py measures what that does to the
    coverage)."""
    s = read_session(sessions("thesis_noisy"))
    full = fit_session(s, robot, FitOptions(bootstrap=200))
    held = fit_session(s, robot, FitOptions(bootstrap=200, bootstrap_nuisance=False))
    assert held.coeffs.as_array() == pytest.approx(full.coeffs.as_array(), rel=1e-12)
    i = COEFF_NAMES.index("rho_m_y")
    # same replicates (same seed): without the nuisance columns the ratio would be exactly 1;
    # 1.11 in this session, 1.23 on average over 48 (benchmarks/rig_coverage.py)
    assert full.std[i] > 1.05 * held.std[i], (full.std[i], held.std[i])
    assert "std" in full.quality["nuisance"]["f0_hz"]
    assert "std" not in held.quality["nuisance"]["f0_hz"]


def test_commanded_shape_finds_the_servo_lag(robot, sessions):
    res = fit_session(read_session(sessions("thesis_noisy")), robot,
                      FitOptions(use_commanded=True, bootstrap=0, mount="cutoff"))
    assert abs(res.quality["lag_s"] - 0.0205) < 1e-3  # 20 ms servo lag + 0.5 ms latency


def test_linear_model_fits_the_linear_drag(robot, sessions):
    """The linear-drag (low-Re) model on the same data: the lateral drag dominates."""
    res = fit_session(read_session(sessions("thesis_clean")), robot,
                      FitOptions(model="linear", bootstrap=0))
    assert res.free == ("rho_l_x", "rho_l_y")
    assert res.coeffs.rho_l_y > 5 * res.coeffs.rho_l_x
    assert res.coeffs.rho_m_y == 0 and res.coeffs.rho_q_y == 0


def test_constraint_is_honoured(robot, sessions):
    opts = FitOptions(constraints=("4*m_x >= m_y",), bootstrap=20)
    res = fit_session(read_session(sessions("thesis_clean")), robot, opts)
    c = res.coeffs
    assert 4 * c.rho_m_x >= c.rho_m_y - 1e-9
    assert all(4 * b[0] >= b[1] - 1e-6 for b in res.boot)


def test_a_first_order_servo_needs_its_model_when_fitting_the_command(robot, sessions):
    """The fin follows its command 10 ms late through a 30 ms first-order lag (a servo, not
    a delay). Fitted on the measured shape the coefficients come back; on the commanded
    shape with a delay only they are biased by several percent (the lag search cannot
    turn a lag filter into a delay); with the servo's time constant given they come back."""
    s = read_session(sessions("thesis_servo_first_order"))
    true = robot.coeffs()
    common = dict(bootstrap=0, mount="off")
    _check(fit_session(s, robot, FitOptions(**common)), true, 0.02)
    delay_only = fit_session(s, robot, FitOptions(use_commanded=True, **common))
    est, tru = delay_only.coeffs.as_array(), true.as_array()
    i = COEFF_NAMES.index("rho_m_y")
    assert abs(est[i] / tru[i] - 1) > 0.02  # measured: -4.3 %
    modelled = fit_session(s, robot, FitOptions(use_commanded=True, servo_tau_s=0.03,
                                                **common))
    _check(modelled, true, 0.02)
    assert abs(modelled.quality["lag_s"] - 0.0105) < 2e-4  # the 10 ms delay + 0.5 ms latency
    estimated = fit_session(s, robot, FitOptions(use_commanded=True, servo_tau_s=None,
                                                 **common))
    assert estimated.quality["servo_tau_s"] == pytest.approx(0.03, abs=5e-4)
    assert abs(estimated.quality["lag_s"] - 0.0105) < 5e-4
    _check(estimated, true, 0.02)


def test_servo_time_constant_estimated_with_noise_and_ring(robot, sessions):
    """The same servo with the realistic sensor, fitted on the commanded shape only (as a
    session recorded through the robot link is): the time constant, the delay, the ring
    and the coefficients all come back."""
    res = fit_session(read_session(sessions("thesis_servo_realistic")), robot,
                      FitOptions(use_commanded=True, servo_tau_s=None, bootstrap=50))
    q = res.quality
    assert q["servo_tau_s"] == pytest.approx(0.03, abs=2e-3)
    assert abs(q["lag_s"] - 0.0105) < 2e-3
    assert q["mount"]["resonance"]["f0_hz"] == pytest.approx(15.0, rel=0.01)
    errs = _check(res, robot.coeffs(), 0.10)
    assert all(e <= 0.01 for n, e in errs.items() if n != "rho_m_x"), errs


def test_servo_time_constant_is_for_the_commanded_shape(robot, sessions):
    with pytest.raises(FitError, match="commanded shape"):
        fit_session(read_session(sessions("thesis_clean")), robot,
                    FitOptions(servo_tau_s=0.03, use_commanded=False, bootstrap=0))
    with pytest.raises(FitError, match=r"0\.\.1 s"):
        fit_session(read_session(sessions("thesis_clean")), robot,
                    FitOptions(servo_tau_s=float("nan"), use_commanded=True, bootstrap=0))


def test_a_ring_the_still_phase_hides_is_found_in_the_residual(robot, sessions):
    """With a slow servo the fin is still moving (exponentially) while the ring decays, so
    the still-phase fit finds nothing; the ring is then found in the residual of a fit
    without it (without it rho_m_x came back +89 %)."""
    res = fit_session(read_session(sessions("thesis_servo_realistic")), robot, FitOptions())
    mount = res.quality["mount"]
    assert mount["still_phase_fit"] is None
    assert mount["resonance"]["f0_hz"] == pytest.approx(15.0, rel=0.01)
    assert mount["resonance"]["gain"] == pytest.approx(0.2, rel=0.1)
    errs = _check(res, robot.coeffs(), 0.10)
    assert all(e <= 0.01 for n, e in errs.items() if n != "rho_m_x"), errs
    _covers(res, robot.coeffs())


def test_flat_forces_are_an_error_not_zero_coefficients(tmp_path, robot, thesis_prim):
    """A load cell that reads nothing (unplugged, or the wrong channels) must not come
    back as a fit with every coefficient at its bound 0."""
    from amoebot.shared.robot import Coefficients
    from amoebot.sysid_rig.record import simulate_session
    from amoebot.sysid_rig.simrig import SensorModel

    out = tmp_path / "flat"
    simulate_session(out, thesis_prim, robot, Coefficients(), SensorModel.preset("noiseless"),
                     trials_per_direction=1, seed=0)
    with pytest.raises(FitError, match=r"flat in every trial.*thrust and lateral"):
        fit_session(read_session(out), robot, FitOptions(bootstrap=0))


def test_a_flipped_channel_is_warned_about(robot, sessions):
    s = read_session(sessions("thesis_clean"))
    s.meta["rig"]["thrust_sign"] = -1  # the cell mounted the other way round, not recorded
    res = fit_session(s, robot, FitOptions(bootstrap=0))
    assert any("thrust force" in w and "signs" in w for w in res.quality["warnings"])
    good = fit_session(read_session(sessions("thesis_clean")), robot, FitOptions(bootstrap=0))
    assert good.quality["warnings"] == []
