"""Actuator plant, tank contact and the step-wise free-swimming dynamics."""

from __future__ import annotations

import numpy as np
import pytest

from amoebot.host.plant import ActuatorPlant
from amoebot.host.swimmer import FreeSwimmer, JacobianTable
from amoebot.host.tank import Tank, TankError, parse_tank
from amoebot.shared.hydro import AmoebotModel
from amoebot.shared.robot import Coefficients, load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def table(robot):
    return JacobianTable(AmoebotModel(robot))


def test_plant_respects_speed_limits_and_settles(robot):
    p = ActuatorPlant(robot, r0=robot.r_min)
    p.set_goal(robot.r_max)
    dt = 0.01
    rates = []
    for _ in range(1200):
        s = p.step(dt)
        rates.append(np.abs(s.rdot))
    assert np.all(np.max(rates, axis=0) <= robot.shape_speed_max + 1e-12)
    # a servo sweep takes (range / speed) + lag; after 12 s everything has arrived
    np.testing.assert_allclose(p.r, robot.r_max, atol=1e-6)


def test_plant_clamps_goal_and_dead_servo_freezes(robot):
    p = ActuatorPlant(robot)
    p.set_goal(robot.r_max + 1.0)
    assert np.all(p.goal <= robot.r_max)
    r_before = p.r.copy()
    p.servo_alive[0] = False
    for _ in range(50):
        p.step(0.01)
    assert p.r[0] == r_before[0] and p.r[1] > r_before[1]
    assert np.isnan(p.measured()[0]) and np.isnan(p.measured()[2])
    p.powered = False
    r_now = p.r.copy()
    p.set_goal(robot.r_min)
    p.step(0.01)
    np.testing.assert_array_equal(p.r, r_now)


def test_tank_contact_stops_normal_velocity_and_allows_recovery(robot):
    tank = Tank(robot, (3.0, 2.0))
    g = np.array([0.1, 1.0, 0.0])   # hull reaches past x = 0
    g2, v2, c = tank.resolve(g, np.array([-0.1, 0.05]))
    assert c.walls == ("x0",)
    assert tank.world_hull(g2)[:, 0].min() == pytest.approx(0.0, abs=1e-12)
    assert v2[0] == 0.0 and v2[1] == 0.05       # tangential motion kept
    _, v3, _ = tank.resolve(g2, np.array([0.1, 0.0]))   # swimming away is allowed
    assert v3[0] == 0.1
    _, v4, c4 = tank.resolve(tank.centre(), np.array([1.0, 1.0]))
    assert not c4.any and v4[0] == 1.0
    gc, _, cc = tank.resolve(np.array([2.95, 1.95, 0.3]), np.array([0.1, 0.1]))
    assert set(cc.walls) == {"x1", "y1"}
    pts = tank.world_hull(gc)
    assert pts[:, 0].max() <= 3.0 + 1e-12 and pts[:, 1].max() <= 2.0 + 1e-12


@pytest.mark.parametrize("text", ["3", "a,b", "0,2", "-1,2", "inf,2"])
def test_parse_tank_bad(text):
    with pytest.raises(TankError, match="W,H"):
        parse_tank(text)


def test_tank_too_small_and_outside(robot):
    with pytest.raises(TankError, match="too small"):
        Tank(robot, (0.3, 0.3))
    with pytest.raises(TankError, match="outside"):
        Tank(robot, (3, 2)).check_inside(np.array([0.0, 0.0, 0.0]))


def test_table_matches_model(robot, table):
    m = table.model
    for r in (np.array([1.0, 1.3, 0.2]), np.array([0.4, 1.9, 0.16])):
        J, M = table(r)
        np.testing.assert_allclose(M, m.mass_matrix(r), rtol=0, atol=2e-3 * np.abs(M).max())
        f_tab = m.drag_force(r, np.full(6, 0.1), J)
        f_true = m.drag_force(r, np.full(6, 0.1))
        np.testing.assert_allclose(f_tab, f_true, atol=0.03 * np.abs(f_true).max())


