"""Dynamic stage: speed law (4.69), phase-domain simulator vs simulate_free, symmetry."""

import numpy as np
import pytest

from amoebot.shared.dynamics import ShapeTrajectory, simulate_free
from amoebot.shared.gaits import dynamic, fourier, se2, symmetry, timing
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import load_robot

ROBOT = load_robot()
SPAN = ROBOT.r_max - ROBOT.r_min


def _steer_curve():
    """An asymmetric (one-fin-dominant) gait: its mirror image is a different gait."""
    c = np.zeros((3, 9))
    c[:, 0] = 0.5
    c[0, 1], c[1, 1], c[2, 2] = 0.35, 0.1, -0.35
    c[0, 4] = 0.05
    return c


PACING = np.array([0.8, 0.3, 0.2, 0, 0, 0, 0, 0, 0])


@pytest.fixture(scope="module")
def model():
    return AmoebotModel(ROBOT)


def test_speed_law_saturates_the_most_utilised_actuator_times_pacing():
    c = _steer_curve()
    t, r, rdot = timing.sample_cycle(c, PACING, ROBOT.r_min, ROBOT.r_max,
                                     ROBOT.shape_speed_max, dt=0.005)
    util = np.max(np.abs(rdot) / ROBOT.shape_speed_max, axis=-1)
    assert util.max() <= 1.0 + 1e-6
    # utilisation equals the (clipped) pacing at the current arclength
    r_hat = (r - ROBOT.r_min) / SPAN
    _, s_d = fourier.arclength(c, 4096)
    tau_d = np.linspace(0, 2 * np.pi, 4097)
    dense = fourier.evaluate(c, tau_d)
    j = np.argmin(np.linalg.norm(r_hat[::25, None] - dense[None], axis=-1), axis=1)
    v = fourier.pacing(PACING, s_d[j], s_d[-1])
    np.testing.assert_allclose(util[::25], v, atol=0.01)
    # shape samples close the loop and the period is the integral of γ/v (Simpson check)
    T = float(timing.period(c, PACING, SPAN, ROBOT.shape_speed_max))
    assert t[-1] < T <= t[-1] + 0.005 + 1e-9
    ph = timing.paced_phase(c, PACING, SPAN, ROBOT.shape_speed_max, 8192)
    assert ph["t"][-1] == pytest.approx(T, rel=1e-5)


def test_phase_simulator_agrees_with_simulate_free(model):
    c = _steer_curve()
    sim = dynamic.PhaseSimulator(model, c, ROBOT.r_min, ROBOT.r_max, ROBOT.shape_speed_max,
                                 128)
    out = sim.run(PACING[None], cycles=3)
    T = float(out["period"][0])
    t, r, _ = timing.sample_cycle(c, PACING, ROBOT.r_min, ROBOT.r_max,
                                  ROBOT.shape_speed_max, dt=0.01, cycles=4)
    res = simulate_free(model, ShapeTrajectory.from_samples(t, r), t_end=3 * T, dt=0.005)
    i0, i1 = np.argmin(np.abs(res.t - 2 * T)), np.argmin(np.abs(res.t - 3 * T))
    g_sf = se2.compose(se2.inverse(res.g[i0]), res.g[i1])
    g_ph = out["g_cycle"][0]
    assert np.linalg.norm(g_ph[:2] - g_sf[:2]) < 0.01 * np.linalg.norm(g_sf[:2])
    assert g_ph[2] == pytest.approx(g_sf[2], rel=0.01, abs=1e-4)


def _simulate(model, c, pacing, cycles=3):
    T = float(timing.period(c, pacing, SPAN, ROBOT.shape_speed_max))
    t, r, _ = timing.sample_cycle(c, pacing, ROBOT.r_min, ROBOT.r_max,
                                  ROBOT.shape_speed_max, dt=0.01, cycles=cycles + 1)
    res = simulate_free(model, ShapeTrajectory.from_samples(t, r), t_end=cycles * T,
                        dt=0.01)
    return res, T


def test_mirrored_gait_gives_the_mirrored_motion(model):
    c = _steer_curve()
    res, _ = _simulate(model, c, PACING)
    mir, _ = _simulate(model, symmetry.transform_curve(c, ("M",)), PACING)
    assert np.abs(res.g[-1, 1:]).max() > 1e-3         # the gait really turns / drifts
    np.testing.assert_allclose(mir.g, res.g * np.array([1.0, -1.0, -1.0]), atol=1e-9)


def test_time_reversed_gait_gives_the_reversed_motion(model):
    """Reversal is exact only without momentum; in the dynamic model the reversed gait
    still goes the opposite way, and the slower the gait the closer to the exact inverse."""
    c = _steer_curve()
    rev = symmetry.transform_curve(c, ("T",))
    for v, tol in ((1.0, 0.6), (0.2, 0.25)):
        pac = fourier.constant_pacing(v)
        fwd_sim = dynamic.PhaseSimulator(model, c, ROBOT.r_min, ROBOT.r_max,
                                         ROBOT.shape_speed_max, 96)
        rev_sim = dynamic.PhaseSimulator(model, rev, ROBOT.r_min, ROBOT.r_max,
                                         ROBOT.shape_speed_max, 96)
        g = fwd_sim.run(pac[None])["g_cycle"][0]
        gr = rev_sim.run(symmetry.transform_pacing(pac, ("T",))[None])["g_cycle"][0]
        assert np.sign(gr[0]) == -np.sign(g[0]) and np.sign(gr[2]) == -np.sign(g[2])
        inv = se2.inverse(g)
        assert np.linalg.norm(gr - inv) < tol * np.linalg.norm(inv)
    # and in simulate_free, the reversed steering gait moves backward and turns the other way
    res, _ = _simulate(model, c, PACING)
    rres, _ = _simulate(model, rev, symmetry.transform_pacing(PACING, ("T",)))
    assert np.sign(rres.g[-1, 0]) == -np.sign(res.g[-1, 0])
    assert np.sign(rres.g[-1, 2]) == -np.sign(res.g[-1, 2])


def test_pacing_optimiser_never_returns_worse_than_constant(model):
    c = _steer_curve()
    sim = dynamic.PhaseSimulator(model, c, ROBOT.r_min, ROBOT.r_max, ROBOT.shape_speed_max,
                                 32)
    res = dynamic.optimise_pacing(sim, (1.0, 0.0, 0.0), maxiter=2,
                                  starts=[fourier.constant_pacing(0.9)])
    assert res.score >= res.constant_score - 1e-12
    assert res.period > 0 and res.constant_period > 0
    v = fourier.pacing(res.pacing, np.linspace(0, sim.total, 100), sim.total)
    assert v.min() >= 0.2 and v.max() <= 1.0