def _gait(t, w=np.pi):
    r = np.array([1.17 + 0.5 * np.sin(w * t), 1.17 + 0.5 * np.cos(w * t),
                  0.2 + 0.04 * np.cos(w * t)])
    rd = np.array([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t),
                   -0.04 * w * np.sin(w * t)])
    return r, rd


def test_drag_free_conserves_world_momentum(robot):
    m = AmoebotModel(robot, Coefficients(rho_m_x=1.0, rho_m_y=4.0))
    s = FreeSwimmer(m, [1.0, 1.0, 0.3])
    for k in range(300):
        s.step(0.01, *_gait(k * 0.01))
    # started at rest: world momenta stay exactly zero
    np.testing.assert_allclose(s.P, 0.0, atol=1e-12)
    assert abs(s.L) < 1e-12
    # and the motion is the reconstruction xi = -M_gg^-1 M_gr rdot (2.7)
    r, rd = _gait(300 * 0.01)
    xi, M, _ = s.velocity(r, rd)
    np.testing.assert_allclose(xi, -np.linalg.solve(M[:3, :3], M[:3, 3:] @ rd), atol=1e-12)


def test_mirror_symmetry(robot, table):
    # swapping the fins mirrors the motion across the body x axis: y -> -y, theta -> -theta
    a = FreeSwimmer(table.model, [1.0, 1.0, 0.0], table)
    b = FreeSwimmer(table.model, [1.0, 1.0, 0.0], table)
    for k in range(200):
        r, rd = _gait(k * 0.01)
        a.step(0.01, r, rd)
        b.step(0.01, r[[1, 0, 2]], rd[[1, 0, 2]])
    assert a.g[0] == pytest.approx(b.g[0], abs=1e-9)
    assert a.g[1] - 1.0 == pytest.approx(-(b.g[1] - 1.0), abs=1e-6)
    assert a.g[2] == pytest.approx(-b.g[2], abs=1e-6)
    assert abs(a.g[2]) > 1e-3  # the test gait does turn


def test_contact_impulse_sets_world_velocity(robot, table):
    s = FreeSwimmer(table.model, [1.0, 1.0, 0.5], table)
    r, rd = _gait(0.0)
    for k in range(50):
        r, rd = _gait(k * 0.01)
        s.step(0.01, r, rd)
    s.apply_world_velocity(np.array([0.0, 0.01]), r, rd)
    xi, _, _ = s.velocity(r, rd)
    np.testing.assert_allclose(s.world_velocity(), [0.0, 0.01], atol=1e-12)
    np.testing.assert_allclose(xi, s.xi, atol=1e-12)


def test_tabulated_swimmer_matches_the_model_dynamics(robot, table):
    """The emulator's fast swimmer against shared.dynamics.simulate_free (RK4, exact
    Jacobians) on the same prescribed shape motion: within 2 mm and 0.01 rad over 10 s."""
    from amoebot.shared.dynamics import ShapeTrajectory, simulate_free

    w = np.pi

    def fn(t):
        r = np.stack([1.17 + 0.5 * np.sin(w * t), 1.17 + 0.5 * np.cos(w * t),
                      0.2 + 0.04 * np.cos(w * t)], -1)
        rd = np.stack([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t),
                       -0.04 * w * np.sin(w * t)], -1)
        return r, rd, np.zeros_like(r)

    ref = simulate_free(table.model, ShapeTrajectory(fn), 10.0, dt=0.005, g0=(1, 1, 0))
    s = FreeSwimmer(table.model, [1.0, 1.0, 0.0], table)
    for k in range(1000):
        r, rd, _ = fn(np.array(k * 0.01))
        s.step(0.01, r, rd)
    assert np.hypot(*(s.g[:2] - ref.g[-1, :2])) < 2e-3
    assert abs(s.g[2] - ref.g[-1, 2]) < 0.01
    assert np.hypot(*(ref.g[-1, :2] - [1, 1])) > 0.05   # it did swim somewhere
